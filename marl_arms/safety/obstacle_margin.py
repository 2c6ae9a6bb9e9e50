"""Obstacles as limits of the safety filter: each arm's clearance to them, and the margin of a moving one.

:func:`marl_arms.safety.safe_motion.safe_step` keeps every arm at least ``D + margin`` from the obstacles it is given
(:class:`ObstacleClearance`: the exact capsule distances of :mod:`marl_arms.robot.obstacle_distance`, the minimum over
the arm's three links and every obstacle slot). A static obstacle is given as it is. A moving one is somewhere else at
the next step, and the agents do not know where: its speed is at most ``max_speed`` at every instant, so at step
``t + 1`` it lies within ``max_speed · dt`` of where it is at ``t``. :func:`inflate_moving` grows each moving slot's
radius by that much around its place at ``t``; the moved obstacle lies inside the grown one (a translation by
``|δ| <= max_speed · dt`` moves every point of the capsule by ``|δ|``), so a step that keeps ``D + margin`` from the
grown obstacle keeps it from the real one at ``t + 1`` whatever its motion. The grown slot is also swept ahead along
the obstacle's velocity now (``lookahead_s``, :data:`DEFAULT_LOOKAHEAD_S`): a pass keeps its velocity, so the filter
starts an arm's retreat that long before the obstacle arrives instead of one step before, when it may be too late.
:func:`check_obstacle_speed` refuses an obstacle faster than what the grown radius covers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.layout_spec import obstacles_from_state, state_dim
from marl_arms.robot.obstacle_distance import arm_obstacle_clearance, link_obstacle_distances, link_segments
from marl_arms.robot.obstacles import CAPSULE, ObstacleBatch
from marl_arms.robot.torch_fk import TorchDualArmFK

DEFAULT_LOOKAHEAD_S = 1.0
"""How far ahead the filter sweeps each moving obstacle along its velocity (s). Measured on the moving-sphere preset,
1,000 episodes behind the evaluation filter (docs/obstacles.md): the IK's contact episodes 12.1 % (no sweep) -> 4.2 %
(1 s) -> 3.7 % (2 s), the main job's policy 7.2 % -> 5.7 % (1 s)."""

SPEED_TOLERANCE = 1e-6
"""Relative excess over the covered speed that :func:`check_obstacle_speed` lets pass (float32 rounding of a speed
at the bound; it moves an obstacle ~1e-8 m more per step, far inside the filter's ``TOLERANCE``)."""


def inflate_moving(obstacles: ObstacleBatch, moving: torch.Tensor, max_speed: float, dt: float,
                   velocities: torch.Tensor | None = None, lookahead_s: float = 0.0) -> ObstacleBatch:
    """The obstacles with each moving slot grown to where it can be one step later, and swept ahead.

    Each moving slot's radius grows by ``max_speed · dt`` around its place now: the obstacle lies inside it at the next
    step whatever its motion. With ``lookahead_s > 0`` the grown slot also sweeps along its current velocity: a
    sphere becomes the capsule from its centre now to ``centre + v · lookahead_s``; a capsule becomes the capsule
    along its midpoint's path with its half length added to the radius (which covers the segment at every point of
    the path). A pass keeps its velocity, so the swept slot holds every place it takes over the lookahead and the
    filter starts an arm's retreat that long before the obstacle arrives, instead of one step; for any other motion
    the one-step bound still holds (the swept slot contains the grown one). Not validated again (a per-step call; the
    inputs are a validated batch, e.g. ``ObstaclePaths.at(t)``).

    Args:
        obstacles: The obstacles at step ``t`` (``n`` slots for ``E`` episodes).
        moving: Which slots move (on the CPU, where the swept kinds are read without a device sync). Shape: (n,) bool.
        max_speed: Largest speed of a moving obstacle (m/s).
        dt: Step length (s).
        velocities: The obstacles' velocities now (m/s; needed with ``lookahead_s > 0``). Shape: (E, n, 3).
        lookahead_s: How far ahead each moving slot is swept along its velocity (s); 0: not swept.

    Returns:
        The same slots, radii grown where ``moving``, shape (E, n); swept, the moving slots are capsules.
    """
    grow = moving.to(device=obstacles.radii.device, dtype=obstacles.radii.dtype) * (max_speed * dt)  # (n,)
    radii = obstacles.radii + grow
    if lookahead_s <= 0.0 or not bool(moving.any()):
        return ObstacleBatch.unchecked(obstacles.kinds, obstacles.starts, obstacles.ends, radii)
    if velocities is None:
        raise ValueError(f"lookahead_s={lookahead_s!r} sweeps the moving obstacles along their velocities: pass them")
    mask = moving.to(obstacles.starts.device)
    centre = 0.5 * (obstacles.starts + obstacles.ends)
    half = 0.5 * (obstacles.ends - obstacles.starts).norm(dim=-1)  # (E, n): zero for spheres
    swept_end = centre + velocities.to(centre) * lookahead_s
    starts = torch.where(mask[:, None], centre, obstacles.starts)
    ends = torch.where(mask[:, None], swept_end, obstacles.ends)
    radii = torch.where(mask, radii + half, radii)
    return ObstacleBatch.unchecked(swept_kinds(obstacles.kinds, moving, lookahead_s), starts, ends, radii)


def swept_kinds(kinds: tuple[str, ...], moving: torch.Tensor, lookahead_s: float) -> tuple[str, ...]:
    """The slot kinds :func:`inflate_moving` returns: moving slots become capsules when swept."""
    if lookahead_s <= 0.0:
        return tuple(kinds)
    return tuple(CAPSULE if m else k for k, m in zip(kinds, moving.tolist()))


def check_lookahead(lookahead_s: float) -> None:
    """Raises ``ValueError`` naming a lookahead that is not a finite number >= 0 (s)."""
    if isinstance(lookahead_s, bool) or not isinstance(lookahead_s, (int, float)) \
            or not 0.0 <= lookahead_s < float("inf"):
        raise ValueError(f"lookahead_s must be a finite number >= 0 (s), got {lookahead_s!r}")


def check_obstacle_speed(speed: float | np.ndarray | torch.Tensor, covered: float, name: str = "max_speed") -> None:
    """Raises ``ValueError`` naming a moving obstacle's speed above the one the filter's margin covers.

    Args:
        speed: A speed, or the velocities of moving obstacles (m/s; shape (..., 3), the largest norm is checked).
        covered: The speed the filter's inflation covers (m/s): its radii grow by ``covered · dt`` per step.
        name: What ``speed`` is, for the message.
    """
    if isinstance(speed, (torch.Tensor, np.ndarray)):
        norms = np.linalg.norm(np.asarray(torch.as_tensor(speed).detach().cpu().double()).reshape(-1, 3), axis=-1)
        value = float(norms.max()) if norms.size else 0.0
    elif isinstance(speed, bool) or not isinstance(speed, (int, float)):
        raise ValueError(f"{name} must be a number (m/s), got {speed!r}")
    else:
        value = float(speed)
    if not math.isfinite(value) or value > covered * (1.0 + SPEED_TOLERANCE):
        raise ValueError(f"{name}={value!r} m/s: a moving obstacle with a speed above what the safety filter's margin "
                         f"covers ({covered!r} m/s, its radius grown by that speed · dt per step); filter with a "
                         f"covered speed of at least {value!r} m/s or slow the obstacles down")


@dataclass(frozen=True)
class ObstacleClearance:
    """Each arm's clearance to a batch of obstacles (the filter's obstacle limits; one set of obstacles per env row).

    Attributes:
        fk: The arms' forward kinematics.
        link_radii: Capsule radius of each link (upper arm, forearm, hand), metres. Length: 3.
        obstacles: ``n`` slots for each of the ``E`` env rows (moving ones already inflated by the caller).
    """

    fk: TorchDualArmFK
    link_radii: Sequence[float] | torch.Tensor
    obstacles: ObstacleBatch

    def __call__(self, q: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        """Clearance of candidate configurations of some env rows, each against its own row's obstacles.

        Args:
            q: Joint angles (rad), ``K`` candidates for each of ``R`` rows. Shape: (K, R, 2, 7).
            rows: Which env row each of the ``R`` columns is. Shape: (R,) int.

        Returns:
            Signed clearance of each arm (m): the minimum over its links and every obstacle slot. Shape: (K, R, 2).
        """
        k, r = q.shape[:2]
        index = rows.repeat(k)  # (K·R,): the row of each flattened candidate, candidate-major as q.reshape
        o = self.obstacles
        tiled = ObstacleBatch.unchecked(o.kinds, o.starts[index], o.ends[index], o.radii[index])
        starts, ends = link_segments(self.fk, q.reshape(k * r, *q.shape[2:]))
        return arm_obstacle_clearance(link_obstacle_distances(starts, ends, self.link_radii, tiled)).reshape(k, r, 2)


def state_obstacles(state: np.ndarray, config: EnvConfig, kinds: tuple[str, ...]
                    ) -> tuple[ObstacleBatch, torch.Tensor]:
    """The obstacles that global states describe, as a batch, and their velocities.

    Args:
        state: Global states (:func:`marl_arms.envs.layout_spec.state_dim` slots). Shape: (E, S).
        config: The env config (with obstacles).
        kinds: The kinds of the slots to take, the first ``len(kinds)`` of the config's (static first).

    Returns:
        ``(obstacles (E episodes, world frame, float64), velocities (E, n, 3))``.

    Raises:
        ValueError: a state of the wrong shape, or a bad obstacle.
    """
    state = np.asarray(state, dtype=np.float64)
    if state.ndim != 2 or state.shape[1] != state_dim(config):
        raise ValueError(f"state must have shape (E, {state_dim(config)}) with this config's obstacles, got "
                         f"{state.shape}")
    n = len(kinds)
    starts, ends, radii, velocities = (torch.as_tensor(np.ascontiguousarray(v[:, :n]))
                                       for v in obstacles_from_state(state, config))
    return ObstacleBatch(kinds, starts, ends, radii), velocities
