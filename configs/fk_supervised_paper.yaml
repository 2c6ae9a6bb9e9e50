# Differentiable-FK network at the paper's sizes (section III): L = 1,000,000, V = 100,000, 6 x 1024 ReLU,
# batch 1000, 25 epochs. Meant for a GPU (--device cuda); unmeasured so far.
# Keys map one-to-one onto trainers.fk_supervised.FKSupervisedConfig; unknown keys are errors.
variant: faithful          # faithful | improved
train_size: 1000000
val_size: 100000
hidden_layers: 6
hidden_units: 1024
batch_size: 1000
epochs: 25
learning_rate: 0.001
distance_scale: 100000.0
collision_penalty: 1000.0
hinge_weight: 5.0
hinge_margin: 0.01
min_lr_ratio: 0.1
filter_collisions: false
eval_batch_size: 20000
seed: 0
device: cuda
env: {}
