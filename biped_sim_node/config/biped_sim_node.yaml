# Parameters of biped_sim_node (ros2 run biped_sim_node biped_sim_node --ros-args --params-file ...),
# the defaults of biped_sim_node/parameters.py, which describes each.
biped_sim_node:
  ros__parameters:
    params_file: ""            # robot parameter file ("" = the shipped robot.yaml)
    library_file: ""           # gait library ("" = the shipped library)
    gait: gait2                # gait to start on
    velocity_perturbation: [0.0]   # 6 values (dq3..dq8) or 8 (dq1..dq8) added at the start; [0.0]: none
    autostart: true            # start walking once the other nodes are matched (the launcher starts it through ~/reset)
    lockstep: true             # true: each tick waits for its torque; false: free-running on the wall clock
    lockstep_timeout: 5.0      # [s] wall time to wait for a torque command
    match_timeout: 5.0         # [s] a reset waits this long at most for DDS to match the lockstep topics
    readers: 1                 # readers of the state and the impacts a reset waits for (2 with a recorder)
    max_steps: 0               # stop after this many steps (0: no limit)
    breakpoints: [0]           # pause before publishing these impacts, until ~/resume (0: none)
    joint_state_every: 10      # publish /joint_states every n ticks
    clock_every: 10            # publish /clock every n ticks (and at every step start)
    markers_every: 25          # publish /biped/markers every n ticks (25: 40 Hz of simulated time at 1 kHz)
    footprints_kept: 100       # footprints repeated in each impact's /biped/markers, the latest (the log holds every one)
    stop_on_violation: false   # stop at the first broken physical constraint
    max_push_impulse: 5.0      # largest |impulse| ~/push accepts [N s]
    control_rate: 0.0          # [Hz] tick rate (0: control_rate of the parameter file)
    stats_file: ""             # write the run's timing statistics (JSON) here when it ends
    engine: rigid              # rigid | mujoco | mujoco-pinned
    plant_params: ""           # the plant's own robot: a robot.yaml overlay ("" = the design model)
    torque_delay_ticks: 0      # the plant applies the torque command of this many ticks ago
    saturate_torque: false     # the actuators clip each torque to limits.torque, counted
