# mappo_shield on the crossing task: passing the other arm needs the closeness.
trainer: mappo_shield
env:
  task: cross
runner:
  algorithm:
    shield_margin: null       # the shield targets keep the filter's own margin (safety_filter.margin)
# Why: docs/results/shield-distillation.md "A wider margin for the targets"
