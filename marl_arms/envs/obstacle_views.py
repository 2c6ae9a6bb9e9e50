"""What the agents and the centralised critic see of the obstacles (numpy or torch, any leading batch shape).

One definition for the ParallelEnv (numpy, coal's contacts) and the batched env (torch, the closed-form contacts), so
the two assemble the same slots (:mod:`marl_arms.envs.layout_spec`: :data:`OBSTACLE_STATE_SLOTS`,
:data:`OBSTACLE_OBS_SLOTS`):

* **state** (world frame): per slot its axis start, axis end, radius and velocity, then each arm's clearance to the
  obstacles;
* **observation of arm i** (its own base frame): per slot, nearest to the arm first, the axis start, end, radius,
  velocity, the vector from the arm's nearest link surface point to the obstacle's nearest surface point, and that
  signed clearance. The agents see where the obstacles are and how fast they move now, not where they will go.
"""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.backend import Array, namespace
from marl_arms.robot.collision import AXIS_CONTACT


def _take(x: Array, index: Array, axis: int) -> Array:
    """``x`` gathered along ``axis`` at ``index`` (same number of dimensions, broadcast on the others)."""
    if namespace(x) is np:
        return np.take_along_axis(x, index, axis)
    shape = list(x.shape)
    shape[axis] = index.shape[axis]
    return x.gather(axis, index.expand(shape))


def slot_contacts(distance: Array, link_points: Array, obstacle_points: Array) -> tuple[Array, Array]:
    """Per arm and obstacle slot, the clearance of its nearest link and the vector between the nearest points.

    Args:
        distance: Signed link-obstacle distances (m). Shape: (..., 2, 3, n).
        link_points: Nearest points on the links' surfaces (world). Shape: (..., 2, 3, n, 3).
        obstacle_points: Nearest points on the obstacles' surfaces (world). Shape: (..., 2, 3, n, 3).

    Returns:
        ``(clearance (..., 2, n), vector link point -> obstacle point (..., 2, n, 3))``; the vector is
        ``distance · normal``, what :meth:`~marl_arms.robot.obstacle_distance.CoalObstacleChecker.slot_contacts`
        gives on the ParallelEnv.
    """
    xp = namespace(distance)
    link = xp.argmin(distance, -2)[..., None, :]  # (..., 2, 1, n)
    vector = _take(obstacle_points - link_points, link[..., None], -3)[..., 0, :, :]
    return _take(distance, link, -2)[..., 0, :], vector


def obstacle_state(starts: Array, ends: Array, radii: Array, velocities: Array, clearance: Array) -> Array:
    """The state's obstacle block.

    Args:
        starts: Axis starts (world). Shape: (..., n, 3).
        ends: Axis ends (world). Shape: (..., n, 3).
        radii: Radii. Shape: (..., n).
        velocities: Velocities (world, m/s). Shape: (..., n, 3).
        clearance: Per arm and slot clearance (:func:`slot_contacts`). Shape: (..., 2, n).

    Returns:
        Shape: (..., 10 n + 2).
    """
    xp = namespace(starts)
    slots = xp.concatenate([starts, ends, radii[..., None], velocities], -1)
    return xp.concatenate([slots.reshape(*slots.shape[:-2], -1), xp.amin(clearance, -1)], -1)


def obstacle_observations(base_rot: Array, base_pos: Array, starts: Array, ends: Array, radii: Array,
                          velocities: Array, clearance: Array, vector: Array) -> Array:
    """Each arm's obstacle slots in its own base frame, nearest first.

    Args:
        base_rot: Each arm's base rotation (world). Shape: (2, 3, 3).
        base_pos: Each arm's base origin (world). Shape: (2, 3).
        starts: Axis starts (world). Shape: (..., n, 3).
        ends: Axis ends (world). Shape: (..., n, 3).
        radii: Radii. Shape: (..., n).
        velocities: Velocities (world, m/s). Shape: (..., n, 3).
        clearance: Per arm and slot clearance. Shape: (..., 2, n).
        vector: Per arm and slot, nearest link point -> nearest obstacle point (world). Shape: (..., 2, n, 3).

    Returns:
        Shape: (..., 2, 14 n).
    """
    xp = namespace(starts)
    local = lambda p: (p[..., None, :, :] - base_pos[:, None, :]) @ base_rot  # noqa: E731 - R_iᵀ (p - t_i)
    turn = lambda v: v @ base_rot  # noqa: E731 - R_iᵀ v of (..., 2, n, 3) or (..., 1, n, 3), per arm
    features = xp.concatenate([
        local(starts), local(ends), xp.broadcast_to(radii[..., None, :, None], clearance.shape + (1,)),
        turn(velocities[..., None, :, :]), turn(vector), clearance[..., None],
    ], -1)  # (..., 2, n, 14)
    stable = np.argsort(clearance, -1, kind="stable") if xp is np else clearance.argsort(dim=-1, stable=True)
    order = stable[..., None]
    features = _take(features, order, -2)
    return features.reshape(*features.shape[:-2], -1)



# ----------------------------------------------------------------------------------------------------------------
# the batched env's layout: xyz (or feature) first, batch last (contiguous reductions and gathers)
# ----------------------------------------------------------------------------------------------------------------


def slot_contacts_xyz_first(gap: torch.Tensor, distance: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`slot_contacts` from the link-obstacle gaps, batch last.

    Args:
        gap: Vectors from each link axis's closest point to each obstacle axis's
            (:func:`~marl_arms.robot.obstacle_distance.link_obstacle_gaps_xyz_first`). Shape: (3, 2, 3, n, B).
        distance: The pairs' signed surface distances. Shape: (2, 3, n, B).

    Returns:
        ``(clearance (2, n, B), vector (3, 2, n, B))``: per arm and slot its nearest link's clearance and
        ``distance · normal`` (zero where the axes meet, as the normal is then undefined).
    """
    axis = (gap * gap).sum(0).sqrt()
    scale = torch.where(axis > AXIS_CONTACT, distance / axis.clamp_min(AXIS_CONTACT), 0.0)
    clearance, link = distance.min(1)  # (2, n, B)
    vector = (gap * scale).gather(2, link[None, :, None].expand(3, -1, 1, -1, -1))[:, :, 0]
    return clearance, vector


def obstacle_state_feature_first(starts: torch.Tensor, ends: torch.Tensor, radii: torch.Tensor,
                                 velocities: torch.Tensor, clearance: torch.Tensor) -> torch.Tensor:
    """:func:`obstacle_state`, feature first: starts, ends, velocities (3, n, B), radii (n, B), clearance (2, n, B)
    -> (10 n + 2, B)."""
    slots = torch.cat([starts, ends, radii[None], velocities], 0)  # (10, n, B)
    return torch.cat([slots.transpose(0, 1).reshape(-1, slots.shape[-1]), clearance.amin(1)], 0)


def obstacle_observations_feature_first(base_rot: torch.Tensor, base_pos: torch.Tensor, starts: torch.Tensor,
                                        ends: torch.Tensor, radii: torch.Tensor, velocities: torch.Tensor,
                                        clearance: torch.Tensor, vector: torch.Tensor) -> torch.Tensor:
    """:func:`obstacle_observations` for the batched env.

    Args:
        base_rot: Each arm's base rotation. Shape: (2, 3, 3).
        base_pos: Each arm's base origin. Shape: (2, 3).
        starts: Axis starts (world). Shape: (3, n, B).
        ends: Axis ends. Shape: (3, n, B).
        radii: Radii. Shape: (n, B).
        velocities: Velocities. Shape: (3, n, B).
        clearance: Per arm and slot. Shape: (2, n, B).
        vector: Per arm and slot, nearest link point -> nearest obstacle point. Shape: (3, 2, n, B).

    Returns:
        Shape: (B, 2, 14 n), the obstacles of each arm nearest first.
    """
    turn = base_rot.transpose(1, 2)  # R_iᵀ, (2, 3, 3)
    offset = (turn @ base_pos[..., None])[..., 0].T[:, :, None, None]  # R_iᵀ t_i, (3, 2, 1, 1)
    local = lambda p: torch.einsum("aij,jnb->ianb", turn, p) - offset  # noqa: E731 - R_iᵀ (p - t_i), (3, 2, n, B)
    direction = lambda v: torch.einsum("aij,jnb->ianb", turn, v)  # noqa: E731
    n, b = radii.shape
    features = torch.cat([local(starts), local(ends), radii[None, None].expand(1, 2, n, b), direction(velocities),
                          torch.einsum("aij,janb->ianb", turn, vector), clearance[None]], 0)  # (14, 2, n, B)
    order = clearance.argsort(dim=1, stable=True)  # (2, n, B)
    features = features.gather(2, order[None].expand(features.shape[0], -1, -1, -1))
    return features.permute(3, 1, 2, 0).reshape(b, 2, -1)
