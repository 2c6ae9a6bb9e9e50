"""The core of the safety filter: how far each arm may move this step without coming closer than ``D + margin``.

One function, shared by the evaluation-time :class:`marl_arms.safety.SafetyFilter` (numpy controllers on the coal
ParallelEnv) and the batched env's in-the-loop filter (``BatchedDualArmEnv(safety_filter_margin=...)``, shielded
training). Both therefore make the same choice on the same step.

Given the joint motion ``Δq`` both arms ask for, the candidates are ``q + (α_0 Δq_0, α_1 Δq_1)`` (within the joint
limits) for pairs of speed factors ``α`` from ``levels``: first every pair that moves both arms forward (``α ≥ 0``),
the largest total motion first; then the *back-off* pairs, where one arm moves forward and the other backs off along
its own motion (a negative level), so that the first can pass; standing still (``α = (0, 0)``) last. The first
candidate whose inter-arm clearance and both self distances stay at least ``D + margin`` wins; where the arms are
already closer than that, the first one that does not bring them closer. Standing still always qualifies.

Without the back-off pairs two arms that push into each other stop there for good (a deadlock: the deterministic
policy asks for the same motion again); with them one yields. On the default run's policy behind the filter (1,000
episodes, seed 20000) the back-off level -0.25 cut the mean error from 6.3 / 5.6 to 5.1 / 4.1 mm per arm.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import torch

DEFAULT_LEVELS = (1.0, 0.5, 0.25, 0.0, -0.25)
"""Speed factors tried per arm (see :func:`speed_pairs` for the order; a negative one backs the arm off)."""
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
    bad = [v for v in levels if isinstance(v, bool) or not isinstance(v, (int, float)) or not -1.0 <= v <= 1.0]
    if bad or 1.0 not in levels or 0.0 not in levels:
        raise ValueError(f"safety filter levels must be numbers in [-1, 1] including 1 and 0, got {list(levels)!r}")


def speed_pairs(levels: Sequence[float] = DEFAULT_LEVELS) -> torch.Tensor:
    """The candidate speed factor pairs in the order they are tried. Shape: (C, 2).

    Forward pairs (both ``≥ 0``, not both 0) by decreasing total motion, (1, 1) first; then back-off pairs (one arm
    ``≥ 0``, the other negative) by decreasing forward motion; then (0, 0). Pairs where both arms back off are not
    tried.
    """
    ordered = sorted(set(levels), reverse=True)
    forward = sorted(((a, b) for a, b in itertools.product([v for v in ordered if v >= 0], repeat=2) if a + b > 0),
                     key=lambda p: -sum(p))
    back_off = sorted(((a, b) for a, b in itertools.product(ordered, repeat=2) if min(a, b) < 0 <= max(a, b)),
                      key=lambda p: -max(p))
    return torch.tensor(forward + back_off + [(0.0, 0.0)], dtype=torch.float64)


def required_distance(current: torch.Tensor, threshold: float, margin: float) -> torch.Tensor:
    """Smallest acceptable next distance: ``D + margin``, or the current one where closer (m). Shape as ``current``."""
    return torch.clamp(current, min=threshold + TOLERANCE).clamp(max=threshold + margin)


def safe_step(q: torch.Tensor, step: torch.Tensor, current: tuple[torch.Tensor, torch.Tensor],
              distances: Distances, pairs: torch.Tensor, limits: tuple[torch.Tensor, torch.Tensor], threshold: float,
              margin: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The first acceptable candidate configuration and its speed factors (see the module docstring).

    Only rows whose full step fails the check evaluate the other candidates, so a step where nothing is near costs one
    distance call.

    Args:
        q: Joint angles now (rad). Shape: (E, 2, 7).
        step: The motion asked for, ``q_next - q`` (rad). Shape: (E, 2, 7).
        current: ``(clearance (E,), self distance (E, 2))`` at ``q`` (m).
        distances: The distance kernels (see :data:`Distances`).
        pairs: Candidate speed factors from :func:`speed_pairs`, (1, 1) first and (0, 0) last. Shape: (C, 2).
        limits: Lower and upper joint limits (rad); a backed-off candidate is clipped to them. Shapes: (7,).
        threshold: The collision threshold D (m).
        margin: Clearance kept above D (m).

    Returns:
        ``(q_next (E, 2, 7), α (E, 2))``: the chosen configuration (``q + step`` where that is safe) and the speed
        factor per env and arm (1 where the step is safe as asked).
    """
    need_c = required_distance(current[0], threshold, margin)
    need_s = required_distance(current[1], threshold, margin)
    q_next = q + step
    clearance, self_d = distances(q_next)
    ok = (clearance >= need_c) & (self_d >= need_s).all(-1)
    alpha = torch.ones(q.shape[0], 2, dtype=q.dtype, device=q.device)
    rows = torch.nonzero(~ok).flatten()
    if len(rows) == 0:
        return q_next, alpha
    factors = pairs[1:].to(q)  # (C - 1, 2): the full step is known to fail
    lower, upper = (torch.as_tensor(v).to(q) for v in limits)
    cand = torch.clamp(q[rows][None] + factors[:, None, :, None] * step[rows][None], lower, upper)  # (C - 1, R, 2, 7)
    clearance, self_d = distances(cand.reshape(-1, *q.shape[1:]))
    clearance, self_d = clearance.reshape(len(factors), len(rows)), self_d.reshape(len(factors), len(rows), 2)
    ok = (clearance >= need_c[rows]) & (self_d >= need_s[rows]).all(-1)
    ok[-1] = True  # standing still
    pick = ok.to(torch.uint8).argmax(0)
    q_next, alpha = q_next.clone(), alpha.clone()
    q_next[rows], alpha[rows] = cand[pick, torch.arange(len(rows), device=q.device)], factors[pick]
    return q_next, alpha
