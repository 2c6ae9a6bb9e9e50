# MAPPO (Yu et al., 2022): decentralised actors, a centralised critic on the global state. The base preset.
trainer: mappo
