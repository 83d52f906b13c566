# Parameters of gait_manager_node
gait_manager_node:
  ros__parameters:
    params_file: ""            # robot parameter file ("" = the shipped robot.yaml)
    library_file: ""           # gait library ("" = the shipped library)
    gain_policy: adaptive      # adaptive (Algorithm 1), K1..K4, or none
    control_rate: 0.0          # [Hz] the simulator's tick rate (0: the parameter file's)
    hop_tolerance: 0.0         # ||dx|| at which a transition step may start (0: convergence tolerance)
