# Differentiable-FK network of the paper (sections II-III), sized for a 2-core CPU
# (about 2 min per variant on an idle 2-core CPU; longer when the machine is shared).
# Shrunk vs the paper (configs/fk_supervised_paper.yaml): L 1,000,000 -> 100,000 and V 100,000 -> 10,000 pairs,
# hidden width 1024 -> 256 units (depth 6, batch 1000 and 25 epochs are the paper's).
# Keys map one-to-one onto trainers.fk_supervised.FKSupervisedConfig; unknown keys are errors.
variant: faithful          # faithful | improved (scripts/train_fk_supervised.py --variant overrides)
train_size: 100000
val_size: 10000
hidden_layers: 6
hidden_units: 256
batch_size: 1000
epochs: 25
learning_rate: 0.001
distance_scale: 100000.0   # loss units per metre: hundredths of a millimetre
collision_penalty: 1000.0  # the paper's fine per colliding / limit-violating sample (zero gradient)
hinge_weight: 5.0          # improved only
hinge_margin: 0.01         # improved only (m above D)
min_lr_ratio: 0.1         # improved only (cosine decay floor)
filter_collisions: false   # the paper does not filter the random angles
eval_batch_size: 10000
seed: 0
device: cpu
env: {}                    # EnvConfig overrides (base poses, link_radii, collision_threshold)
