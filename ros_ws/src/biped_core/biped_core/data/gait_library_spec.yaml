# What the gait library is built from (`biped library build`): the published gaits of
# Yuan, Ge & Gan (section 4), the step lengths of the designed gaits, and which ordered
# pairs get a one-step transition. The built library is gait_library.yaml.
published:
  gait1:
    reference: "Yuan, Ge & Gan, section 4: (x^-)_1 = [(q^-)_1, (dq^-)_1]"
    step_length: 0.16      # [m], as printed
    x_minus: [-0.3275, -0.0264, 0.3896, -0.2968, 0.0618, 0.0331, -0.5002, 0.2097, -1.2051, -0.4856, 0.0941, 0.8526, 0.1447, 0.3983, 2.0159, -2.9982]
  gait2:
    reference: "Yuan, Ge & Gan, section 4: (x^-)_2 = [(q^-)_2, (dq^-)_2]"
    step_length: 0.15      # [m], as printed
    x_minus: [-0.3067, -0.0258, 0.3644, -0.2819, 0.048, 0.0161, -0.4937, 0.2323, -1.2132, -0.4565, 0.0923, 1.097, 0.1255, 0.3955, 2.0201, -3.0]
# A step duration [s] near the published gaits' (the paper prints none): it times the first
# Newton iterations from the printed states (a step with no impact within
# limits.step_time_factor times this is a fall).
nominal_step_time: 0.35
# One-step transitions: every ordered pair of gaits adjacent in step length.
transitions: neighbours
# Designed gaits (eq. 10), in build order: each starts from the first gait named in
# `starts`, with its zero-dynamics values [q2, theta_dot, dq2] kept within these of its
# start's, so that neighbours in step length stay reachable by one-step transitions
# (eq. 26 corrects exactly these values; the roll q2 least easily).
zero_dynamics_within: [0.002, 0.01, 0.01]
designed:
  - {name: L14, step_length: 0.14, starts: [gait2]}
  - {name: L13, step_length: 0.13, starts: [L14]}
  - {name: L12, step_length: 0.12, starts: [L13]}
  # Longer steps lower the cost steeply; half the default search box keeps each gait's
  # shape near its neighbour's, which the transitions between them need.
  - {name: L17, step_length: 0.17, starts: [gait1], box_scale: 0.5}
  - {name: L18, step_length: 0.18, starts: [L17], box_scale: 0.5}
  - {name: L19, step_length: 0.19, starts: [L18], box_scale: 0.5}
  - {name: L20, step_length: 0.20, starts: [L19], box_scale: 0.5}
