"""The core of the safety filter: how far each arm may move this step without coming closer than ``D + margin``.

One function, shared by the evaluation-time :class:`marl_arms.safety.SafetyFilter` (numpy controllers on the coal
ParallelEnv) and the batched env's in-the-loop filter (``BatchedDualArmEnv(safety_filter_margin=...)``, shielded
training). Both therefore make the same choice on the same step.

Given the joint motion ``Δq`` both arms ask for, the candidates are ``q + (α_0 Δq_0, α_1 Δq_1)`` for every pair of
speed factors ``α`` from ``levels``, the largest total motion first. The first candidate whose inter-arm clearance and
both self distances stay at least ``D + margin`` wins; where the arms are already closer than that, the first one that
does not bring them closer. Standing still (``α = (0, 0)``) always qualifies.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import torch

DEFAULT_LEVELS = (1.0, 0.5, 0.25, 0.0)
"""Speed factors tried per arm (every pair is tried, the largest total motion first)."""
DEFAULT_MARGIN = 0.003
"""Clearance kept above D where the arms are not already closer (m)."""
TOLERANCE = 1e-5
"""Below ``D + TOLERANCE`` only standing still is accepted (m; covers the kernels' rounding against coal)."""

Distances = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
"""``q (B, 2, 7) -> (inter-arm clearance (B,), self distance (B, 2))`` (m)."""


def check_safety_filter(margin: float, levels: Sequence[float] = DEFAULT_LEVELS) -> None:
    """Raises ``ValueError`` naming a bad margin (a number in [0, 0.1] m) or bad speed levels."""
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0.0 <= margin <= 0.1:
        raise ValueError(f"safety filter margin must be a number in [0, 0.1] m, got {margin!r}")
    bad = [v for v in levels if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0]
    if bad or 1.0 not in levels or 0.0 not in levels:
        raise ValueError(f"safety filter levels must be numbers in [0, 1] including 1 and 0, got {list(levels)!r}")


def speed_pairs(levels: Sequence[float] = DEFAULT_LEVELS) -> torch.Tensor:
    """Every pair of per-arm speed factors, the largest total first: (1, 1) first, (0, 0) last. Shape: (C, 2)."""
    pairs = sorted(itertools.product(sorted(set(levels), reverse=True), repeat=2), key=lambda p: -sum(p))
    return torch.tensor(pairs, dtype=torch.float64)


def required_distance(current: torch.Tensor, threshold: float, margin: float) -> torch.Tensor:
    """Smallest acceptable next distance: ``D + margin``, or the current one where closer (m). Shape as ``current``."""
    return torch.clamp(current, min=threshold + TOLERANCE).clamp(max=threshold + margin)


def safe_speed(q: torch.Tensor, step: torch.Tensor, current: tuple[torch.Tensor, torch.Tensor],
               distances: Distances, pairs: torch.Tensor, threshold: float, margin: float) -> torch.Tensor:
    """Per-arm speed factor of the first acceptable candidate (see the module docstring).

    Only rows whose full step fails the check evaluate the other candidates, so a step where nothing is near costs one
    distance call.

    Args:
        q: Joint angles now (rad). Shape: (E, 2, 7).
        step: The motion asked for, ``q_next - q`` (rad). Shape: (E, 2, 7).
        current: ``(clearance (E,), self distance (E, 2))`` at ``q`` (m).
        distances: The distance kernels (see :data:`Distances`).
        pairs: Candidate speed factors from :func:`speed_pairs`, (1, 1) first and (0, 0) last. Shape: (C, 2).
        threshold: The collision threshold D (m).
        margin: Clearance kept above D (m).

    Returns:
        ``α`` per env and arm; 1 where the step is safe as asked. Shape: (E, 2).
    """
    need_c = required_distance(current[0], threshold, margin)
    need_s = required_distance(current[1], threshold, margin)
    clearance, self_d = distances(q + step)
    ok = (clearance >= need_c) & (self_d >= need_s).all(-1)
    alpha = torch.ones(q.shape[0], 2, dtype=q.dtype, device=q.device)
    rows = torch.nonzero(~ok).flatten()
    if len(rows) == 0:
        return alpha
    factors = pairs[1:].to(q)  # (C - 1, 2): the full step is known to fail
    cand = q[rows][None] + factors[:, None, :, None] * step[rows][None]  # (C - 1, R, 2, 7)
    clearance, self_d = distances(cand.reshape(-1, *q.shape[1:]))
    clearance, self_d = clearance.reshape(len(factors), len(rows)), self_d.reshape(len(factors), len(rows), 2)
    ok = (clearance >= need_c[rows]) & (self_d >= need_s[rows]).all(-1)
    ok[-1] = True  # standing still
    alpha[rows] = factors[ok.to(torch.uint8).argmax(0)]
    return alpha
