# The arms driven by joint torques within their limits (env.dynamics: torque, marl_arms/robot/drives.py): the
# policy's joint targets are followed by model-based drives, integrated with the forward dynamics. The safety filter
# projects one kinematic step, so it is off in the loop and in the final evaluation; shield distillation (the main
# job's trainer) learns from that filter, so use another trainer:
#   python scripts/train_marl.py --trainer mappo --config configs/dynamics/torque.yaml
env:
  dynamics: torque
  observe_joint_motion: true  # the drives' velocities are state
safety_filter:
  in_loop: false
  weight: 0.0
eval:
  safety_filter: false
