# Parameters of biped_recorder
biped_recorder:
  ros__parameters:
    output: ""                 # MCAP file to write (required)
    chunk_kb: 64               # chunk size [KiB]; at most this much is lost if the recorder is killed
