# The crossing task: each target past the shoulders' mid-plane on the other arm's side, each start on the own side.
env:
  task: cross
  rewards:  # the env's default terms, plus a joint-limit penalty, and the clearance warning band narrowed to 30 mm
    position_error_l2: {weight: -1.0}
    position_error_tanh: {weight: 1.0, std: 0.02}
    position_error_fine_tanh: {term: position_error_tanh, weight: 1.0, std: 0.002}
    motion_l1: {weight: -0.02}
    collision: {weight: -10.0}
    clearance_hinge: {weight: -20.0, margin: 0.03}  # with 50 mm the lagging arm gave up passing the other one
    clearance_barrier: {weight: -100.0, rate: 0.3}
    self_collision: {weight: -5.0}
    joint_pos_limits: {weight: -1.0, margin: 0.2}
reset:
  close_start_share: 0.0      # close starts are a reach curriculum; cross episodes start on the own side
safety_filter:
  in_loop: false              # the policy itself must learn to pass the other arm
  weight: 0.0
runner:
  algorithm:
    entropy_coef: 0.01        # more exploration while the arms learn to pass each other
# Why these values: docs/results/crossing-and-constrained-mappo.md, docs/results/shield-distillation.md
