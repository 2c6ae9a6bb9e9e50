# configs/obstacles/static.yaml with the obstacle hinge's margin at the sampler's (0.01 m)
env:
  obstacles:
    static_kinds:
    - sphere
    - sphere
    - capsule
    radius_range:
    - 0.03
    - 0.06
    capsule_length_range:
    - 0.1
    - 0.3
  rewards:
    position_error_l2:
      weight: -1.0
    position_error_tanh:
      weight: 1.0
      std: 0.02
    position_error_fine_tanh:
      term: position_error_tanh
      weight: 1.0
      std: 0.002
    motion_l1:
      weight: -0.02
    collision:
      weight: -10.0
    clearance_hinge:
      weight: -20.0
      margin: 0.05
    clearance_barrier:
      weight: -100.0
      rate: 0.3
    self_collision:
      weight: -5.0
    obstacle_collision:
      weight: -10.0
    obstacle_clearance_hinge:
      weight: -20.0
      margin: 0.01
