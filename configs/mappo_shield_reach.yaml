# The main job: mappo_shield on reach (python scripts/train_marl.py).
trainer: mappo_shield
env:
  observe_joint_motion: true  # both arms' joint velocities in the observation
reset:
  close_start_clearance: 0.04 # the close starts begin within 20 mm of D
runner:
  algorithm:
    entropy_coef: 0.005
    shield_margin_fast: 0.02  # the shield targets' margin grows to 20 mm at full speed
# Why these values: docs/results/reach.md
