"""Measured overlap of the two work areas: how often naive joint-space motion collides.

For each episode of the ``reach`` task (or of ``cross``, whose arms must pass each other), each arm moves straight in
joint space from its start configuration to the configuration that generated its target; the episode counts when any
of ``num_points`` evenly spaced configurations on the way has a clearance below D.
"""

from __future__ import annotations

import numpy as np

from marl_arms.config import STATIC_TASKS, EnvConfig
from marl_arms.simulator import DualArmSim


def naive_motion_collision_share(config: EnvConfig | None = None, episodes: int = 1000, num_points: int = 25,
                                 seed: int = 0, task: str = "reach") -> float:
    """Share of episodes of ``task`` (``reach`` or ``cross``) whose straight joint-space motion start -> target
    passes through a collision."""
    if task not in STATIC_TASKS:
        raise ValueError(f"task must be one of {list(STATIC_TASKS)} (a static target), got {task!r}")
    config = EnvConfig.from_dict({**(config or EnvConfig()).to_dict(), "task": task})
    sim = DualArmSim(config)
    rng = np.random.default_rng(seed)
    d = config.collision_threshold
    hits = 0
    for _ in range(episodes):
        episode = sim.sample_episode(rng)
        q0, q1 = episode.q0, episode.target_q[0]
        for alpha in np.linspace(0.0, 1.0, num_points):
            clearance, _, _ = sim.geometry(q0 + alpha * (q1 - q0))
            if clearance < d:
                hits += 1
                break
    return hits / episodes
