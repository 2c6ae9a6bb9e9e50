# Three static obstacles per episode (two spheres, one capsule: a pole or a table edge), drawn near the arms'
# straight paths from start to target (marl_arms/envs/obstacle_scenarios.py). Layer it over any preset:
#   python scripts/train_marl.py --config configs/obstacles/static.yaml
env:
  obstacles:
    static_kinds: [sphere, sphere, capsule]
    radius_range: [0.03, 0.06]
    capsule_length_range: [0.1, 0.3]
  rewards:  # merged into the preset's terms; naming an obstacle term means naming both (none named: both added)
    obstacle_collision: {weight: -10.0}
    obstacle_clearance_hinge: {weight: -20.0, margin: 0.01}  # the sampler's margin; 0.05 penalised the targets
    # themselves: 9.0 / 16.7 % success against 2.0 / 4.3 % (docs/obstacles.md, 2026-12-22)
