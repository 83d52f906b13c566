# Parameters of controller_node
controller_node:
  ros__parameters:
    params_file: ""            # robot parameter file ("" = the shipped robot.yaml): Kp, Kd, epsilon
    noise_angle: 0.0           # [rad] sigma of the measurement noise on q1..q8
    noise_rate: 0.0            # [rad/s] sigma of the measurement noise on dq1..dq8
    noise_seed: 0              # seed of the measurement noise
    artificial_delay: 0.0      # [s] hold every torque answer back this long
    artificial_jitter: 0.0     # [s] and by up to this much more, uniform and seeded
    compensate_delay: 0        # [ticks] predict the state each command acts on this far ahead (0: none)
    stats_file: ""             # write the wall-clock split of the controller's ticks (JSON) here when it stops
