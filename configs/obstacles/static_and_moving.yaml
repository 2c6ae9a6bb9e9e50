# Both: three static obstacles and one moving hand-sized sphere (a pass at up to 0.3 m/s) per episode.
#   python scripts/train_marl.py --config configs/obstacles/static_and_moving.yaml
env:
  obstacles:
    static_kinds: [sphere, sphere, capsule]
    moving_kinds: [sphere]
    moving_motions: [pass]
    moving_radius_range: [0.04, 0.05]
    max_speed: 0.3
