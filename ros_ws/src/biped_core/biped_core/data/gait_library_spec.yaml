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
transitions:
  - [gait2, gait1]
  - [gait1, gait2]
