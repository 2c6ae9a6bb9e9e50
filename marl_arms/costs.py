"""The shared safety cost of constrained training (MAPPO-Lagrangian): one value per env-step, the same for both agents.

Two shapes (``EnvConfig.cost_shape``), both on the smallest of the inter-arm clearance and the two self distances,
``d``:

* ``indicator`` (default): 1 on a step where ``d < D + cost_margin``, else 0. The constraint is then on what we
  report (the number of near-contact steps per episode, whose mean the dual ascent drives below the cost limit), its
  scale does not depend on millimetres, and the margin (1 cm by default) makes it fire before the coal referee counts
  a collision (below D).
* ``hinge``: ``clip((D + cost_margin - d) / cost_margin, 0, 1)``: 0 beyond the margin, rising linearly to 1 at D
  (and 1 below it). A dense signal: the cost critic sees how close a step came, not only that it crossed a line, so
  the cost advantage can tell a near miss from a safe pass. An episode's cost is then in step-equivalents: a step
  half-way into the margin costs 0.5.
"""

from __future__ import annotations

from marl_arms.backend import Array, namespace

COST_SHAPES = ("indicator", "hinge")


def near_collision(clearance: Array, self_distance: Array, threshold: float, margin: float) -> Array:
    """1 where the clearance or a self distance is below ``threshold + margin``, else 0 (numpy or torch).

    Args:
        clearance: Signed inter-arm clearance (m). Shape: (...,).
        self_distance: Signed self distance of each arm (m). Shape: (..., 2).
        threshold: The collision threshold D (m).
        margin: Distance above D that still costs (m).

    Returns:
        The cost of each env-step. Shape: (...,).
    """
    limit = threshold + margin
    return ((clearance < limit) | (self_distance < limit).any(-1)) * 1.0


def near_collision_hinge(clearance: Array, self_distance: Array, threshold: float, margin: float) -> Array:
    """``clip((threshold + margin - d) / margin, 0, 1)`` with ``d`` the smallest of the clearance and the self
    distances (numpy or torch; arguments as :func:`near_collision`, ``margin`` > 0). Shape: (...,)."""
    xp = namespace(self_distance)
    closest = xp.minimum(clearance, xp.amin(self_distance, -1))
    return ((threshold + margin - closest) / margin).clip(0.0, 1.0)


def safety_cost(shape: str, clearance: Array, self_distance: Array, threshold: float, margin: float) -> Array:
    """The cost of ``shape`` (one of :data:`COST_SHAPES`) for each env-step. Shape: (...,)."""
    cost = near_collision if shape == "indicator" else near_collision_hinge
    return cost(clearance, self_distance, threshold, margin)
