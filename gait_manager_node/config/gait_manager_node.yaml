# Parameters of gait_manager_node
gait_manager_node:
  ros__parameters:
    params_file: ""            # robot parameter file ("" = the shipped robot.yaml)
    library_file: ""           # gait library ("" = the shipped library)
    gain_policy: adaptive      # adaptive (Algorithm 1), K1..K4, or none
    control_rate: 0.0          # [Hz] the simulator's tick rate (0: the parameter file's)
    hop_tolerance: 0.0         # ||dx|| at which a transition step may start (0: convergence tolerance)
    orbit: rigid               # whose orbits and gains: rigid, or an engine's own from the library (mujoco)
    convergence: reference     # reference: to the library's orbit; step-to-step: the step-to-step change
    noise_angle: 0.0           # [rad] sigma of the measurement noise on q1..q8 of x^-
    noise_rate: 0.0            # [rad/s] sigma of the measurement noise on dq1..dq8 of x^-
    noise_seed: 0              # seed of the measurement noise
    settle: false              # judge convergence to feedback.settle_tol (a free-running simulator)
