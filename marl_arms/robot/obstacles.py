"""Obstacles in the shared workspace: spheres and capsules, one at a time or batched over episodes.

==========  ===========================================  =============================================
kind        described by                                 as a segment (the distance kernels' view)
==========  ===========================================  =============================================
``sphere``  centre ``c``, radius ``r``                   the point segment ``[c, c]``, radius ``r``
``capsule`` end points ``a``, ``b`` of its axis, ``r``   the segment ``[a, b]``, radius ``r``
==========  ===========================================  =============================================

Every obstacle is thus a segment and a radius, like the arms' links (:mod:`marl_arms.robot.collision`), so the exact
distances of :mod:`marl_arms.robot.obstacle_distance` are the point-segment and segment-segment distances minus
both radii. A capsule of length zero is allowed (it is a sphere).

:class:`Obstacle` describes one obstacle with plain floats (a config, the ParallelEnv); :class:`ObstacleBatch` holds
``n`` obstacle slots for ``E`` episodes as tensors (the batched env). The kind of each slot is the same in every
episode of a batch, so the observation layout is fixed; sizes and positions vary per episode. :class:`MovingObstacles`
are such a batch at rest (axis midpoints at the origin) and an :class:`ObstacleMotion` that translates each one along
``p(t) = c + v (t - t_m) + A ⊙ sin(ω t + φ)`` (drawn by :mod:`marl_arms.envs.obstacle_scenarios`). All of them
validate: an unknown kind, a radius that is not > 0, a non-finite coordinate or mismatched shapes raise
``ValueError`` naming the value and what is allowed.

Boxes are not modelled (yet). Their distance to a capsule can be made exact and branch-free: in the box frame the
squared distance from the point ``a + s d`` of the link axis is the convex piecewise quadratic
``Σ_i max(|x_i(s)| - h_i, 0)²`` with at most six breakpoints, so its minimum is one quadratic on the bracket where the
derivative changes sign (found by evaluating it at the eight candidate parameters); a penetrating axis's depth is the
smallest overlap over the six separating axes ``e_i`` and ``d × e_i``. A throwaway prototype matched coal to 7e-16 m
on 4,000 random capsule-box pairs (35 % penetrating, 500 with the axis parallel to a box edge) but took about 6 times
a capsule pair's time (37 ms against 6 ms for 98,304 pairs, float32, one thread), and a box needs an orientation and
three half extents per slot, which the "segment plus radius" layout here, the observations and the safety filter's
projection would all have to carry. Capsules cover a table edge, a pole or a forearm; see ``docs/obstacles.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

SPHERE, CAPSULE = "sphere", "capsule"
OBSTACLE_KINDS = (SPHERE, CAPSULE)
"""The obstacle shapes with exact distances."""
POINT_FIELDS = {SPHERE: ("centre",), CAPSULE: ("start", "end")}
"""The points that describe each kind."""


def check_kind(kind: object, name: str = "kind") -> str:
    """Returns ``kind`` if it is one of :data:`OBSTACLE_KINDS`, else raises ``ValueError``."""
    if kind not in OBSTACLE_KINDS:
        raise ValueError(f"{name} must be one of {list(OBSTACLE_KINDS)}, got {kind!r}")
    return kind


def check_radius(radius: object, name: str = "radius") -> float:
    """Returns ``radius`` as a float if it is a finite number > 0, else raises ``ValueError``."""
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not math.isfinite(radius) or radius <= 0:
        raise ValueError(f"{name} must be a finite number > 0 (m), got {radius!r}")
    return float(radius)


def check_point(point: object, name: str) -> tuple[float, float, float]:
    """Returns ``point`` as three floats if it is three finite numbers, else raises ``ValueError``."""
    try:
        values = tuple(float(v) for v in point)  # type: ignore[union-attr]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be three finite numbers (x, y, z; m), got {point!r}") from exc
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name} must be three finite numbers (x, y, z; m), got {point!r}")
    return values


@dataclass(frozen=True)
class Obstacle:
    """One obstacle (world frame, metres).

    Attributes:
        kind: ``sphere`` or ``capsule``.
        radius: Radius (> 0).
        centre: A sphere's centre; None for a capsule.
        start: A capsule's first axis end point; None for a sphere.
        end: A capsule's second axis end point; None for a sphere.
    """

    kind: str
    radius: float
    centre: tuple[float, float, float] | None = None
    start: tuple[float, float, float] | None = None
    end: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        check_kind(self.kind)
        object.__setattr__(self, "radius", check_radius(self.radius, f"{self.kind} radius"))
        for field in ("centre", "start", "end"):
            value = getattr(self, field)
            if field in POINT_FIELDS[self.kind]:
                object.__setattr__(self, field, check_point(value, f"{self.kind} {field}"))
            elif value is not None:
                raise ValueError(f"a {self.kind} is described by {list(POINT_FIELDS[self.kind])} and a radius; "
                                 f"got {field}={value!r}")

    @classmethod
    def sphere(cls, centre: Sequence[float], radius: float) -> Obstacle:
        """A sphere around ``centre`` (3,)."""
        return cls(SPHERE, radius, centre=tuple(centre))

    @classmethod
    def capsule(cls, start: Sequence[float], end: Sequence[float], radius: float) -> Obstacle:
        """A capsule around the segment ``[start, end]`` (each (3,))."""
        return cls(CAPSULE, radius, start=tuple(start), end=tuple(end))

    def segment(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The obstacle's axis ``(start, end)``; a sphere's is its centre twice."""
        return (self.centre, self.centre) if self.kind == SPHERE else (self.start, self.end)

    def translated(self, offset: Sequence[float]) -> Obstacle:
        """The same obstacle moved by ``offset`` (3,)."""
        dx = check_point(offset, "offset")
        move = lambda p: tuple(a + b for a, b in zip(p, dx))  # noqa: E731
        if self.kind == SPHERE:
            return Obstacle.sphere(move(self.centre), self.radius)
        return Obstacle.capsule(move(self.start), move(self.end), self.radius)


@dataclass(frozen=True)
class ObstacleBatch:
    """``n`` obstacle slots for each of ``E`` episodes (world frame, metres).

    Attributes:
        kinds: Kind of each slot, the same in every episode. Length: n.
        starts: Axis start of each obstacle (a sphere's centre). Shape: (E, n, 3).
        ends: Axis end of each obstacle (a sphere's centre again). Shape: (E, n, 3).
        radii: Radius of each obstacle. Shape: (E, n).
    """

    kinds: tuple[str, ...]
    starts: torch.Tensor
    ends: torch.Tensor
    radii: torch.Tensor

    def __post_init__(self) -> None:
        object.__setattr__(self, "kinds", tuple(self.kinds))
        for k, kind in enumerate(self.kinds):
            check_kind(kind, f"kinds[{k}]")
        _check_shapes(len(self.kinds), self.starts, self.ends, self.radii)
        _check_values(self.kinds, self.starts, self.ends, self.radii)

    @classmethod
    def from_obstacles(cls, episodes: Sequence[Sequence[Obstacle]], dtype: torch.dtype = torch.float64,
                       device: str | torch.device = "cpu") -> ObstacleBatch:
        """Stacks per-episode lists of obstacles whose kinds agree slot by slot (``episodes[e][k]``)."""
        if not episodes:
            raise ValueError("episodes must hold at least one episode's obstacles, got none")
        kinds = tuple(o.kind for o in episodes[0])
        for e, row in enumerate(episodes):
            if tuple(o.kind for o in row) != kinds:
                raise ValueError(f"every episode needs the slot kinds {list(kinds)}, episode {e} has "
                                 f"{[o.kind for o in row]}")
        kw = {"dtype": dtype, "device": device}
        starts = torch.tensor([[o.segment()[0] for o in row] for row in episodes], **kw).reshape(len(episodes), -1, 3)
        ends = torch.tensor([[o.segment()[1] for o in row] for row in episodes], **kw).reshape(len(episodes), -1, 3)
        return cls(kinds, starts, ends, torch.tensor([[o.radius for o in row] for row in episodes], **kw))

    @classmethod
    def unchecked(cls, kinds: tuple[str, ...], starts: torch.Tensor, ends: torch.Tensor, radii: torch.Tensor
                  ) -> ObstacleBatch:
        """A batch from tensors already validated (e.g. an episode's obstacles at one step): no checks, so that an
        env step neither synchronises an accelerator nor breaks a ``torch.compile`` graph."""
        batch = object.__new__(cls)
        for name, value in (("kinds", tuple(kinds)), ("starts", starts), ("ends", ends), ("radii", radii)):
            object.__setattr__(batch, name, value)
        return batch

    @classmethod
    def spheres(cls, centres: torch.Tensor, radii: torch.Tensor) -> ObstacleBatch:
        """Sphere slots from centres (E, n, 3) and radii (E, n)."""
        return cls((SPHERE,) * centres.shape[-2], centres, centres.clone(), radii)

    @classmethod
    def capsules(cls, starts: torch.Tensor, ends: torch.Tensor, radii: torch.Tensor) -> ObstacleBatch:
        """Capsule slots from axis end points (E, n, 3 each) and radii (E, n)."""
        return cls((CAPSULE,) * starts.shape[-2], starts, ends, radii)

    @classmethod
    def cat(cls, batches: Sequence[ObstacleBatch]) -> ObstacleBatch:
        """The slots of ``batches`` side by side (same number of episodes)."""
        return cls(sum((b.kinds for b in batches), ()), torch.cat([b.starts for b in batches], 1),
                   torch.cat([b.ends for b in batches], 1), torch.cat([b.radii for b in batches], 1))

    @property
    def num_episodes(self) -> int:
        """E."""
        return self.radii.shape[0]

    @property
    def num_obstacles(self) -> int:
        """n, the slots per episode."""
        return len(self.kinds)

    @property
    def centres(self) -> torch.Tensor:
        """Midpoint of each obstacle's axis (a sphere's centre). Shape: (E, n, 3)."""
        return 0.5 * (self.starts + self.ends)

    def translated(self, offset: torch.Tensor) -> ObstacleBatch:
        """Every obstacle moved by ``offset`` (E, n, 3), without rotating.

        Not validated again (a per-step call of the env; the values checks would synchronise an accelerator): the
        caller passes a finite offset, e.g. :meth:`ObstacleMotion.positions`, validated on construction.
        """
        return ObstacleBatch.unchecked(self.kinds, self.starts + offset, self.ends + offset, self.radii)

    def episode(self, e: int) -> list[Obstacle]:
        """The obstacles of episode ``e`` as :class:`Obstacle` descriptions (for coal and the ParallelEnv)."""
        starts, ends, radii = (v[e].detach().cpu().double().tolist() for v in (self.starts, self.ends, self.radii))
        return [Obstacle.sphere(s, r) if kind == SPHERE else Obstacle.capsule(s, t, r)
                for kind, s, t, r in zip(self.kinds, starts, ends, radii)]


@dataclass(frozen=True)
class ObstacleMotion:
    """``p(t) = centre + velocity (t - t_meet) + amplitude ⊙ sin(omega t + phase)`` per moving obstacle.

    Attributes:
        centre: The anchor the obstacle passes at ``t_meet`` (world, m). Shape: (E, n, 3).
        velocity: Constant velocity (m/s; zero for a periodic path). Shape: (E, n, 3).
        t_meet: Time at which it is at ``centre`` (s). Shape: (E, n).
        amplitude: Per-axis amplitude (m; zero for a pass). Shape: (E, n, 3).
        omega: Per-axis angular frequency (rad/s). Shape: (E, n, 3).
        phase: Per-axis phase (rad). Shape: (E, n, 3).
    """

    centre: torch.Tensor
    velocity: torch.Tensor
    t_meet: torch.Tensor
    amplitude: torch.Tensor
    omega: torch.Tensor
    phase: torch.Tensor

    def positions(self, times: torch.Tensor) -> torch.Tensor:
        """Axis midpoints at ``times`` (s; shape (T,)). Shape: (E, T, n, 3)."""
        t = times[None, :, None, None]
        dt = t - self.t_meet[:, None, :, None]
        wave = torch.sin(self.omega[:, None] * t + self.phase[:, None])
        return self.centre[:, None] + self.velocity[:, None] * dt + self.amplitude[:, None] * wave

    def velocities(self, times: torch.Tensor) -> torch.Tensor:
        """Time derivative of :meth:`positions` (m/s). Shape: (E, T, n, 3)."""
        t = times[None, :, None, None]
        wave = torch.cos(self.omega[:, None] * t + self.phase[:, None])
        return self.velocity[:, None] + self.amplitude[:, None] * self.omega[:, None] * wave

    def __post_init__(self) -> None:
        e_n = tuple(self.t_meet.shape)
        for name in ("centre", "velocity", "amplitude", "omega", "phase"):
            value = getattr(self, name)
            if tuple(value.shape) != (*e_n, 3):
                raise ValueError(f"{name} must have shape {(*e_n, 3)} (as t_meet's (E, n) plus xyz), got "
                                 f"{tuple(value.shape)}")
        for name in ("centre", "velocity", "t_meet", "amplitude", "omega", "phase"):
            if not torch.isfinite(getattr(self, name)).all():
                raise ValueError(f"{name} must be finite, got a NaN or inf entry")

    def speed_bound(self) -> torch.Tensor:
        """``|v| + ||A ⊙ ω||``, an upper bound of the speed at every instant (m/s). Shape: (E, n)."""
        return self.velocity.norm(dim=-1) + (self.amplitude * self.omega).norm(dim=-1)


@dataclass(frozen=True)
class MovingObstacles:
    """Moving obstacles: their shapes at rest and their motion.

    Attributes:
        shapes: The obstacles with their axis midpoint at the world origin (translated, never rotated).
        motion: Where the midpoints are over time.
    """

    shapes: ObstacleBatch
    motion: ObstacleMotion

    def __post_init__(self) -> None:
        if tuple(self.motion.t_meet.shape) != tuple(self.shapes.radii.shape):
            raise ValueError(f"motion must have one path per obstacle slot {tuple(self.shapes.radii.shape)}, got "
                             f"{tuple(self.motion.t_meet.shape)}")

    def at(self, positions: torch.Tensor) -> ObstacleBatch:
        """The obstacles with their midpoints at ``positions`` (E, n, 3), e.g. ``motion.positions(times)[:, k]``."""
        return self.shapes.translated(positions)


def _check_shapes(n: int, starts: torch.Tensor, ends: torch.Tensor, radii: torch.Tensor) -> None:
    """Raises ``ValueError`` unless the tensors have shapes (E, n, 3), (E, n, 3) and (E, n) and one float dtype."""
    for name, value in (("starts", starts), ("ends", ends), ("radii", radii)):
        if not isinstance(value, torch.Tensor) or not value.is_floating_point():
            raise ValueError(f"{name} must be a floating-point torch tensor, got {type(value).__name__}")
    e = radii.shape[0] if radii.dim() == 2 else -1
    for name, value, shape in (("starts", starts, (e, n, 3)), ("ends", ends, (e, n, 3)), ("radii", radii, (e, n))):
        if tuple(value.shape) != shape or e < 0:
            raise ValueError(f"{name} must have shape {('E', n, 3)[:len(shape)]} for {n} slot(s), got "
                             f"{tuple(value.shape)}")
    if not starts.dtype == ends.dtype == radii.dtype:
        raise ValueError(f"starts, ends and radii must share one dtype, got {starts.dtype}, {ends.dtype}, "
                         f"{radii.dtype}")


def _check_values(kinds: tuple[str, ...], starts: torch.Tensor, ends: torch.Tensor, radii: torch.Tensor) -> None:
    """Raises ``ValueError`` naming the first bad value: a non-finite coordinate or radius, a radius <= 0, or a
    sphere slot whose start and end differ."""
    for name, value in (("starts", starts), ("ends", ends), ("radii", radii)):
        bad = ~torch.isfinite(value)
        if bad.any():
            index = tuple(int(i) for i in bad.nonzero()[0])
            raise ValueError(f"{name}{list(index)} must be finite, got {value[index].item():.6g}")
    if (radii <= 0).any():
        index = tuple(int(i) for i in (radii <= 0).nonzero()[0])
        raise ValueError(f"radii{list(index)} ({kinds[index[1]]}) must be > 0 (m), got {radii[index].item():.6g}")
    sphere = torch.tensor([k == SPHERE for k in kinds], dtype=torch.bool, device=radii.device)
    moved = ((starts != ends).any(-1) & sphere).nonzero()
    if len(moved):
        e, k = (int(i) for i in moved[0])
        raise ValueError(f"sphere slot {k} of episode {e} needs starts == ends (its centre), got "
                         f"{starts[e, k].tolist()} and {ends[e, k].tolist()}")
