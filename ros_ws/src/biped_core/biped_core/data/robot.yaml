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
  convergence_tol: 2.0e-6     # ||x_k - x*|| below which a walk has converged (section 4); on a
                              # plant whose orbit is not the design model's (model error, a torque
                              # delay, MuJoCo) the step-to-step change ||x_k - x_{k-1}|| below it
  settle_tol: 1.0e-3          # the step-to-step change below which a walk whose controller sees a
                              # noisy state counts as settled on an orbit: noise keeps it above
                              # convergence_tol, and 1e-3 is 0.5 % of the distance between gaits 1
                              # and 2 (0.19)
  settle_steps: 5             # a walk judged by settle_tol has settled only where its change stays
                              # below it over at least this many steps to the walk's end: under
                              # noise the change wanders about 1e-3, and a dip below it in the last
                              # one to three steps is no settling (a deterministic walk's change,
                              # once below its tolerance, stays there: one step suffices)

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

# The MuJoCo engines (--engine mujoco | mujoco-pinned): the MJCF is generated from this file at
# run time (biped_core/mjcf.py); the robot's geometry and masses are those above, the ground's
# friction is limits.mu.
mujoco:
  point_inertia: 1.0e-12      # [kg m^2] rotational inertia of every point mass: MuJoCo needs one > 0
                              # per body; this one moves the accelerations by 2e-7 rad/s^2
  # mujoco-pinned: each stance a tree rooted at the stance foot (the model's own joints), the
  # impact the rigid map; only the dynamics engine differs.
  pinned_integrator: RK4
  pinned_timestep: 1.0e-4     # [s] 10 substeps per control tick: each step's x^- within 1e-9
                              # of the rigid engine's (RK45 at 1e-10)
  # mujoco: a free-floating robot on MuJoCo's soft contact, its impacts resolved by MuJoCo.
  integrator: implicitfast    # MuJoCo's recommendation for stiff soft contact
  timestep: 2.0e-4            # [s] 5 substeps per tick at 5 us each: gait 1's orbit on this
                              # engine lies 0.035 from its orbit at 5e-5 s (q within 2.3e-4 rad)
  foot_radius: 0.002          # [m] sphere feet: a point contact that rolls 0.6 mm over a step
  solref: [0.001, 1.0]        # [s, 1] contact time constant (five substeps, as MuJoCo advises at
                              # least two) and critical damping
  solimp: [0.9, 0.95, 0.001]  # impedance at zero and full penetration, and the width [m] between
  condim: 4                   # normal, two tangential and the torsional direction
  torsional_friction: 0.05    # [m] a foot on the ground does not spin about the normal
  rolling_friction: 1.0e-4    # [m]
  impratio: 1                 # friction as soft as the normal contact (MuJoCo's default). At 10,
                              # a loaded stance foot near gait 2 creeps out of the ground (its
                              # penetration 4.5 um -> 0.05 um over a step's last 30 ms at 54 N)
                              # and loses contact before touchdown: gait 2 then has no orbit
  touchdown_depth: 1.0e-9     # [m] touchdown is located where the swing sphere is this far inside
                              # the ground: at exactly zero distance MuJoCo makes no contact
  max_slip: 0.005             # [m] the stance foot's contact point slides at most this over a step
                              # (a limit of the constraints module, measured by MuJoCo only)
  max_stance_yaw: 0.1         # [rad] the stance foot turns at most this over a step (the model's
                              # stance yaw q0 is constant; a foot held by friction does not spin,
                              # and its q0 turns 0.013 over a step of gait 1)
