"""Reward terms: small pure functions of one step's quantities, each returning an unweighted per-agent value.

Every term maps a :class:`StepQuantities` to an array of shape (..., 2) (one value per arm) and works on numpy
arrays and torch tensors alike, so the ParallelEnv and the batched env share them. The config lists terms as
``name: {weight: w, **params}`` (an optional ``term:`` key reuses a function under another name); the sign lives in
the weight. Shared terms (``collision``, ``clearance_hinge``) give both agents the same value.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from marl_arms.backend import Array, as_like, namespace
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER

_LIMITS = (JOINT_LOWER.tolist(), JOINT_UPPER.tolist())
"""Table 1's joint limits as Python lists: ``torch.compile`` traces them as constants (a numpy array would not)."""


@dataclass
class StepQuantities:
    """What a reward term may read after a step (numpy or torch).

    Attributes:
        pos_error: Distance of each end effector to its target (m). Shape: (..., 2).
        dq: Joint change of the step, after clipping (rad). Shape: (..., 2, 7).
        clearance: Signed minimum inter-arm link-surface distance (m), one value shared by the pair and repeated for
            each agent. Shape: (..., 2).
        prev_clearance: The clearance before the step (m). Shape: (..., 2).
        self_distance: Signed distance between non-adjacent links of each arm (m). Shape: (..., 2).
        threshold: The collision threshold D (m).
        orient_error: Geodesic angle between each hand's rotation and its target's (rad; zeros with position
            targets). Shape: (..., 2).
        q: Joint angles after the step (rad); None where no term reads them. Shape: (..., 2, 7).
        joint_velocity: Joint velocities over the step, ``Δq / dt`` (rad/s); None where no term reads them.
            Shape: (..., 2, 7).
        torque: The drives' torques that give the step (N m, :mod:`marl_arms.robot.dynamics`: RNEA with gravity and
            friction, the evaluation's scheme); None unless a term of :data:`TORQUE_TERMS` is configured.
            Shape: (..., 2, 7).
        dt: The env's control period (s).
        obstacle_clearance: Each arm's signed clearance to the obstacles, the minimum over its links and every
            obstacle (m); None without obstacles. Shape: (..., 2).
    """

    pos_error: Array
    dq: Array
    clearance: Array
    prev_clearance: Array
    self_distance: Array
    threshold: float
    orient_error: Array | float = 0.0
    q: Array | None = None
    joint_velocity: Array | None = None
    torque: Array | None = None
    dt: float = 0.05
    obstacle_clearance: Array | None = None


def position_error_l2(s: StepQuantities) -> Array:
    """Own end-effector distance to the target (m). Shape: (..., 2)."""
    return s.pos_error


def position_error_tanh(s: StepQuantities, std: float) -> Array:
    """``1 - tanh(error / std)``: close to 1 within ``std`` of the target. Shape: (..., 2)."""
    return 1.0 - namespace(s.pos_error).tanh(s.pos_error / std)


def motion_l1(s: StepQuantities) -> Array:
    """The paper's motion cost: ``sum_i |Δq_i|`` of the own arm (rad). Shape: (..., 2)."""
    return abs(s.dq).sum(-1)


def collision(s: StepQuantities) -> Array:
    """Shared: 1 when the clearance is below D, else 0. Shape: (..., 2)."""
    return (s.clearance < s.threshold) * 1.0


def clearance_hinge(s: StepQuantities, margin: float) -> Array:
    """Shared: ``max(0, D + margin - clearance)`` (m), a smooth warning before a collision. Shape: (..., 2)."""
    gap = (s.threshold + margin) - s.clearance
    return gap * (gap > 0)


def clearance_barrier(s: StepQuantities, rate: float) -> Array:
    """Shared: violation of a discrete control-barrier condition on ``h = clearance - D`` (m).

    ``max(0, (1 - rate) h_prev - h)``: the clearance may shrink by at most the share ``rate`` (in (0, 1]) of its
    margin to D per step. Approaching the other arm slowly, resting near it (a target may lie close to it) and moving
    away cost nothing; closing in fast when already close does. Shape: (..., 2).
    """
    violation = (1.0 - rate) * (s.prev_clearance - s.threshold) - (s.clearance - s.threshold)
    return violation * (violation > 0)


def orientation_error(s: StepQuantities) -> Array:
    """Geodesic angle between the hand and its target orientation (rad); Isaac Lab's ``orientation_command_error``.
    Shape: (..., 2)."""
    return s.orient_error + s.pos_error * 0.0


def orientation_error_tanh(s: StepQuantities, std: float) -> Array:
    """``1 - tanh(θ / std)``: near 1 within ``std`` (rad) of the target orientation. Shape: (..., 2)."""
    return 1.0 - namespace(s.pos_error).tanh((s.orient_error + s.pos_error * 0.0) / std)


def joint_pos_limits(s: StepQuantities, margin: float) -> Array:
    """Own arm: how far its joints are inside ``margin`` (rad) of Table 1's limits, summed over the joints (rad);
    Isaac Lab's ``joint_pos_limits`` with soft limits ``margin`` inside the hard ones. Zero in the interior.

    A policy that only sees its end-effector error can let its redundant joints drift towards a limit, where the arm
    can no longer move freely. (Not in the defaults: on ``track`` it keeps the joints off their limits but does not
    improve the tracking, whose far-off episodes come from near contact with the other arm;
    docs/results/task-space-pose-tracking.md.) Shape: (..., 2).
    """
    if s.q is None:
        raise ValueError("reward term joint_pos_limits needs the joint angles (StepQuantities.q)")
    lo, hi = as_like(_LIMITS[0], s.q) + margin, as_like(_LIMITS[1], s.q) - margin
    below, above = lo - s.q, s.q - hi
    return (below * (below > 0) + above * (above > 0)).sum(-1)


def self_collision(s: StepQuantities) -> Array:
    """Own arm: 1 when its non-adjacent links are closer than D, else 0. Shape: (..., 2)."""
    return (s.self_distance < s.threshold) * 1.0


def _torques(s: StepQuantities, term: str) -> tuple[Array, Array]:
    """``(torque, joint_velocity)`` of the step; raises ``ValueError`` naming ``term`` when they are missing."""
    if s.torque is None or s.joint_velocity is None:
        raise ValueError(f"reward term {term} needs the step's joint torques and velocities (StepQuantities.torque, "
                         f".joint_velocity)")
    return s.torque, s.joint_velocity


def mechanical_energy(s: StepQuantities) -> Array:
    """Own arm: the drives' work over the step, ``sum_i |τ_i q̇_i| dt`` (J), braking counted as spent: the
    evaluation's ``energy_j`` per step (:mod:`marl_arms.evaluation.effort`). Shape: (..., 2)."""
    torque, velocity = _torques(s, "mechanical_energy")
    return abs(torque * velocity).sum(-1) * s.dt


def effort(s: StepQuantities) -> Array:
    """Own arm: ``sum_i τ_i² dt`` (N² m² s), holding against gravity included: the evaluation's ``effort`` per
    step. Shape: (..., 2)."""
    torque, _ = _torques(s, "effort")
    return (torque * torque).sum(-1) * s.dt


def in_motion(s: StepQuantities, rest_speed: float) -> Array:
    """Own arm: 1 while some joint moves faster than ``rest_speed`` (rad/s), else 0; summed over an episode, the
    evaluation's time to rest (``REST_SPEED`` there: 0.01 rad/s). Shape: (..., 2)."""
    speed = namespace(s.dq).amax(abs(s.dq), -1)
    return (speed > rest_speed * s.dt) * 1.0


def _obstacle_clearance(s: StepQuantities, term: str) -> Array:
    if s.obstacle_clearance is None:
        raise ValueError(f"reward term {term} needs the obstacles' clearance (StepQuantities.obstacle_clearance): "
                         f"configure env.obstacles")
    return s.obstacle_clearance


def obstacle_collision(s: StepQuantities) -> Array:
    """Own arm: 1 when its clearance to an obstacle is below D, else 0. Each arm pays its own contacts: an obstacle
    does not act, so the arm that touches it made the contact (the inter-arm ``collision`` is shared, since both arms'
    motion closes that gap). Shape: (..., 2)."""
    return (_obstacle_clearance(s, "obstacle_collision") < s.threshold) * 1.0


def obstacle_clearance_hinge(s: StepQuantities, margin: float) -> Array:
    """Own arm: ``max(0, D + margin - obstacle clearance)`` (m), a warning before touching an obstacle.
    Shape: (..., 2)."""
    gap = (s.threshold + margin) - _obstacle_clearance(s, "obstacle_clearance_hinge")
    return gap * (gap > 0)


TERMS: dict[str, Callable[..., Array]] = {
    f.__name__: f
    for f in (position_error_l2, position_error_tanh, motion_l1, collision, clearance_hinge, clearance_barrier,
              self_collision, orientation_error, orientation_error_tanh, joint_pos_limits, mechanical_energy, effort,
              in_motion, obstacle_collision, obstacle_clearance_hinge)
}
"""Every reward function by name."""
TORQUE_TERMS = frozenset({"mechanical_energy", "effort"})
"""The terms that read the step's joint torques: an env computes them (inverse dynamics) only when one is
configured."""
OBSTACLE_TERMS = frozenset({"obstacle_collision", "obstacle_clearance_hinge"})
"""The terms that read the arms' clearance to the obstacles (an env with ``obstacles`` configured)."""


def validate_reward_terms(terms: Any) -> None:
    """Raises ``ValueError`` naming the bad term, key or value."""
    if not isinstance(terms, dict):
        raise ValueError(f"rewards must be a mapping name -> {{weight: w, ...}}, got {terms!r}")
    for name, spec in terms.items():
        if not isinstance(spec, dict):
            raise ValueError(f"rewards.{name} must be a mapping with a 'weight', got {spec!r}")
        func_name = spec.get("term", name)
        if func_name not in TERMS:
            raise ValueError(f"rewards.{name}: unknown reward term {func_name!r}; allowed: {sorted(TERMS)}")
        if "weight" not in spec:
            raise ValueError(f"rewards.{name} needs a 'weight'")
        expected = set(list(inspect.signature(TERMS[func_name]).parameters)[1:])
        given = set(spec) - {"weight", "term"}
        if given != expected:
            raise ValueError(
                f"rewards.{name}: parameters {sorted(given)} given, term {func_name!r} takes {sorted(expected)}"
            )
        for key in given | {"weight"}:
            value = spec[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"rewards.{name}.{key} must be a finite number, got {value!r}")
        for key in given:
            if spec[key] <= 0:
                raise ValueError(f"rewards.{name}.{key} must be > 0, got {spec[key]!r}")


class RewardTerms:
    """The configured terms, resolved once.

    Args:
        terms: The validated ``rewards`` config (name -> ``{weight: w, term?: function name, **params}``).
    """

    def __init__(self, terms: dict[str, dict[str, Any]]) -> None:
        validate_reward_terms(terms)
        self.names = list(terms)
        self._resolved = []
        for name, spec in terms.items():
            params = {k: v for k, v in spec.items() if k not in ("weight", "term")}
            self._resolved.append((TERMS[spec.get("term", name)], float(spec["weight"]), params))
        self._needs_torques = any(func.__name__ in TORQUE_TERMS for func, _, _ in self._resolved)

    @property
    def needs_torques(self) -> bool:
        """True when a configured term reads the step's joint torques (:data:`TORQUE_TERMS`)."""
        return self._needs_torques

    @property
    def resolved(self) -> list[tuple[str, float, dict[str, float]]]:
        """``(function name, weight, params)`` of each term, in :attr:`names` order."""
        return [(func.__name__, weight, dict(params)) for func, weight, params in self._resolved]

    def __call__(self, s: StepQuantities) -> tuple[Array, list[Array]]:
        """Weighted sum of the terms.

        Returns:
            ``(reward, weighted value of each term in :attr:`names` order)``, each of shape (..., 2).
        """
        values = [weight * func(s, **params) for func, weight, params in self._resolved]
        total = s.pos_error * 0.0
        for v in values:
            total = total + v
        return total, values
