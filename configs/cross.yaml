# The crossing task: each target past the shoulders' mid-plane on the other arm's side, each start on the own side.
env:
  task: cross
  rewards:  # merged into the default terms: the clearance warning band narrowed to 30 mm, a joint-limit penalty added
    clearance_hinge: {margin: 0.03}  # with 50 mm the lagging arm gave up passing the other one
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
