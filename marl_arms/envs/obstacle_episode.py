"""An episode's obstacles at every step: what the envs, the safety filter and the renderer read.

:mod:`marl_arms.envs.obstacle_scenarios` draws static obstacles and moving ones (shapes and a motion). The envs only
need where each slot is at each step ``t = 0..T`` (time ``t · dt``), so an episode's obstacles are stored as such a
path: static slots repeat their place, moving ones are their shape translated along :meth:`ObstacleMotion.positions`.
:class:`ObstaclePath` is one episode's (numpy, the ParallelEnv and :class:`~marl_arms.envs.simulator.Episode`);
:class:`ObstaclePaths` a batch's (torch, batch first, the batched env). Both envs therefore see the same obstacles at
the same step, and an episode replayed with ``reset(options={"episode": ...})`` or ``reset_to`` carries its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from marl_arms.envs.obstacle_scenarios import EpisodeObstacles
from marl_arms.robot.obstacles import SPHERE, Obstacle, ObstacleBatch


@dataclass(frozen=True)
class ObstaclePath:
    """One episode's obstacle slots at each step (world frame, metres; static slots first, then moving).

    Attributes:
        kinds: Kind of each slot (``sphere`` or ``capsule``). Length: n.
        starts: Axis start of each slot at steps 0..T (a sphere's centre). Shape: (T + 1, n, 3).
        ends: Axis end of each slot at steps 0..T. Shape: (T + 1, n, 3).
        radii: Radius of each slot. Shape: (n,).
        velocities: Velocity of each slot at steps 0..T (m/s; zero for a static one). Shape: (T + 1, n, 3).
        moving: Which slots move. Shape: (n,).
    """

    kinds: tuple[str, ...]
    starts: np.ndarray
    ends: np.ndarray
    radii: np.ndarray
    velocities: np.ndarray
    moving: np.ndarray

    def at(self, t: int) -> list[Obstacle]:
        """The obstacles at step ``t`` as :class:`~marl_arms.robot.obstacles.Obstacle` descriptions (coal)."""
        return [Obstacle.sphere(s, r) if kind == SPHERE else Obstacle.capsule(s, e, r)
                for kind, s, e, r in zip(self.kinds, self.starts[t].tolist(), self.ends[t].tolist(),
                                         self.radii.tolist())]

    def centres(self, t: int) -> np.ndarray:
        """Axis midpoints at step ``t``. Shape: (n, 3)."""
        return 0.5 * (self.starts[t] + self.ends[t])

    @property
    def num_steps(self) -> int:
        """T + 1."""
        return self.starts.shape[0]


@dataclass(frozen=True)
class ObstaclePaths:
    """A batch of episodes' obstacle slots at each step (torch, batch first; the fields of :class:`ObstaclePath`).

    Attributes:
        kinds: Kind of each slot, the same in every episode. Length: n.
        starts: Shape: (E, T + 1, n, 3).
        ends: Shape: (E, T + 1, n, 3).
        radii: Shape: (E, n).
        velocities: Shape: (E, T + 1, n, 3).
        moving: Shape: (n,).
    """

    kinds: tuple[str, ...]
    starts: torch.Tensor
    ends: torch.Tensor
    radii: torch.Tensor
    velocities: torch.Tensor
    moving: torch.Tensor

    @classmethod
    def from_scenario(cls, obstacles: EpisodeObstacles, steps: int, dt: float) -> ObstaclePaths:
        """The paths over steps ``0..steps`` of drawn static and moving obstacles."""
        static, moving = obstacles.static, obstacles.moving
        like = static.radii
        times = torch.arange(steps + 1, dtype=like.dtype, device=like.device) * dt
        parts_s, parts_e, parts_v = [], [], []
        if static.kinds:
            parts_s.append(static.starts[:, None].expand(-1, steps + 1, -1, -1))
            parts_e.append(static.ends[:, None].expand(-1, steps + 1, -1, -1))
            parts_v.append(torch.zeros_like(parts_s[-1]))
        if moving.shapes.kinds:
            position = moving.motion.positions(times)  # (E, T + 1, m, 3)
            parts_s.append(moving.shapes.starts[:, None] + position)
            parts_e.append(moving.shapes.ends[:, None] + position)
            parts_v.append(moving.motion.velocities(times))
        flags = [False] * len(static.kinds) + [True] * len(moving.shapes.kinds)
        return cls(static.kinds + moving.shapes.kinds, torch.cat(parts_s, 2).contiguous(),
                   torch.cat(parts_e, 2).contiguous(), torch.cat([static.radii, moving.shapes.radii], 1),
                   torch.cat(parts_v, 2).contiguous(), torch.tensor(flags, device=like.device))

    @classmethod
    def stack(cls, paths: Sequence[ObstaclePath], dtype: torch.dtype = torch.float64,
              device: str | torch.device = "cpu") -> ObstaclePaths:
        """Stacks one-episode paths whose slot kinds agree."""
        kinds = paths[0].kinds
        for k, p in enumerate(paths):
            if p.kinds != kinds:
                raise ValueError(f"every episode needs the obstacle slot kinds {list(kinds)}, episode {k} has "
                                 f"{list(p.kinds)}")
        kw = {"dtype": dtype, "device": device}
        field = lambda name: torch.as_tensor(np.stack([getattr(p, name) for p in paths]), **kw)  # noqa: E731
        return cls(kinds, field("starts"), field("ends"), field("radii"), field("velocities"),
                   torch.as_tensor(paths[0].moving, device=device))

    def episode(self, e: int) -> ObstaclePath:
        """Episode ``e`` as an :class:`ObstaclePath` (float64 numpy)."""
        as_np = lambda x: x[e].detach().cpu().double().numpy().copy()  # noqa: E731
        return ObstaclePath(self.kinds, as_np(self.starts), as_np(self.ends), as_np(self.radii),
                            as_np(self.velocities), self.moving.cpu().numpy().copy())

    def at(self, t: torch.Tensor) -> ObstacleBatch:
        """The obstacles of each episode at its own step ``t`` (E,), unvalidated (a per-step call)."""
        rows = torch.arange(self.radii.shape[0], device=self.radii.device)
        return ObstacleBatch.unchecked(self.kinds, self.starts[rows, t], self.ends[rows, t], self.radii)

    def velocity_at(self, t: torch.Tensor) -> torch.Tensor:
        """Velocities at each episode's step ``t`` (E,). Shape: (E, n, 3)."""
        return self.velocities[torch.arange(self.radii.shape[0], device=self.radii.device), t]
