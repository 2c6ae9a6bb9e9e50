"""The core of the safety filter: how far each arm may move this step without coming closer than ``D + margin``.

One function, shared by the evaluation-time :class:`marl_arms.safety.filter.SafetyFilter` (numpy controllers on the coal
ParallelEnv) and the batched env's in-the-loop filter (``BatchedDualArmEnv(safety_filter_margin=...)``, shielded
training). Both therefore make the same choice on the same step.

Given the joint motion ``Δq`` both arms ask for, the candidates are, in the order tried:

1. ``Δq`` itself;
2. the *slide* (:func:`slide`): ``Δq`` minus the part that closes in on a distance limit, to first order (a one-step
   control-barrier projection), and half of it; the motion along the other arm or the own links stays;
3. ``q + (α_0 Δq_0, α_1 Δq_1)`` for pairs of speed factors ``α ≥ 0`` from ``levels``, the largest total motion first;
4. the *back-off* pairs: one arm moves forward while the other backs off along its own motion (a negative level), so
   that the first can pass;
5. standing still (``α = (0, 0)``).

Slid and backed-off candidates are clipped to what one step can reach. The first candidate whose inter-arm clearance
and both self distances stay at least ``D + margin`` wins; where the arms are already closer than that, the first one
that does not bring them closer. Standing still always qualifies.

With obstacles (:class:`marl_arms.safety.obstacle_margin.ObstacleClearance`), each arm's obstacle clearance is one more
limit of the same kind: at least ``D + margin``, or no closer where the arm already is; the slide's projection gains
its two gradients. The caller grows each moving obstacle by what it can move in one step
(:func:`marl_arms.safety.obstacle_margin.inflate_moving`), so standing still need not qualify any more: where no
candidate keeps every limit, the one with the largest obstacle clearance (both arms' minimum) among those that keep
the inter-arm and self limits wins (standing still keeps those always). Without obstacles nothing changes.

Slowing down alone turns a collision into a deadlock: two arms that push into each other, or an arm that folds onto
itself, stop there for good, because the deterministic policy asks for the same motion again. The slide and the
back-off let the arms go around and give way instead; the README's results show what each costs in millimetres.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import torch

from marl_arms.config import EnvConfig

DEFAULT_LEVELS = (1.0, 0.5, 0.25, 0.0, -0.25)
"""Speed factors tried per arm (see :func:`speed_pairs` for the order; a negative one backs the arm off)."""
DEFAULT_MARGIN = 0.003
"""Clearance kept above D where the arms are not already closer (m)."""
FD_STEP = 1e-3
"""Joint step of the forward-difference distance gradients of :func:`slide` (rad)."""
SLIDE_BUFFER = 5e-4
"""Extra distance :func:`slide` asks of its linearisation, so that the exact check passes more often (m)."""
MIN_SLIDE = 0.25
"""A slide that keeps less than this share of the asked motion (norm) is skipped: head-on, the back-off goes first."""
TOLERANCE = 1e-5
"""Below ``D + TOLERANCE`` only standing still is accepted (m; covers the kernels' rounding against coal)."""

Distances = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
"""``q (B, 2, 7) -> (inter-arm clearance (B,), self distance (B, 2))`` (m)."""
ObstacleDistances = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""``(q (K, R, 2, 7), rows (R,)) -> each arm's obstacle clearance (K, R, 2)`` (m): ``K`` candidates of each of the env
rows ``rows``, each against its own row's obstacles (:class:`marl_arms.safety.obstacle_margin.ObstacleClearance`)."""


def check_kinematic(config: EnvConfig) -> None:
    """Raises ``ValueError`` unless ``config`` moves its arms kinematically: the filter projects one kinematic step,
    and a torque-driven arm cannot stop within a step, so its guarantee would not hold (``dynamics: torque``)."""
    if config.dynamics != "kinematic":
        raise ValueError(f"the safety filter projects one kinematic step and needs dynamics 'kinematic', got "
                         f"{config.dynamics!r}: a torque-driven arm cannot stop within a step, so its guarantee "
                         "would not hold (the evaluation's filter of torque-driven arms is "
                         "marl_arms.safety.braking_filter.BrakingFilter)")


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


def reachable_box(q: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor, action_mode: str,
                  max_step: float) -> tuple[torch.Tensor, torch.Tensor]:
    """What one step can reach: the joint limits and, in ``delta`` mode, ``max_step`` either way (rad).

    Args:
        q: Joint angles now (rad). Shape: (E, 2, 7).
        lower: Lower joint limits (rad). Shape: (7,).
        upper: Upper joint limits (rad). Shape: (7,).
        action_mode: ``delta`` or ``absolute`` (any configuration within the limits is one step away).
        max_step: Largest joint motion per step in ``delta`` mode (rad).

    Returns:
        ``(low, high)``, each of shape (E, 2, 7).
    """
    lower, upper = lower.to(q).expand_as(q), upper.to(q).expand_as(q)
    if action_mode == "absolute":
        return lower, upper
    return torch.maximum(lower, q - max_step), torch.minimum(upper, q + max_step)


def speed_margin(actions: torch.Tensor, margin: float, fast_margin: float) -> torch.Tensor:
    """A margin that grows with the motion asked for: ``margin`` at rest, ``fast_margin`` at full speed, linear in
    between in the largest ``|action|`` of the env's two arms (each action in [-1, 1] of its range). A step at full
    speed sweeps the links farthest, and a policy imitating a filter's answer errs most there. Shapes: actions
    (N, 2, A) -> (N,)."""
    speed = actions.abs().flatten(1).amax(1).clamp(max=1.0)
    return margin + (fast_margin - margin) * speed


def required_distance(current: torch.Tensor, threshold: float, margin: float | torch.Tensor) -> torch.Tensor:
    """Smallest acceptable next distance: ``D + margin``, or the current one where closer (m). Shape as ``current``
    (E,) or (E, 2); ``margin`` a number or one per row, shape (E,)."""
    floor = torch.clamp(current, min=threshold + TOLERANCE)
    if isinstance(margin, torch.Tensor):
        return torch.minimum(floor, threshold + margin.to(current).reshape(-1, *([1] * (current.dim() - 1))))
    return floor.clamp(max=threshold + margin)


def _bumped(q: torch.Tensor, h: float) -> torch.Tensor:
    """``q`` (R, 2, 7) with each of its 14 joints in turn moved by ``h``. Shape: (14, R, 2, 7)."""
    r, dof = q.shape[0], q.shape[1] * q.shape[2]
    bumped = q[None].repeat(dof, 1, 1, 1)  # (14, R, 2, 7)
    bumped.view(dof, r, dof)[torch.arange(dof), :, torch.arange(dof)] += h
    return bumped


def _gradients(q: torch.Tensor, current: tuple[torch.Tensor, torch.Tensor], distances: Distances,
               h: float = FD_STEP) -> torch.Tensor:
    """Forward-difference gradients of the clearance and both self distances. Shape: (3, R, 2, 7) for q (R, 2, 7)."""
    r, dof = q.shape[0], q.shape[1] * q.shape[2]
    bumped = _bumped(q, h)
    clearance, self_d = distances(bumped.reshape(-1, *q.shape[1:]))
    values = torch.cat([clearance.reshape(dof, r, 1), self_d.reshape(dof, r, 2)], -1)  # (14, R, 3)
    now = torch.cat([current[0][:, None], current[1]], -1)  # (R, 3)
    return ((values - now) / h).permute(2, 1, 0).reshape(3, r, *q.shape[1:])


def _obstacle_gradients(q: torch.Tensor, current: torch.Tensor, clearance: Callable[[torch.Tensor], torch.Tensor],
                        h: float = FD_STEP) -> torch.Tensor:
    """Forward-difference gradients of both arms' obstacle clearance (``current`` (R, 2) at ``q`` (R, 2, 7);
    ``clearance`` maps (K, R, 2, 7) to (K, R, 2)). Shape: (2, R, 2, 7)."""
    values = clearance(_bumped(q, h))  # (14, R, 2)
    return ((values - current) / h).permute(2, 1, 0).reshape(2, *q.shape)


def slide(q: torch.Tensor, step: torch.Tensor, current: tuple[torch.Tensor, torch.Tensor],
          need: tuple[torch.Tensor, torch.Tensor], distances: Distances, bounds: tuple[torch.Tensor, torch.Tensor],
          buffer: float = SLIDE_BUFFER,
          obstacles: tuple[Callable[[torch.Tensor], torch.Tensor], torch.Tensor, torch.Tensor] | None = None
          ) -> torch.Tensor:
    """The asked-for step with the part that closes in on a distance limit removed (a one-step barrier filter).

    Each distance ``d_k`` (clearance, both self distances, and with ``obstacles`` both arms' obstacle clearance) is
    linearised, ``d_k(q + u) ≈ d_k(q) + g_k·u``, and the step is projected onto ``g_k·u ≥ need_k + buffer - d_k(q)``
    one constraint after the other (two sweeps): the closest step, in the joint-space norm, that keeps every limit to
    first order. The motion along the obstacle stays; only the approach goes. The result is clipped to ``bounds``
    (what one step can reach) and checked exactly by the caller.

    Args:
        q: Joint angles (rad). Shape: (R, 2, 7).
        step: The motion asked for (rad). Shape: (R, 2, 7).
        current: ``(clearance (R,), self distance (R, 2))`` at ``q`` (m).
        need: Required ``(clearance (R,), self distance (R, 2))`` after the step (m).
        distances: The distance kernels.
        bounds: Lower and upper ends of the reachable joint box. Shapes: (R, 2, 7).
        buffer: Extra distance asked of the linearisation (m).
        obstacles: ``(clearance, current (R, 2), need (R, 2))``: both arms' obstacle clearance as a function of
            candidates ``(K, R, 2, 7) -> (K, R, 2)``, its value at ``q`` and the one required after the step (m);
            None: no obstacle limits.

    Returns:
        The slid step. Shape: (R, 2, 7).
    """
    grads = _gradients(q, current, distances).flatten(2)  # (3, R, 14)
    now = torch.cat([current[0][:, None], current[1]], -1).T  # (3, R)
    bound = torch.cat([need[0][:, None], need[1]], -1).T + buffer - now  # (3, R): g·u must reach this
    # (g (R, 14), b (R,)) per limit; the obstacles' two go after the three in a list, not a concatenation, so that
    # the three keep their memory layout, and their sums' rounding, bit for bit
    limits = list(zip(grads, bound))
    if obstacles is not None:
        clearance, now_o, need_o = obstacles
        limits += zip(_obstacle_gradients(q, now_o, clearance).flatten(2), (need_o + buffer - now_o).T)
    u = step.flatten(1)
    for _ in range(2):
        for g, b in limits:
            short = (b - (g * u).sum(-1)).clamp_min(0.0)  # (R,)
            u = u + (short / (g * g).sum(-1).clamp_min(1e-12))[:, None] * g
    return torch.minimum(torch.maximum(q + u.view_as(q), bounds[0]), bounds[1]) - q


def safe_step(q: torch.Tensor, step: torch.Tensor, current: tuple[torch.Tensor, torch.Tensor],
              distances: Distances, pairs: torch.Tensor, bounds: tuple[torch.Tensor, torch.Tensor], threshold: float,
              margin: float | torch.Tensor, obstacles: ObstacleDistances | None = None
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The first acceptable candidate configuration and its speed factors (see the module docstring).

    Only rows whose full step fails the check evaluate the other candidates, so a step where nothing is near costs one
    distance call (two with obstacles: their clearance now and after the full step).

    With ``obstacles``, a candidate must also keep each arm's obstacle clearance at least ``D + margin``, or, where the
    arm is already closer, not bring it closer. Moving obstacles are grown by the caller, and standing still then need
    not qualify: where no candidate does, the one with the largest obstacle clearance (the smaller of both arms') among
    those that keep the inter-arm and self limits is taken (standing still keeps those always; ties go to the earlier
    candidate), the best the candidates can do.

    Args:
        q: Joint angles now (rad). Shape: (E, 2, 7).
        step: The motion asked for, ``q_next - q`` (rad). Shape: (E, 2, 7).
        current: ``(clearance (E,), self distance (E, 2))`` at ``q`` (m).
        distances: The distance kernels (see :data:`Distances`).
        pairs: Candidate speed factors from :func:`speed_pairs`, (1, 1) first and (0, 0) last. Shape: (C, 2).
        bounds: Lower and upper ends of what one step can reach (the joint limits, and in ``delta`` mode the speed
            limit), broadcastable to (E, 2, 7) (rad); the slid and backed-off candidates are clipped to them.
        threshold: The collision threshold D (m).
        margin: Clearance kept above D (m): a number, or one per row, shape (E,).
        obstacles: Each arm's clearance to its env's obstacles (see :data:`ObstacleDistances`), moving ones already
            grown by what they can move in one step; None: no obstacles, the choice without them exactly.

    Returns:
        ``(q_next (E, 2, 7), α (E, 2), changed (E,))``: the chosen configuration (``q + step`` where that is safe),
        the share of each arm's asked-for motion it keeps (1 where the step is safe as asked, below 0 where the arm
        backs off; a slide may keep a share of 1 and still differ), and whether the step was changed.
    """
    need_c = required_distance(current[0], threshold, margin)
    need_s = required_distance(current[1], threshold, margin)
    q_next = q + step
    clearance, self_d = distances(q_next)
    ok = ok_full = (clearance >= need_c) & (self_d >= need_s).all(-1)
    if obstacles is not None:
        now_o, next_o = obstacles(torch.stack([q, q_next]), torch.arange(len(q), device=q.device))  # (E, 2) each
        need_o = required_distance(now_o, threshold, margin)
        ok = ok_full = ok & (next_o >= need_o).all(-1)
    alpha = torch.ones(q.shape[0], 2, dtype=q.dtype, device=q.device)
    rows = torch.nonzero(~ok).flatten()
    if len(rows) == 0:
        return q_next, alpha, ~ok
    lower, upper = (torch.broadcast_to(torch.as_tensor(v).to(q), q.shape)[rows] for v in bounds)
    q_r, step_r = q[rows], step[rows]
    need = (need_c[rows], need_s[rows])
    limits = None if obstacles is None else (lambda x: obstacles(x, rows), now_o[rows], need_o[rows])
    slid = slide(q_r, step_r, (current[0][rows], current[1][rows]), need, distances, (lower, upper), obstacles=limits)
    factors = pairs[1:].to(q)  # (C - 1, 2): the full step is known to fail
    cand = torch.cat([torch.stack([q_r + slid, q_r + 0.5 * slid]),
                      torch.clamp(q_r[None] + factors[:, None, :, None] * step_r[None], lower, upper)])
    kept = (slid * step_r).sum(-1) / (step_r * step_r).sum(-1).clamp_min(1e-12)  # (R, 2): share of the motion kept
    kept = torch.where((step_r == 0).all(-1), 1.0, kept.clamp(-1.0, 1.0))
    factors = torch.cat([torch.stack([kept, 0.5 * kept]), factors[:, None].expand(-1, len(rows), 2)])  # (C + 1, R, 2)
    clearance, self_d = distances(cand.reshape(-1, *q.shape[1:]))
    clearance, self_d = clearance.reshape(len(cand), len(rows)), self_d.reshape(len(cand), len(rows), 2)
    ok = (clearance >= need[0]) & (self_d >= need[1]).all(-1)
    ok[-1] = True  # standing still
    arms_ok = ok.clone() if limits is not None else ok
    ok[:2] &= slid.flatten(1).norm(dim=-1) >= MIN_SLIDE * step_r.flatten(1).norm(dim=-1)  # see MIN_SLIDE
    if limits is not None:
        ok = _obstacle_choice(ok, arms_ok, obstacles(cand, rows), *limits[1:])
    pick, at = ok.to(torch.uint8).argmax(0), torch.arange(len(rows), device=q.device)
    q_next, alpha = q_next.clone(), alpha.clone()
    q_next[rows], alpha[rows] = cand[pick, at], factors[pick, at]
    return q_next, alpha, ~ok_full


def _obstacle_choice(ok: torch.Tensor, arms_ok: torch.Tensor, clearance: torch.Tensor, now: torch.Tensor,
                     need: torch.Tensor) -> torch.Tensor:
    """The candidates :func:`safe_step` may take with obstacles: those that keep every limit; in a row where none
    does, only the one with the largest obstacle clearance among those that keep the inter-arm and self limits.

    Args:
        ok: Candidates that keep the inter-arm and self limits (and the slide's size rule). Shape: (C + 1, R) bool.
        arms_ok: Those that keep the inter-arm and self limits (standing still, the last, always). Shape: (C + 1, R).
        clearance: Each candidate's obstacle clearance per arm (m). Shape: (C + 1, R, 2).
        now: The obstacle clearance at ``q`` (m): standing still's, the last candidate. Shape: (R, 2).
        need: The obstacle clearance required per arm (m). Shape: (R, 2).

    Returns:
        The admissible candidates, the first of which is taken. Shape: (C + 1, R) bool.
    """
    clearance[-1] = now  # standing still is at q: the kernels' value there, exactly
    free = ok & (clearance >= need).all(-1)
    score = torch.where(arms_ok, clearance.amin(-1), -torch.inf)  # (C + 1, R)
    best = torch.zeros_like(free).scatter_(0, score.argmax(0, keepdim=True), True)
    return torch.where(free.any(0, keepdim=True), free, best)
