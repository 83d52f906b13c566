# A transition on MuJoCo's contact (biped-ros launch --engine mujoco --scenario ...): the
# two gaits the library holds MuJoCo orbits of, L17 -> gait 1 requested after step 5, then
# 15 more steps. (The demo's gait 2 has none: README, "MuJoCo".)
gait: L17
perturbation: []
steps: 20
policy: adaptive
calls:
  - {after_step: 5, call: transition_to_gait, target: gait1}
