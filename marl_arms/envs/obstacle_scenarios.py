"""Obstacle scenarios: static and moving obstacles drawn per episode near the arms' straight paths (pure functions).

Given each episode's start and target configurations (:class:`marl_arms.envs.batched_sampler.EpisodeSampler`), every
obstacle slot is drawn where it matters:

1. an **anchor**: a configuration at a random fraction ``λ`` of the straight joint-space path ``q0 + λ (q* - q0)``
   (both arms), a random arm, a random link and a random point along its axis (FK), so the anchor lies in the
   workspace the two arms actually sweep;
2. the obstacle's centre is the anchor plus an offset uniform in a ball of radius ``offset_max``; a capsule gets a
   uniformly random axis direction and length;
3. rejection: a **static** obstacle is kept when its clearance to every link of both arms is at least ``D + margin``
   at the start and at the target configuration; a **moving** one when it is at the start (t = 0) and at the last
   step (t = T, where the arms should rest on their targets). Each round draws ``candidates`` per slot still
   pending; a round without a fit widens the offset ball by ``OFFSET_GROWTH * offset_max`` (paths along which the
   arms barely move); after ``max_rounds``, ``RuntimeError``.

A moving obstacle follows ``p(t) = c + v (t - t_m) + A ⊙ sin(ω t + φ)``: a **pass** (``A = 0``) crosses the anchor
``c`` at constant velocity; a **periodic** path (``v = 0``) is a Lissajous curve through it, ``φ = -ω t_m`` so that
it is at ``c`` at ``t_m``. ``t_m = λ τ`` is the time at which the straight motion at the joint speed limit (duration
``τ = max |q* - q0| / joint_speed``) passes the anchor's configuration, so the obstacle meets the arm there unless
the arm deviates. Its speed is at most ``|v| + ||A ⊙ ω|| <= max_speed`` at every instant (drawn in
``[min_speed_share, 1] · max_speed``; periodic amplitudes are capped at ``max_amplitude`` by scaling ``A`` down,
which only slows it), so every step moves it at most ``max_speed · dt``. The agents do not see the parameters; the
env evaluates :meth:`ObstacleMotion.positions` at its steps, shape (E, T + 1, n, 3).

Everything is batched over episodes in torch and drawn from one ``torch.Generator``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from marl_arms.robot.obstacle_distance import link_obstacle_distances, link_segments
from marl_arms.robot.obstacles import CAPSULE, SPHERE, MovingObstacles, ObstacleBatch, ObstacleMotion, check_kind
from marl_arms.robot.torch_fk import TorchDualArmFK

PASS, PERIODIC = "pass", "periodic"
MOTIONS = (PASS, PERIODIC)
"""The moving obstacles' motions."""
NUM_ARMS, NUM_LINKS = 2, 3
OFFSET_GROWTH = 0.25
"""Each rejection round without a fit widens the offset ball by this share of ``offset_max`` (for paths along
which the arms barely move, where no obstacle within ``offset_max`` of the path clears the start and the target)."""


def _check_range(name: str, value: object, low: float = 0.0, strict: bool = True) -> tuple[float, float]:
    """Returns ``value`` as ``(lo, hi)`` floats with ``low < lo <= hi`` (``<=`` when not ``strict``)."""
    try:
        lo, hi = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be two numbers (lo, hi), got {value!r}") from exc
    if not (math.isfinite(lo) and math.isfinite(hi) and (lo > low if strict else lo >= low) and lo <= hi):
        raise ValueError(f"{name} must be finite with {low} {'<' if strict else '<='} lo <= hi, got {value!r}")
    return lo, hi


def _check_number(name: str, value: object, strict: bool = True) -> float:
    """Returns ``value`` as a float if it is a finite number > 0 (>= 0 when not ``strict``)."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not number or (value <= 0 if strict else value < 0):
        raise ValueError(f"{name} must be a finite number {'>' if strict else '>='} 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ObstacleScenario:
    """What is drawn per episode (lengths in metres, speeds in m/s).

    Attributes:
        static_kinds: Kind of each static obstacle (``sphere`` or ``capsule``).
        moving_kinds: Kind of each moving obstacle.
        moving_motions: Motion of each moving obstacle (``pass`` or ``periodic``); as long as ``moving_kinds``.
        radius_range: Radii of the static obstacles.
        moving_radius_range: Radii of the moving obstacles (0.04-0.05 m: about a hand).
        capsule_length_range: Axis lengths of capsules.
        path_fraction_range: Where on the straight joint-space path the anchor configuration lies (share).
        offset_max: Largest distance of an obstacle's centre from its anchor point.
        margin: Clearance beyond D kept to the start and target configurations.
        max_speed: Largest speed of a moving obstacle.
        min_speed_share: Speeds are drawn uniformly in ``[min_speed_share, 1] * max_speed``.
        periodic_freq_range_hz: Per-axis frequencies of a periodic path.
        max_amplitude: Largest per-axis amplitude of a periodic path.
        candidates: Candidates per slot and round of the rejection sampling.
        max_rounds: Rounds before giving up.
    """

    static_kinds: tuple[str, ...] = (SPHERE, SPHERE, CAPSULE)
    moving_kinds: tuple[str, ...] = ()
    moving_motions: tuple[str, ...] = ()
    radius_range: tuple[float, float] = (0.03, 0.06)
    moving_radius_range: tuple[float, float] = (0.04, 0.05)
    capsule_length_range: tuple[float, float] = (0.1, 0.3)
    path_fraction_range: tuple[float, float] = (0.2, 0.8)
    offset_max: float = 0.2
    margin: float = 0.01
    max_speed: float = 0.3
    min_speed_share: float = 0.5
    periodic_freq_range_hz: tuple[float, float] = (0.1, 0.3)
    max_amplitude: float = 0.25
    candidates: int = 8
    max_rounds: int = 32

    def __post_init__(self) -> None:
        for name in ("static_kinds", "moving_kinds", "moving_motions"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for name in ("static_kinds", "moving_kinds"):
            for k, kind in enumerate(getattr(self, name)):
                check_kind(kind, f"{name}[{k}]")
        for k, motion in enumerate(self.moving_motions):
            if motion not in MOTIONS:
                raise ValueError(f"moving_motions[{k}] must be one of {list(MOTIONS)}, got {motion!r}")
        if len(self.moving_motions) != len(self.moving_kinds):
            raise ValueError(f"moving_motions needs one motion per moving obstacle ({len(self.moving_kinds)}), got "
                             f"{list(self.moving_motions)}")
        for name in ("radius_range", "moving_radius_range", "periodic_freq_range_hz"):
            object.__setattr__(self, name, _check_range(name, getattr(self, name)))
        object.__setattr__(self, "capsule_length_range",
                           _check_range("capsule_length_range", self.capsule_length_range, strict=False))
        fraction = _check_range("path_fraction_range", self.path_fraction_range, strict=False)
        if fraction[1] > 1.0:
            raise ValueError(f"path_fraction_range must lie in [0, 1], got {self.path_fraction_range!r}")
        object.__setattr__(self, "path_fraction_range", fraction)
        for name in ("offset_max", "margin"):
            object.__setattr__(self, name, _check_number(name, getattr(self, name), strict=False))
        for name in ("max_speed", "max_amplitude"):
            object.__setattr__(self, name, _check_number(name, getattr(self, name)))
        if not 0.0 <= self.min_speed_share <= 1.0:
            raise ValueError(f"min_speed_share must be a number in [0, 1], got {self.min_speed_share!r}")
        for name in ("candidates", "max_rounds"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


@dataclass(frozen=True)
class EpisodeObstacles:
    """The obstacles of a batch of episodes.

    Attributes:
        static: Static obstacles, ``len(scenario.static_kinds)`` slots.
        moving: Moving obstacles, ``len(scenario.moving_kinds)`` slots.
    """

    static: ObstacleBatch
    moving: MovingObstacles


def straight_path(q0: torch.Tensor, q1: torch.Tensor, fraction: torch.Tensor) -> torch.Tensor:
    """Configurations at ``fraction`` of the straight joint-space path, ``q0 + λ (q1 - q0)``.

    Args:
        q0: Start joint angles (rad). Shape: (..., 2, 7).
        q1: Target joint angles (rad). Shape: (..., 2, 7).
        fraction: ``λ``. Shape: (...,).

    Returns:
        Shape: (..., 2, 7).
    """
    return q0 + fraction[..., None, None] * (q1 - q0)


def straight_motion_duration(q0: torch.Tensor, q1: torch.Tensor, joint_speed: float) -> torch.Tensor:
    """Time of the straight joint-space motion with every joint at most ``joint_speed`` (s): ``max |q1 - q0| / v``.

    Args:
        q0: Start joint angles (rad). Shape: (..., 2, 7).
        q1: Target joint angles (rad). Shape: (..., 2, 7).
        joint_speed: Joint speed limit (rad/s).

    Returns:
        Shape: (...,).
    """
    return (q1 - q0).abs().flatten(-2).amax(-1) / joint_speed


def straight_motion(q0: torch.Tensor, q1: torch.Tensor, times: torch.Tensor, joint_speed: float) -> torch.Tensor:
    """The straight joint-space motion at the joint speed limit, resting on ``q1`` once there.

    Args:
        q0: Start joint angles (rad). Shape: (E, 2, 7).
        q1: Target joint angles (rad). Shape: (E, 2, 7).
        times: Times (s). Shape: (T,).
        joint_speed: Joint speed limit (rad/s).

    Returns:
        Shape: (E, T, 2, 7).
    """
    tau = straight_motion_duration(q0, q1, joint_speed).clamp_min(torch.finfo(q0.dtype).tiny)
    fraction = (times[None, :] / tau[:, None]).clamp(max=1.0)
    return straight_path(q0[:, None], q1[:, None], fraction)


def configuration_clearance(fk: TorchDualArmFK, q: torch.Tensor, link_radii: Sequence[float],
                            obstacles: ObstacleBatch) -> torch.Tensor:
    """Per obstacle slot, its clearance to every link of both arms at configuration ``q``.

    Args:
        fk: The arms' forward kinematics.
        q: Joint angles, one configuration per episode (rad). Shape: (E, 2, 7).
        link_radii: Capsule radius of each link (m). Shape: (3,).
        obstacles: ``n`` slots for the same ``E`` episodes.

    Returns:
        Signed clearance (m). Shape: (E, n).
    """
    return link_obstacle_distances(*link_segments(fk, q), link_radii, obstacles).flatten(1, 2).amin(1)


class _Draw:
    """Uniform draws from one generator, in the sampler's dtype and device."""

    def __init__(self, generator: torch.Generator, like: torch.Tensor) -> None:
        self.generator, self.kw = generator, {"dtype": like.dtype, "device": like.device}

    def uniform(self, shape: tuple[int, ...], lo: float = 0.0, hi: float = 1.0) -> torch.Tensor:
        """Uniform in [lo, hi)."""
        return lo + (hi - lo) * torch.rand(shape, generator=self.generator, **self.kw)

    def unit(self, shape: tuple[int, ...]) -> torch.Tensor:
        """Unit vectors uniform on the sphere. Shape: (*shape, 3)."""
        v = torch.randn((*shape, 3), generator=self.generator, **self.kw)
        return v / v.norm(dim=-1, keepdim=True).clamp_min(torch.finfo(v.dtype).tiny)

    def integers(self, shape: tuple[int, ...], high: int) -> torch.Tensor:
        """Integers uniform in [0, high)."""
        return torch.randint(high, shape, generator=self.generator, device=self.kw["device"])


def path_anchors(fk: TorchDualArmFK, q0: torch.Tensor, q1: torch.Tensor, draw: _Draw,
                 fraction_range: tuple[float, float]) -> tuple[torch.Tensor, torch.Tensor]:
    """Random points on the arms' links at random configurations of the straight paths.

    Args:
        fk: The arms' forward kinematics.
        q0: Start joint angles (rad). Shape: (M, 2, 7).
        q1: Target joint angles (rad). Shape: (M, 2, 7).
        draw: The random source.
        fraction_range: Range of the path fraction ``λ``.

    Returns:
        ``(points (M, 3), λ (M,))``.
    """
    m = len(q0)
    fraction = draw.uniform((m,), *fraction_range)
    starts, ends = link_segments(fk, straight_path(q0, q1, fraction))  # (M, 2, 3, 3)
    rows, arm, link = torch.arange(m, device=q0.device), draw.integers((m,), NUM_ARMS), draw.integers((m,), NUM_LINKS)
    start, end = starts[rows, arm, link], ends[rows, arm, link]
    return start + draw.uniform((m, 1)) * (end - start), fraction


def _ball(draw: _Draw, shape: tuple[int, ...], radius: float) -> torch.Tensor:
    """Points uniform in a ball of ``radius`` around the origin. Shape: (*shape, 3)."""
    return draw.unit(shape) * (radius * draw.uniform((*shape, 1)) ** (1.0 / 3.0))


def _anchored_centres(draw: _Draw, fk: TorchDualArmFK, q0: torch.Tensor, q1: torch.Tensor, k: int,
                      scenario: ObstacleScenario, offset: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``k`` candidate centres for each of P pairs: path anchors of the pairs' episodes (``q0``, ``q1``: (P, 2, 7))
    plus an offset uniform in a ball of radius ``offset``, and their path fractions. Shapes: (k, P, 3), (k, P)."""
    p = len(q0)
    points, fraction = path_anchors(fk, q0.repeat(k, 1, 1), q1.repeat(k, 1, 1), draw, scenario.path_fraction_range)
    return points.reshape(k, p, 3) + _ball(draw, (k, p), offset), fraction.reshape(k, p)


def _candidate_shapes(draw: _Draw, capsule: torch.Tensor, centres: torch.Tensor, radius_range: tuple[float, float],
                      length_range: tuple[float, float]) -> dict[str, torch.Tensor]:
    """Obstacles around ``centres`` (k, P, 3): radii uniform in ``radius_range``; where ``capsule`` (P,), a random
    axis direction and a length uniform in ``length_range`` (else a sphere). Starts, ends (k, P, 3), radii (k, P)."""
    k, p = centres.shape[:2]
    half = 0.5 * draw.uniform((k, p, 1), *length_range) * draw.unit((k, p)) * capsule[:, None]
    return {"starts": centres - half, "ends": centres + half, "radii": draw.uniform((k, p), *radius_range)}


def _clearance(segments: tuple[torch.Tensor, torch.Tensor], episodes: torch.Tensor, starts: torch.Tensor,
               ends: torch.Tensor, radii: torch.Tensor, link_radii: Sequence[float]) -> torch.Tensor:
    """Clearance of candidate obstacles (axes (k, P, 3), radii (k, P)) to both arms of their pairs' episodes.

    Spheres are measured as capsules of length zero (exact: the obstacle is the kernel's guarded first segment).

    Args:
        segments: Link segments of one configuration per episode, starts and ends (E, 2, 3, 3).
        episodes: Episode of each pair. Shape: (P,).
        starts: Candidate axis starts. Shape: (k, P, 3).
        ends: Candidate axis ends. Shape: (k, P, 3).
        radii: Candidate radii. Shape: (k, P).
        link_radii: Capsule radius of each link (m). Shape: (3,).

    Returns:
        Signed clearance (m). Shape: (k, P).
    """
    k, p = radii.shape
    link_starts, link_ends = (v[episodes].repeat(k, 1, 1, 1) for v in segments)  # candidate-major, as reshape
    batch = ObstacleBatch.unchecked((CAPSULE,), starts.reshape(-1, 1, 3), ends.reshape(-1, 1, 3), radii.reshape(-1, 1))
    return link_obstacle_distances(link_starts, link_ends, link_radii, batch).amin((1, 2, 3)).reshape(k, p)


Segments = tuple[tuple[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
"""The link segments (starts, ends), each (E, 2, 3, 3), of the start and of the target configurations."""


def endpoint_segments(fk: TorchDualArmFK, q0: torch.Tensor, q1: torch.Tensor) -> Segments:
    """The link segments of ``q0`` and ``q1`` (E, 2, 7), that every rejection round measures candidates against."""
    return link_segments(fk, q0), link_segments(fk, q1)


Candidates = dict[str, torch.Tensor]
"""Candidate tensors of P pending (episode, slot) pairs, each of shape (k, P, ...)."""


def _rejection_sample(draw_candidates: Callable[[torch.Tensor, torch.Tensor, int, float], Candidates],
                      accept: Callable[[torch.Tensor, Candidates], torch.Tensor], e: int, n: int,
                      scenario: ObstacleScenario, what: str, device: torch.device) -> dict[str, torch.Tensor]:
    """Per (episode, slot), the first accepted of up to ``candidates * max_rounds`` candidates; each round draws
    for the pairs still pending only.

    Args:
        draw_candidates: ``(episodes (P,), slots (P,), k, offset radius) -> candidates`` (k, P, ...).
        accept: ``(episodes, candidates) -> accepted`` of shape (k, P).
        e: Episodes E.
        n: Slots n.
        scenario: The candidate and round counts and ``offset_max``.
        what: Named in the error.
        device: Where the pair indices live.

    Returns:
        The accepted candidates, each of shape (E, n, ...).
    """
    pending, out = torch.arange(e * n, device=device), {}
    for r in range(scenario.max_rounds):
        episodes, slots = pending // n, pending % n
        cand = draw_candidates(episodes, slots, scenario.candidates, scenario.offset_max * (1.0 + r * OFFSET_GROWTH))
        ok = accept(episodes, cand)
        found, first = ok.any(0), ok.to(torch.uint8).argmax(0)
        rows = torch.arange(len(pending), device=pending.device)
        for key, v in cand.items():
            if key not in out:
                out[key] = v.new_zeros((e * n, *v.shape[2:]))
            out[key][pending[found]] = v[first, rows][found]
        pending = pending[~found]
        if len(pending) == 0:
            return {key: v.reshape(e, n, *v.shape[1:]) for key, v in out.items()}
    raise RuntimeError(f"no {what} obstacle clear of the start and target configurations by D + margin in "
                       f"{scenario.candidates * scenario.max_rounds} candidates for {len(pending)} slot(s); "
                       "lower the radii or margin")


def _kind_mask(kinds: tuple[str, ...], kind: str, like: torch.Tensor) -> torch.Tensor:
    """Which slots are of ``kind``. Shape: (n,)."""
    return torch.tensor([k == kind for k in kinds], dtype=torch.bool, device=like.device)


def sample_static_obstacles(generator: torch.Generator, scenario: ObstacleScenario, fk: TorchDualArmFK,
                            link_radii: Sequence[float], threshold: float, q0: torch.Tensor, q1: torch.Tensor,
                            segments: Segments | None = None) -> ObstacleBatch:
    """Static obstacles near the straight paths, clear of the start and target configurations by ``D + margin``.

    Args:
        generator: The random source.
        scenario: What to draw.
        fk: The arms' forward kinematics (in the dtype and on the device of ``q0``).
        link_radii: Capsule radius of each link (m). Shape: (3,).
        threshold: The collision threshold D (m).
        q0: Start joint angles (rad). Shape: (E, 2, 7).
        q1: Target joint angles (rad). Shape: (E, 2, 7).
        segments: The link segments of ``q0`` and of ``q1`` (:func:`endpoint_segments`); None computes them.

    Returns:
        ``len(scenario.static_kinds)`` slots per episode.
    """
    kinds, e, draw = scenario.static_kinds, len(q0), _Draw(generator, q0)
    if not kinds:
        return ObstacleBatch((), q0.new_zeros(e, 0, 3), q0.new_zeros(e, 0, 3), q0.new_zeros(e, 0))
    capsule, clear = _kind_mask(kinds, CAPSULE, q0), threshold + scenario.margin
    start, target = endpoint_segments(fk, q0, q1) if segments is None else segments

    def candidates(episodes: torch.Tensor, slots: torch.Tensor, k: int, offset: float) -> Candidates:
        centres, _ = _anchored_centres(draw, fk, q0[episodes], q1[episodes], k, scenario, offset)
        return _candidate_shapes(draw, capsule[slots], centres, scenario.radius_range, scenario.capsule_length_range)

    def accept(episodes: torch.Tensor, c: Candidates) -> torch.Tensor:
        def clear_of(segments: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
            return _clearance(segments, episodes, c["starts"], c["ends"], c["radii"], link_radii) >= clear
        return clear_of(start) & clear_of(target)

    out = _rejection_sample(candidates, accept, e, len(kinds), scenario, "static", q0.device)
    return ObstacleBatch(kinds, out["starts"], out["ends"], out["radii"])


MOTION_FIELDS = ("centre", "velocity", "t_meet", "amplitude", "omega", "phase")
"""The fields of :class:`ObstacleMotion`, in order."""


def _motion_candidates(draw: _Draw, scenario: ObstacleScenario, fraction: torch.Tensor, tau: torch.Tensor,
                       periodic: torch.Tensor) -> Candidates:
    """Motion parameters of candidates at path fractions ``fraction`` (k, P) of straight motions lasting ``tau``
    (P,) s: a periodic path where ``periodic`` (P,), else a pass; speed bound in ``[min_speed_share, 1] *
    max_speed``."""
    t_meet = fraction * tau
    speed = draw.uniform((*fraction.shape, 1), scenario.min_speed_share * scenario.max_speed, scenario.max_speed)
    direction = draw.unit(tuple(fraction.shape))
    omega = 2.0 * math.pi * draw.uniform((*fraction.shape, 3), *scenario.periodic_freq_range_hz)
    amplitude = speed * direction / omega  # ||A ⊙ ω|| = speed
    amplitude = amplitude * (scenario.max_amplitude / amplitude.abs().amax(-1, keepdim=True)).clamp(max=1.0)
    periodic = periodic[:, None]
    return {"velocity": torch.where(periodic, 0.0, speed * direction), "t_meet": t_meet,
            "amplitude": torch.where(periodic, amplitude, 0.0), "omega": omega, "phase": -omega * t_meet[..., None]}


def _shoulder_gap(shoulders: torch.Tensor, starts: torch.Tensor, ends: torch.Tensor) -> torch.Tensor:
    """Smallest distance over time and both shoulders to each candidate obstacle's axis.

    Args:
        shoulders: Each pending pair's episode's shoulder points. Shape: (P, 2, 3).
        starts: Candidate axis starts over time. Shape: (k, T, P, 3).
        ends: Candidate axis ends over time. Shape: (k, T, P, 3).

    Returns:
        Shape: (k, P).
    """
    a, d = starts[..., None, :], (ends - starts)[..., None, :]  # (k, T, P, 1, 3)
    p = shoulders[None, None]  # (1, 1, P, 2, 3)
    t = (((p - a) * d).sum(-1) / (d * d).sum(-1).clamp_min(torch.finfo(d.dtype).tiny)).clamp(0.0, 1.0)
    return (a + t[..., None] * d - p).norm(dim=-1).amin(-1).amin(1)


def sample_moving_obstacles(generator: torch.Generator, scenario: ObstacleScenario, fk: TorchDualArmFK,
                            link_radii: Sequence[float], threshold: float, q0: torch.Tensor, q1: torch.Tensor,
                            episode_s: float, joint_speed: float, num_steps: int | None = None,
                            segments: Segments | None = None) -> MovingObstacles:
    """Moving obstacles that meet the straight motions near their paths, clear of the start at t = 0 and of the
    target at t = ``episode_s`` by ``D + margin``, and (with ``num_steps``) of both shoulders by ``D + margin`` at
    every step ``t · episode_s / num_steps``: a shoulder cannot move, so an obstacle through it could not be
    avoided.

    Args:
        generator: The random source.
        scenario: What to draw.
        fk: The arms' forward kinematics (in the dtype and on the device of ``q0``).
        link_radii: Capsule radius of each link (m). Shape: (3,).
        threshold: The collision threshold D (m).
        q0: Start joint angles (rad). Shape: (E, 2, 7).
        q1: Target joint angles (rad). Shape: (E, 2, 7).
        episode_s: Episode length ``max_steps * dt`` (s).
        joint_speed: The joint speed limit of the straight motion (rad/s).
        num_steps: The env's steps per episode (``max_steps``), for the shoulder check; None skips it.
        segments: The link segments of ``q0`` and of ``q1`` (:func:`endpoint_segments`); None computes them.

    Returns:
        ``len(scenario.moving_kinds)`` slots per episode.
    """
    kinds, e, draw = scenario.moving_kinds, len(q0), _Draw(generator, q0)
    if not kinds:
        z3, z = q0.new_zeros(e, 0, 3), q0.new_zeros(e, 0)
        return MovingObstacles(ObstacleBatch((), z3, z3, z), ObstacleMotion(z3, z3, z, z3, z3, z3))
    capsule, clear = _kind_mask(kinds, CAPSULE, q0), threshold + scenario.margin
    periodic = torch.tensor([m == PERIODIC for m in scenario.moving_motions], device=q0.device)
    start, target = endpoint_segments(fk, q0, q1) if segments is None else segments
    tau, ends_s = straight_motion_duration(q0, q1, joint_speed), q0.new_tensor([0.0, episode_s])
    shoulders = start[0][:, :, 0]  # the upper arm's start: the shoulder point, the same in every configuration
    steps_s = None if num_steps is None else torch.linspace(0.0, episode_s, num_steps + 1, dtype=q0.dtype,
                                                            device=q0.device)

    def candidates(episodes: torch.Tensor, slots: torch.Tensor, k: int, offset: float) -> Candidates:
        centres, fraction = _anchored_centres(draw, fk, q0[episodes], q1[episodes], k, scenario, offset)
        shapes = _candidate_shapes(draw, capsule[slots], torch.zeros_like(centres), scenario.moving_radius_range,
                                   scenario.capsule_length_range)
        return {"centre": centres, **shapes,
                **_motion_candidates(draw, scenario, fraction, tau[episodes], periodic[slots])}

    def accept(episodes: torch.Tensor, c: Candidates) -> torch.Tensor:
        p = ObstacleMotion(*(c[f] for f in MOTION_FIELDS)).positions(ends_s)  # (k, 2, P, 3): t = 0, t = T

        def clear_of(segments: tuple[torch.Tensor, torch.Tensor], x: torch.Tensor) -> torch.Tensor:
            return _clearance(segments, episodes, c["starts"] + x, c["ends"] + x, c["radii"], link_radii) >= clear
        ok = clear_of(start, p[:, 0]) & clear_of(target, p[:, 1])
        if steps_s is None:
            return ok
        x = ObstacleMotion(*(c[f] for f in MOTION_FIELDS)).positions(steps_s)  # (k, T + 1, P, 3)
        gap = _shoulder_gap(shoulders[episodes], c["starts"][:, None] + x, c["ends"][:, None] + x)
        return ok & (gap - c["radii"] - link_radii[0] >= clear)

    out = _rejection_sample(candidates, accept, e, len(kinds), scenario, "moving", q0.device)
    shapes = ObstacleBatch(kinds, out["starts"], out["ends"], out["radii"])
    return MovingObstacles(shapes, ObstacleMotion(*(out[f] for f in MOTION_FIELDS)))


def sample_episode_obstacles(generator: torch.Generator, scenario: ObstacleScenario, fk: TorchDualArmFK,
                             link_radii: Sequence[float], threshold: float, q0: torch.Tensor, q1: torch.Tensor,
                             episode_s: float, joint_speed: float, num_steps: int | None = None) -> EpisodeObstacles:
    """Static, then moving obstacles of a batch of episodes (arguments as :func:`sample_moving_obstacles`; the
    link segments of the starts and targets are computed once for both)."""
    segments = endpoint_segments(fk, q0, q1)
    static = sample_static_obstacles(generator, scenario, fk, link_radii, threshold, q0, q1, segments)
    moving = sample_moving_obstacles(generator, scenario, fk, link_radii, threshold, q0, q1, episode_s, joint_speed,
                                     num_steps, segments)
    return EpisodeObstacles(static, moving)
