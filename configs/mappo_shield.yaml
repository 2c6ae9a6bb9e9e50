# MAPPO with shield distillation (the main job's trainer): the safety filter in the loop on every task, and a term
# that teaches the policy the filter's answers (the shield targets), so that it can run without the filter.
trainer: mappo_shield
safety_filter:
  in_loop: true               # on every task
  weight: -5.0
runner:
  algorithm:
    distill_coef: 1000.0      # the term's gradient of the order of PPO's clipped one
    shield_margin: 0.01       # the shield targets keep 10 mm above D (the filter in the loop keeps 3 mm)
    shield_margin_fast: null
# Why these values: docs/results/shield-distillation.md
