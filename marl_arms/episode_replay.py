"""Failure replay: a training curriculum that plays failed episodes again until they succeed.

The far-off tail of the final error (the arms pressed together, a lagging arm that settles short of its target)
comes from a few per cent of the episodes, so training sees those situations rarely. With ``replay_share > 0`` the
batched env keeps every training episode that failed (an arm ends more than the env's ``success_threshold`` off, or
the episode touched the other arm or itself) in a buffer and, at a reset, starts up to that share of the new
episodes from it instead of from ρ0: the same start and targets again. An entry is taken out of the buffer when it
is replayed and goes back in only if it fails again, so an episode is practised until the policy solves it; when the
buffer is full, the oldest entries make way. A simple form of prioritized level replay (Jiang, Grefenstette,
Rocktäschel, ICML 2021) with a binary score. Evaluation always uses ρ0.
"""

from __future__ import annotations

import torch

from marl_arms.kinematics import NUM_JOINTS


def check_replay(task: str, share: float, capacity: int) -> None:
    """Raises ``ValueError`` naming a bad failure-replay setting (see :class:`FailureReplay`)."""
    if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= share <= 1.0:
        raise ValueError(f"replay_share must be a number in [0, 1], got {share!r}")
    if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
        raise ValueError(f"replay_capacity must be an integer >= 1, got {capacity!r}")
    if share and task not in ("reach", "cross"):
        raise ValueError(f"replay_share replays static episodes (tasks 'reach', 'cross'), got {share!r} with "
                         f"task={task!r}; set replay_share=0")


class FailureReplay:
    """A fixed-size buffer of failed episodes (start configuration and target-generating joint angles).

    Args:
        capacity: Most episodes kept; when full, the oldest make way.
        dtype: Float dtype of the stored joint angles.
        device: Torch device of the buffer.
    """

    def __init__(self, capacity: int, dtype: torch.dtype, device: torch.device) -> None:
        self.capacity = capacity
        self.q0 = torch.zeros(capacity, 2, NUM_JOINTS, dtype=dtype, device=device)
        self.target_q = torch.zeros(capacity, 1, 2, NUM_JOINTS, dtype=dtype, device=device)
        self.valid = torch.zeros(capacity, dtype=torch.bool, device=device)
        self._age = torch.zeros(capacity, dtype=torch.long, device=device)
        self._clock = 0
        self.pushed = 0
        """Episodes stored so far (for the training log)."""
        self.replayed = 0
        """Episodes replayed so far."""

    def __len__(self) -> int:
        return int(self.valid.sum())

    def push(self, q0: torch.Tensor, target_q: torch.Tensor) -> None:
        """Stores failed episodes: free slots first, then the oldest.

        Args:
            q0: Start joint angles (rad). Shape: (k, 2, 7).
            target_q: Joint angles generating the targets. Shape: (k, 1, 2, 7).
        """
        k = min(len(q0), self.capacity)
        if k == 0:
            return
        q0, target_q = q0[-k:], target_q[-k:]
        slots = torch.where(self.valid, self._age, -1).argsort()[:k]  # free slots (-1) first, then the oldest
        self.q0[slots], self.target_q[slots] = q0, target_q
        self.valid[slots] = True
        self._age[slots] = self._clock + torch.arange(k, device=self._age.device)
        self._clock += k
        self.pushed += k

    def take(self, m: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """Removes and returns up to ``m`` stored episodes, drawn uniformly without replacement.

        Returns:
            ``(q0 (j, 2, 7), target_q (j, 1, 2, 7))`` with ``j = min(m, len(self))``.
        """
        stored = torch.nonzero(self.valid).flatten()
        order = torch.randperm(len(stored), generator=generator, device=generator.device)
        picked = stored[order[: min(m, len(stored))].to(stored.device)]
        self.valid[picked] = False
        self.replayed += len(picked)
        return self.q0[picked].clone(), self.target_q[picked].clone()
