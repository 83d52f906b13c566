# Numbers printed in Yuan, Ge & Gan, for the reproduction tables (`biped reproduce`).
experiment:                   # section 4: the perturbed start of Table 2 and Figs. 3-4
  gait: gait1
  perturbation: 0.03          # [rad/s] added to each actuated joint velocity dq3..dq8
  steps: 30                   # steps walked
  torque_steps: 5             # Fig. 4: the torques of the first five steps
table2:                       # three largest eigenvalues of the closed-loop map, gait 1
  K1: [0.4282, -0.2931, -0.2086]
  K2: [0.3130, -0.3093, -0.1922]
  K3: [-0.4331, 0.0005, -0.0001]
  K4: [-0.0177, 0.0, 0.0]
  none: [-3.8155, 0.8923, -0.2408]
steps_to_converge:            # section 4 / Fig. 3, from 0.03 rad/s on each joint velocity
  K1: 12
  K4: 5
  adaptive: 5
transition:                   # section 4 / Figs. 5-6, gait 2 -> gait 1
  steps: 6
  peak_torque_with: 12.5      # [N m]
  peak_torque_without: 22.1   # [N m]
  reduction_percent: 43
  xi: [-0.0377, -0.0510, -0.0487, 0.0191, 0.0926, -0.0054]
