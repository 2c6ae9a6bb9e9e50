"""The joint-space goal of ``observe_joint_goal``: both arms' IK solution for an episode's targets.

Solved once per episode from what a user has at the start (the Cartesian targets and the start joints, never the
joint angles that generated the targets), the same way in the numpy simulator and the batched env:

1. per arm, damped-least-squares position IK (:func:`marl_arms.control.ik.solve_ik_from`) from
   :data:`GOAL_STARTS` starts: the start joints, then fixed configurations (the same for every episode, so each
   episode's goal does not depend on the batch it is solved in);
2. of the ``GOAL_STARTS²`` pairs of per-arm solutions, the one nearest the start joints (Euclidean, both arms)
   among those whose arms both reach their target within :data:`GOAL_TOLERANCE` and that are collision-free
   (inter-arm clearance and both self distances ≥ D); failing that, pairs that reach their targets come before
   free ones, then the nearest.

:class:`EpisodePool` lets the batched env solve goals for many episodes in one call: auto-resets of a few envs per
step then cost a slice of a pool instead of a small IK call each.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from marl_arms.control.ik import pair_distances, random_configs, solve_ik_from
from marl_arms.robot.kinematics import NUM_JOINTS

GOAL_STARTS = 4
"""IK starts per arm: the start joints and ``GOAL_STARTS - 1`` fixed configurations."""
GOAL_ITERATIONS = 30
"""DLS iterations per start (99.4 % of random reach targets within 0.5 mm with 4 starts; 83 % from the start alone)."""
GOAL_TOLERANCE = 1e-3
"""A start's solution reaches its target when its position error is below this (m)."""
GOAL_SEED = 0
"""Seed of the fixed starts."""


def fixed_starts(like: torch.Tensor) -> torch.Tensor:
    """The fixed IK starts, uniform in the joint ranges from :data:`GOAL_SEED`. Shape: (GOAL_STARTS - 1, 1, 7)."""
    generator = torch.Generator().manual_seed(GOAL_SEED)
    return random_configs((GOAL_STARTS - 1, 1), generator, like)


def joint_goals(q0: torch.Tensor, targets: torch.Tensor, base_poses: torch.Tensor,
                link_radii: tuple[float, float, float], threshold: float) -> torch.Tensor:
    """Both arms' joint-space goals for their targets (float64 inside; rows independent of each other).

    Args:
        q0: Start joint angles (rad). Shape: (k, 2, 7).
        targets: World targets of both arms (m). Shape: (k, 2, 3).
        base_poses: World base poses of the arms. Shape: (2, 4, 4).
        link_radii: Capsule radii (m).
        threshold: The collision threshold D (m).

    Returns:
        Goal joint angles within the limits, in ``q0``'s dtype and device. Shape: (k, 2, 7).
    """
    k = q0.shape[0]
    kw = {"dtype": torch.float64, "device": q0.device}
    start, tgt = q0.to(**kw).reshape(1, -1, NUM_JOINTS), targets.to(**kw).reshape(-1, 3)
    poses = torch.as_tensor(base_poses, **kw)
    starts = torch.cat([start, fixed_starts(start).expand(-1, start.shape[1], -1)], 0)  # (R, 2k, 7)
    q, err = solve_ik_from(starts, tgt, poses.expand(k, 2, 4, 4).reshape(-1, 4, 4), GOAL_ITERATIONS)
    q, err = q.reshape(GOAL_STARTS, k, 2, NUM_JOINTS), err.reshape(GOAL_STARTS, k, 2)
    i, j = torch.meshgrid(torch.arange(GOAL_STARTS), torch.arange(GOAL_STARTS), indexing="ij")
    i, j = i.flatten(), j.flatten()  # pair p: arm 0 from start i[p], arm 1 from start j[p]
    pairs = torch.stack([q[i, :, 0], q[j, :, 1]], 2)  # (P, k, 2, 7)
    reached = (err[i, :, 0] < GOAL_TOLERANCE) & (err[j, :, 1] < GOAL_TOLERANCE)  # (P, k)
    clearance, self_d = pair_distances(pairs, poses, link_radii)
    free = (clearance >= threshold) & (self_d >= threshold).all(-1)
    distance = (pairs - start.reshape(1, k, 2, NUM_JOINTS)).flatten(2).norm(dim=-1)  # (P, k)
    score = distance + 1e3 * (~reached).to(torch.float64) + 1e2 * (~free).to(torch.float64)
    best = score.argmin(0)
    return pairs[best, torch.arange(k)].to(q0.dtype)


class EpisodePool:
    """Episodes drawn and given their goals in batches of at least ``size``, handed out in order.

    Args:
        sample: ``k -> (q0 (k, 2, 7), targets (3, 2, S, k), target_q (k, S, 2, 7))``, the env's sampler.
        solve: ``(q0 (k, 2, 7), targets (k, 2, 3)) -> goals (k, 2, 7)``.
        size: Smallest batch drawn at once.
    """

    def __init__(self, sample: Callable[[int], tuple[torch.Tensor, torch.Tensor, torch.Tensor]],
                 solve: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], size: int) -> None:
        self._sample, self._solve, self.size = sample, solve, int(size)
        self._left: tuple[torch.Tensor, ...] | None = None

    def clear(self) -> None:
        """Drops the episodes drawn but not handed out (after the sampler is reseeded)."""
        self._left = None

    def take(self, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """The next ``k`` episodes: ``(q0 (k, 2, 7), targets (3, 2, S, k), target_q (k, S, 2, 7), goals (k, 2, 7))``."""
        have = 0 if self._left is None else self._left[0].shape[0]
        if have < k:
            q0, targets, target_q = self._sample(max(self.size, k - have))
            new = (q0, targets, target_q, self._solve(q0, targets[:, :, 0].permute(2, 1, 0)))
            self._left = new if self._left is None else tuple(
                torch.cat([old, fresh], -1 if n == 1 else 0) for n, (old, fresh) in enumerate(zip(self._left, new)))
        left = self._left
        out = (left[0][:k], left[1][..., :k], left[2][:k], left[3][:k])
        self._left = (left[0][k:], left[1][..., k:], left[2][k:], left[3][k:])
        return out
