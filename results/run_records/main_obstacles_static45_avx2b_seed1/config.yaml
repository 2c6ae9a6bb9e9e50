trainer: mappo_shield
seed: 1
device: cpu
num_envs: 1024
iterations: 1500
time_limit_minutes: 45
collision_backend: torch
compile_env: true
torch_threads: 1
bf16_fallback: true
reset:
  close_start_share: 0.3
  close_start_clearance: 0.04
safety_filter:
  margin: 0.003
  in_loop: true
  weight: -5.0
residual: null
eval:
  episodes: 1000
  seed: 10000
  safety_filter: true
env:
  task: reach
  target: position
  observe_joint_motion: true
  dynamics_infos: false
  dynamics: kinematic
  drive_frequency_hz: 4.0
  drive_damping_ratio: 1.0
  drive_substeps: 2
  max_steps: 100
  dt: 0.05
  action_mode: delta
  max_joint_speed: 1.0
  max_ee_speed: 0.5
  max_ee_angular_speed: 2.0
  task_damping: 1.0
  collision_threshold: 0.02
  link_radii:
  - 0.04
  - 0.035
  - 0.03
  shoulder_separation: 0.3
  shoulder_yaw_deg: 70.0
  shoulder_height: 0.0
  base_poses: null
  success_threshold: 0.01
  track_max_amplitude: 0.6
  track_speed_fraction: 0.5
  cost_margin: 0.01
  cross_margin: 0.1
  max_sampling_tries: 1000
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
runner:
  num_steps_per_env: 24
  save_interval: 25
  obs_groups:
    actor:
    - policy
    critic:
    - critic
  logger: tensorboard
  check_for_nan: true
  torch_compile_mode: max-autotune-no-cudagraphs
  algorithm:
    class_name: trainers.ppo_shield:PPOShieldDistillation
    num_learning_epochs: 5
    num_mini_batches: 4
    clip_param: 0.2
    gamma: 0.99
    lam: 0.95
    value_loss_coef: 1.0
    entropy_coef: 0.005
    learning_rate: 0.001
    max_grad_norm: 1.0
    schedule: adaptive
    desired_kl: 0.01
    use_mixed_precision: false
    distill_coef: 1000.0
    shield_margin: 0.01
    shield_margin_fast: 0.02
  actor:
    class_name: MLPModel
    hidden_dims:
    - 128
    - 128
    activation: elu
    obs_normalization: true
    distribution_cfg:
      class_name: GaussianDistribution
      init_std: 0.6
      std_type: log
  critic:
    class_name: MLPModel
    hidden_dims:
    - 128
    - 128
    activation: elu
    obs_normalization: true
