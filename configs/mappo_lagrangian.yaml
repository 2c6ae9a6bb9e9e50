# MAPPO-Lagrangian (Gu et al., 2023): a shared safety cost (near-contact steps), a cost critic and a learned λ.
trainer: mappo_lagrangian
safety_filter:
  in_loop: false              # the cost is its safety
  weight: 0.0
runner:
  algorithm:
    cost_limit: 0.05          # near-contact steps per episode; at 0.5 λ decayed to 0 within 20 iterations
    lagrangian_init: 1.0
    lagrangian_lr: 0.05
    lagrangian_max: null
    cost_value_loss_coef: 1.0
# Why these values: docs/results/crossing-and-constrained-mappo.md
