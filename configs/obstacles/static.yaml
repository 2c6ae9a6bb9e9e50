# Three static obstacles per episode (two spheres, one capsule: a pole or a table edge), drawn near the arms'
# straight paths from start to target (marl_arms/envs/obstacle_scenarios.py). Layer it over any preset:
#   python scripts/train_marl.py --config configs/obstacles/static.yaml
env:
  obstacles:
    static_kinds: [sphere, sphere, capsule]
    radius_range: [0.03, 0.06]
    capsule_length_range: [0.1, 0.3]
