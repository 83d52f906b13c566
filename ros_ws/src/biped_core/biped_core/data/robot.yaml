# The five-link underactuated 3D biped of Yuan, Ge & Gan (paper section 2), with the
# structural parameters of Chevallereau, Grizzle & Shih, IEEE T-RO 25(1), 2009,
# Table I. Conventions as in the README (section "Model conventions").
# This file is the single source of truth for every number below: the core, the
# nodes and the tests all read it.
robot:
  g: 9.81        # gravity [m/s^2]
  L1: 0.275      # shin length [m]
  L2: 0.275      # thigh length [m]
  W: 0.15        # hip width, distance between the hip joints [m]
  L3: 0.05       # hip midpoint -> torso point mass [m]
  m1: 0.875      # shin point mass, at the shin midpoint [kg]
  m2: 0.875      # thigh point mass, at the thigh midpoint [kg]
  m3: 5.5        # torso point mass, at L3 above the hip midpoint [kg]

control:
  Kp: 50.0             # output PD gains of eq. (11) / (22) (not printed in the paper)
  Kd: 10.0
  epsilon: 0.1         # the epsilon of eq. (11)
  control_rate: 1000.0 # zero-order-hold rate of the sampled mode and of the ROS loop [Hz]

feedback:
  # Table 1: DLQR weights, each times the identity.
  dlqr:
    - {name: K1, Q: 1.0, R: 2.0}
    - {name: K2, Q: 1.0, R: 1.0}
    - {name: K3, Q: 1.0e+2, R: 1.0e-2}
    - {name: K4, Q: 1.0e+4, R: 1.0e-4}
  algorithm_epsilon: 5.0e-2   # the epsilon of Algorithm 1
  convergence_tol: 2.0e-6     # ||x_k - x*|| below which a walk has converged (section 4)

transition:
  delta: 1.0e-2               # the delta of eq. (26)
  torque_envelope: 1.1        # |u| during a transition step <= this x the larger nominal peak
                              # |u| of the two gaits (a physical constraint of the xi design)

design:                       # margins of the periodic-gait design of eq. (10)
  swing_clearance: 0.01       # highest swing-foot point of the step at least this [m]
  min_normal_force: 5.0       # normal force at least this along the step [N]
  min_theta_dot: 0.1          # theta_dot at least this along the step [rad/s]
  min_liftoff_velocity: 0.01  # the old stance foot leaves the ground at least this fast [m/s]

limits:
  mu: 0.7                     # Coulomb friction coefficient of the ground
  torque: 60.0                # |u_i| bound accepted by the simulator [N m]
  hip_height_min: 0.30        # a stance-hip height below this is a fall [m]
  step_time_factor: 3.0       # no impact within this times the nominal step time is a fall
