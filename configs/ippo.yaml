# IPPO: MAPPO's actors with a critic on the local observation only (the ablation of the centralised critic).
trainer: ippo
