# IPPO-Lagrangian: IPPO's actors and local critic, a local cost critic and a learned λ.
trainer: ippo_lagrangian
safety_filter:
  in_loop: false
  weight: 0.0
runner:
  algorithm:
    cost_limit: 0.05
    lagrangian_init: 1.0
    lagrangian_lr: 0.05
    lagrangian_max: null
    cost_value_loss_coef: 1.0
