"""The batched env's reset distribution: ρ0 of ``reach``, ``cross`` and ``track`` by vectorised rejection sampling.

The same distribution as :meth:`marl_arms.envs.simulator.DualArmSim.sample_episode` (:mod:`marl_arms.envs.tasks`),
drawn for many envs at once from one torch generator, plus the training curriculum of close starts (``reach`` only):
a share of the starts drawn with the arms close, i.e. inter-arm clearance at most ``close_start_clearance`` (still
collision-free).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from marl_arms.config import STATIC_TASKS, EnvConfig
from marl_arms.envs.tasks import (
    TrajectoryParams,
    is_collision_free,
    mid_plane,
    on_side,
    past_mid_plane,
    trajectory_from_uniform,
    trajectory_q,
    uniform_configs,
)
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.kinematics import NUM_JOINTS

SIDE_BATCH = 64
"""Candidates per pending row and arm in one round of the ``cross`` task's per-arm side sampling."""
SAMPLING_BATCH = 1 << 15
"""Most candidate configurations one rejection-sampling round draws (bounds memory; small resets stay one call)."""

Measure = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]]
"""Joint-first geometry: ``q (7, 2, B) -> (ee (3, 2, B), clearance (B,), self distance (2, B), separation (3, B))``."""


def _check_share(name: str, share: float) -> None:
    """Raises ``ValueError`` unless ``share`` is a number in [0, 1]."""
    if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= share <= 1.0:
        raise ValueError(f"{name} must be a number in [0, 1], got {share!r}")


def check_close_starts(config: EnvConfig, share: float, clearance: float) -> None:
    """Raises ``ValueError`` naming a bad close-start curriculum setting (see
    :class:`marl_arms.envs.batched_env.BatchedDualArmEnv`)."""
    _check_share("close_start_share", share)
    if share and config.task != "reach":
        raise ValueError(f"close_start_share applies to the reach task only (track episodes start on their "
                         f"trajectory, cross episodes on the own side), got {share!r} with task={config.task!r}; "
                         "set close_start_share=0")
    d = config.collision_threshold
    if isinstance(clearance, bool) or not isinstance(clearance, (int, float)) or (share and not clearance > d):
        raise ValueError(f"close_start_clearance must be a number > collision_threshold={d} m, got {clearance!r}")


class EpisodeSampler:
    """Draws collision-free episodes for k envs at once.

    Args:
        config: The env config (task, sampling tries, task settings, D).
        geometry: The env's geometry (its FK, layout, dtype and device).
        measure: The joint-first distances the rejection sampling calls (the env passes its own, so that a wrapper
            on it sees every call); None: ``geometry.joint_first``.
        close_start_share: Share of ``reach`` starts drawn close (0: ρ0 exactly, and no extra random numbers).
        close_start_clearance: Largest start clearance of a close start (m).
    """

    def __init__(self, config: EnvConfig, geometry: DualArmGeometry, measure: Measure | None = None,
                 close_start_share: float = 0.0, close_start_clearance: float = 0.1) -> None:
        self.config, self.fk = config, geometry.fk
        self.measure = geometry.joint_first if measure is None else measure
        self.dtype, self.device = geometry.dtype, geometry.device
        self.close_start_share, self.close_start_clearance = float(close_start_share), float(close_start_clearance)
        self.generator = torch.Generator(device=self.device)
        kw = {"dtype": self.dtype, "device": self.device}
        self._mid_plane = tuple(torch.as_tensor(v, **kw) for v in mid_plane(geometry.base_poses))
        self._times = torch.arange(config.max_steps + 1, **kw) * config.dt

    def sample(self, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """New episodes for ``k`` envs.

        Returns:
            ``(q0 (k, 2, 7), targets (3, 2, S, k), target_q (k, S, 2, 7))``: start joint angles, the targets of each
            step (S = 1 for the static tasks, ``max_steps + 1`` for ``track``; world, m) and their joint angles.
        """
        c = self.config
        if c.task not in STATIC_TASKS:
            target_q, targets = self._sample_free(k, self._draw_trajectories)
            return target_q[:, 0], targets, target_q
        if c.task == "cross":
            draw_target, draw_start = (lambda m: self._draw_sided(m, True)), (lambda m: self._draw_sided(m, False))
            bounds = None
        else:
            draw_target = draw_start = lambda m: uniform_configs(self._rand(m, 1, 2, NUM_JOINTS))  # noqa: E731
            bounds = self._clearance_bounds(k, self.close_start_share, self.close_start_clearance)
        target_q, targets = self._sample_free(k, draw_target)
        q0, _ = self._sample_free(k, draw_start, bounds)
        return q0[:, 0], targets, target_q

    def _clearance_bounds(self, k: int, share: float, clearance: float) -> torch.Tensor | None:
        """Largest allowed clearance per new episode (m): ``clearance`` for a ``share`` of them, inf for the ρ0
        rest; None without the curriculum (``share`` 0, and then no random numbers are drawn). Shape: (k,)."""
        if share == 0.0:
            return None
        u = self._rand(k)
        return torch.where(u < share, torch.full_like(u, clearance), torch.full_like(u, math.inf))

    def _rand(self, *shape: int) -> torch.Tensor:
        """Uniform numbers in [0, 1) from the sampler's generator."""
        return torch.rand(shape, generator=self.generator, dtype=self.dtype, device=self.device)

    def _draw_sided(self, m: int, beyond: bool) -> torch.Tensor:
        """Task ``cross``: per arm, uniform configurations with the end effector past the mid-plane (``beyond``) or
        on the own side. Each round draws ``SIDE_BATCH`` candidates per pending row and arm and keeps the first on
        the asked side (arm 1's draws are rarely past the mid-plane, so a round seldom leaves one pending).
        Shape: (m, 1, 2, 7)."""
        out = torch.zeros(m, 2, NUM_JOINTS, dtype=self.dtype, device=self.device)
        pending = torch.arange(m, device=self.device)
        need = torch.ones(m, 2, dtype=torch.bool, device=self.device)
        for _ in range(self.config.max_sampling_tries):
            q = uniform_configs(self._rand(SIDE_BATCH, len(pending), 2, NUM_JOINTS))  # (K, p, 2, 7)
            ee = self.fk.origins_joint_first(q.reshape(-1, 2, NUM_JOINTS).permute(2, 1, 0))[-1]  # (3, 2, K p)
            past = past_mid_plane(ee.permute(2, 1, 0), *self._mid_plane).reshape(SIDE_BATCH, len(pending), 2)
            ok = on_side(past, self.config.cross_margin, beyond)  # (K, p, 2)
            first = torch.gather(q, 0, ok.to(torch.uint8).argmax(0)[None, ..., None].expand(1, -1, -1, NUM_JOINTS))[0]
            take = ok.any(0) & need[pending]  # (p, 2)
            out[pending] = torch.where(take[..., None], first, out[pending])
            need[pending] &= ~take
            pending = pending[need[pending].any(1)]
            if len(pending) == 0:
                return out[:, None]
        raise RuntimeError(f"no configuration with the end effector {'past' if beyond else 'on the own side of'} "
                           f"the mid-plane by cross_margin={self.config.cross_margin} m for {int(need.sum())} "
                           f"arm(s) in max_sampling_tries={self.config.max_sampling_tries} rounds")

    def _draw_trajectories(self, m: int) -> torch.Tensor:
        """Joint trajectories of ``m`` new tracking episodes. Shape: (m, max_steps + 1, 2, 7)."""
        c = self.config
        p = trajectory_from_uniform(self._rand(m, 4, 2, NUM_JOINTS), c.track_max_amplitude,
                                    c.track_speed_fraction * c.max_joint_speed)
        p = TrajectoryParams(p.centre[:, None], p.amplitude[:, None], p.omega[:, None], p.phase[:, None])
        return trajectory_q(p, self._times)

    def _sample_free(self, k: int, draw: Callable[[int], torch.Tensor], max_clearance: torch.Tensor | None = None
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        """Vectorised rejection sampling, at most ``max_sampling_tries`` candidates per row.

        Each round draws several candidates for every pending row in one batch (up to ``SAMPLING_BATCH``
        configurations) and keeps each row's first acceptable one, so a small reset costs one or two geometry calls.

        Args:
            k: Number of samples.
            draw: ``m -> candidate configurations`` of shape (m, S, 2, 7); a row is kept when all S are free.
            max_clearance: Optional upper bound on each row's inter-arm clearance (m). Shape: (k,).

        Returns:
            ``(configurations (k, S, 2, 7), end-effector positions (3, 2, S, k))``.
        """
        pending = torch.arange(k, device=self.device)
        out_q = out_ee = None
        tries, steps = 0, 1 if self.config.task in STATIC_TASKS else self.config.max_steps + 1
        while tries < self.config.max_sampling_tries:
            p = len(pending)
            per_row = max(1, min(16, SAMPLING_BATCH // (p * steps), self.config.max_sampling_tries - tries))
            cand = draw(per_row * p)  # candidate c of pending row r at c * p + r
            ee, clearance, self_d, _ = self.measure(cand.reshape(-1, 2, NUM_JOINTS).permute(2, 1, 0))
            free = is_collision_free(clearance, self_d.T, self.config.collision_threshold).reshape(per_row, p, steps)
            if max_clearance is not None:
                free &= clearance.reshape(per_row, p, steps) <= max_clearance[pending, None]
            free = free.all(2)  # (per_row, p)
            found = free.any(0)
            pick = (free.to(torch.uint8).argmax(0) * p + torch.arange(p, device=self.device))[found]
            if out_q is None:
                out_q, out_ee = cand.new_zeros(k, *cand.shape[1:]), cand.new_zeros(3, 2, k, steps)
            out_q[pending[found]] = cand[pick]
            out_ee[:, :, pending[found]] = ee.reshape(3, 2, -1, steps)[:, :, pick]
            pending, tries = pending[~found], tries + per_row
            if len(pending) == 0:
                return out_q, out_ee.permute(0, 1, 3, 2)
        raise RuntimeError(
            f"no collision-free sample in max_sampling_tries={self.config.max_sampling_tries} tries for "
            f"{len(pending)} env(s); the layout, link_radii or collision_threshold leave too little free space"
        )
