"""Obstacles as limits of the safety filter: each arm's clearance to them, and the margin of a moving one.

:func:`marl_arms.safety.safe_motion.safe_step` keeps every arm at least ``D + margin`` from the obstacles it is given
(:class:`ObstacleClearance`: the exact capsule distances of :mod:`marl_arms.robot.obstacle_distance`, the minimum over
the arm's three links and every obstacle slot). A static obstacle is given as it is. A moving one is somewhere else at
the next step, and the agents do not know where: its speed is at most ``max_speed`` at every instant, so at step
``t + 1`` it lies within ``max_speed · dt`` of where it is at ``t``. :func:`inflate_moving` grows each moving slot's
radius by that much around its place at ``t``; the moved obstacle lies inside the grown one (a translation by
``|δ| <= max_speed · dt`` moves every point of the capsule by ``|δ|``), so a step that keeps ``D + margin`` from the
grown obstacle keeps it from the real one at ``t + 1`` whatever its motion. :func:`check_obstacle_speed` refuses an
obstacle faster than what the grown radius covers.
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
from marl_arms.robot.obstacles import ObstacleBatch
from marl_arms.robot.torch_fk import TorchDualArmFK

SPEED_TOLERANCE = 1e-6
"""Relative excess over the covered speed that :func:`check_obstacle_speed` lets pass (float32 rounding of a speed
at the bound; it moves an obstacle ~1e-8 m more per step, far inside the filter's ``TOLERANCE``)."""


def inflate_moving(obstacles: ObstacleBatch, moving: torch.Tensor, max_speed: float, dt: float) -> ObstacleBatch:
    """The obstacles with each moving slot's radius grown by ``max_speed · dt``: where it can be one step later.

    Not validated again (a per-step call; the inputs are a validated batch, e.g. ``ObstaclePaths.at(t)``).

    Args:
        obstacles: The obstacles at step ``t`` (``n`` slots for ``E`` episodes).
        moving: Which slots move. Shape: (n,) bool.
        max_speed: Largest speed of a moving obstacle (m/s).
        dt: Step length (s).

    Returns:
        The same slots; radii ``r + max_speed · dt`` where ``moving``, shape (E, n).
    """
    grow = moving.to(device=obstacles.radii.device, dtype=obstacles.radii.dtype) * (max_speed * dt)  # (n,)
    return ObstacleBatch.unchecked(obstacles.kinds, obstacles.starts, obstacles.ends, obstacles.radii + grow)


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
