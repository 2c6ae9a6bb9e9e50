"""The shared safety cost of constrained training (MAPPO-Lagrangian): one value per env-step, the same for both agents.

The cost is 1 on a step where the smallest of the inter-arm clearance, the two self distances and (with obstacles) the
two arms' obstacle clearances is below
``D + cost_margin``, else 0. The constraint is then on what we report (the number of near-contact steps per episode,
whose mean the dual ascent drives below the cost limit), its scale does not depend on millimetres, and the margin
(1 cm by default) makes it fire before the coal referee counts a collision (below D). A hinge-shaped cost was
measured and not adopted (docs/not-adopted.md).
"""

from __future__ import annotations

from collections.abc import Sequence

from marl_arms.backend import Array


def near_collision(clearance: Array, self_distance: Array, threshold: float, margin: float,
                   obstacle_clearance: Array | None = None) -> Array:
    """1 where the clearance, a self distance or an obstacle clearance is below ``threshold + margin``, else 0
    (numpy or torch).

    Args:
        clearance: Signed inter-arm clearance (m). Shape: (...,).
        self_distance: Signed self distance of each arm (m). Shape: (..., 2).
        threshold: The collision threshold D (m).
        margin: Distance above D that still costs (m).
        obstacle_clearance: Each arm's clearance to the obstacles (m); None without obstacles. Shape: (..., 2).

    Returns:
        The cost of each env-step. Shape: (...,).
    """
    limit = threshold + margin
    near = (clearance < limit) | (self_distance < limit).any(-1)
    if obstacle_clearance is not None:
        near = near | (obstacle_clearance < limit).any(-1)
    return near * 1.0


def near_collision_of_step(clearance: float, self_distance: Sequence[float], threshold: float, margin: float,
                           obstacle_clearance: Sequence[float] | None = None) -> float:
    """:func:`near_collision` of one env-step on Python floats (the ParallelEnv's per-step call: ~10 µs less than on
    0-d arrays; equal to it, ``tests/envs/test_costs.py``).

    Args:
        clearance: Signed inter-arm clearance (m).
        self_distance: Signed self distance of each arm (m). Length: 2.
        threshold: The collision threshold D (m).
        margin: Distance above D that still costs (m).
        obstacle_clearance: Each arm's clearance to the obstacles (m); None without obstacles. Length: 2.
    """
    limit = threshold + margin
    near = clearance < limit or any(v < limit for v in self_distance) or (
        obstacle_clearance is not None and any(v < limit for v in obstacle_clearance))
    return 1.0 if near else 0.0
