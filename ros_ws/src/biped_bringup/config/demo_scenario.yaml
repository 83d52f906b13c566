# The demo (make demo): 5 steps on gait 2, the transition to gait 1 requested after step 5,
# then 15 more steps.
gait: gait2
perturbation: []
steps: 20
policy: adaptive
calls:
  - {after_step: 5, call: transition_to_gait, target: gait1}
