# One moving sphere the size of a hand (radius 4-5 cm) per episode, crossing the workspace at up to 0.3 m/s: a
# constant-velocity pass timed to meet the straight motion of an arm (marl_arms/envs/obstacle_scenarios.py).
#   python scripts/train_marl.py --config configs/obstacles/moving.yaml
env:
  obstacles:
    static_kinds: []
    moving_kinds: [sphere]
    moving_motions: [pass]
    moving_radius_range: [0.04, 0.05]
    max_speed: 0.3
