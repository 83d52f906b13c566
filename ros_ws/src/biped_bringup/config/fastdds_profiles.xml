<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS settings of every node (FASTRTPS_DEFAULT_PROFILES_FILE, set by tools/env.sh
     unless the environment names a file of its own). Only what differs from Fast DDS's
     defaults is here.
     heartbeatPeriod: a reliable writer asks its readers to acknowledge every 50 ms instead
     of every 3 s. The simulator waits at its stop until its readers have acknowledged the
     run's last messages (so that the recorder has the last impact); with the default period
     that wait took up to 3 s at every stop (measured: 2 s, its timeout, on most stops). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="biped_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
