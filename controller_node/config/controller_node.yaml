# Parameters of controller_node
controller_node:
  ros__parameters:
    params_file: ""            # robot parameter file ("" = the shipped robot.yaml): Kp, Kd, epsilon
