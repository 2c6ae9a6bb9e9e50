"""N dual-arm environments stepped at once as torch tensors (CPU or CUDA): the fast path for RL training.

This is the same environment as :class:`marl_arms.envs.parallel_env.DualArmParallelEnv`
(``tests/envs/test_batched_env.py`` proves the transitions equal, float64 to 1e-9, float32 to 1e-4): same kinematics
(Table 1), tasks and reset distribution (:mod:`marl_arms.envs.tasks`), action semantics, reward terms
(:class:`marl_arms.envs.rewards.RewardTerms`), observation and state layouts (:mod:`marl_arms.envs.layout_spec`)
and truncation after ``max_steps``. Finished environments reset automatically; :meth:`BatchedDualArmEnv.step` then
returns the reset observations and the last ones in ``info["final_observation"]``.

=====================  ==================================================================
``step(actions)``      actions ``(N, 2, 7)`` in [-1, 1] (finite values outside are clipped)
observations           ``(N, 2, 38)``: per agent, the ParallelEnv's observation layout
state                  ``(N, 37)``: the global state
reward                 ``(N, 2)``: per agent, shared collision penalty included
terminated/truncated   ``(N,)`` bool; no terminations, truncation at ``max_steps``
=====================  ==================================================================

The env is a small core (the episode state, the step, the views) composed of parts, one module each:

=================================  =========================================================================
``robot.geometry``                 :class:`~marl_arms.robot.geometry.DualArmGeometry`: FK and capsule
                                   distances, ``torch`` or ``coal`` backend (``collision_backend``)
``envs.batched_sampler``           :class:`~marl_arms.envs.batched_sampler.EpisodeSampler`: ρ0 by rejection
                                   sampling, and the close-start curriculum
``envs.batched_actions``           :class:`~marl_arms.envs.batched_actions.ActionMap`: validation and the
                                   ``delta``/``absolute``/``task`` maps
``envs.batched_shield``            :class:`~marl_arms.envs.batched_shield.BatchedShield`: the in-the-loop
                                   safety filter
``envs.batched_observations``      :class:`~marl_arms.envs.batched_observations.BatchedObserver`: the state and
                                   the observations (:mod:`marl_arms.envs.layout_spec`'s layout)
=================================  =========================================================================
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from marl_arms.config import STATIC_TASKS, EnvConfig
from marl_arms.envs.batched_actions import ActionMap
from marl_arms.envs.batched_observations import BatchedObserver
from marl_arms.envs.batched_sampler import EpisodeSampler, check_close_starts
from marl_arms.envs.batched_shield import BatchedShield, check_training_filter
from marl_arms.envs.costs import near_collision
from marl_arms.envs.obstacle_episode import ObstaclePaths
from marl_arms.envs.obstacle_scenarios import sample_episode_obstacles
from marl_arms.envs.obstacle_views import (
    obstacle_observations_feature_first,
    obstacle_state_feature_first,
    slot_contacts_xyz_first,
)
from marl_arms.envs.rewards import RewardTerms, StepQuantities
from marl_arms.envs.simulator import Episode
from marl_arms.robot.drives import TorchDrives
from marl_arms.robot.dynamics import step_costs, step_torques
from marl_arms.robot.geometry import COLLISION_BACKENDS, DualArmGeometry, check_backend
from marl_arms.robot.kinematics import NUM_JOINTS
from marl_arms.robot.obstacle_distance import link_obstacle_gaps_xyz_first, link_segments_xyz_first
from marl_arms.robot.obstacles import ObstacleBatch
from marl_arms.robot.orientation import rotation_error
from marl_arms.robot.torch_dynamics import TorchDualArmDynamics
from marl_arms.robot.torch_fk import TorchDualArmFK
from marl_arms.safety.obstacle_margin import DEFAULT_LOOKAHEAD_S, inflate_moving
from marl_arms.safety.safe_motion import check_kinematic

__all__ = ["COLLISION_BACKENDS", "BatchedDualArmEnv", "BatchedStep", "TorchDualArmFK", "check_close_starts",
           "check_training_filter", "reuse_freed_memory"]
"""The env, its step, and the names that lived here before the parts moved out (re-exported)."""


def reuse_freed_memory(threshold_bytes: int = 32 << 20) -> bool:
    """Lets glibc keep freed memory blocks up to ``threshold_bytes`` instead of returning them to the OS.

    An eager step allocates fresh temporaries of a few hundred kB; above glibc's default mmap threshold each one is a
    new mapping whose pages fault in on first touch, which made the segment-distance kernel several times slower here.
    Process-wide and opt-in (the benchmark and trainers call it); a no-op returning False without glibc.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    return bool(libc.mallopt(m_mmap_threshold, threshold_bytes)) and bool(
        libc.mallopt(m_trim_threshold, 4 * threshold_bytes))


def _check_batch(num_envs: int, dtype: torch.dtype, collision_backend: str) -> None:
    """Raises ``ValueError`` naming a bad number of envs, dtype or collision backend."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if dtype not in (torch.float32, torch.float64):
        raise ValueError(f"dtype must be torch.float32 or torch.float64, got {dtype!r}")
    check_backend(collision_backend)


def _writable(x: torch.Tensor) -> torch.Tensor:
    """``x``, or a normal copy when it was made under ``torch.inference_mode`` (as in rsl-rl's rollouts) and is about
    to be written in place outside it."""
    return x.clone() if x.is_inference() and not torch.is_inference_mode_enabled() else x


@dataclass
class BatchedStep:
    """What :meth:`BatchedDualArmEnv.step` returns (all on the env's device).

    Attributes:
        observations: Per-agent observations after the step (reset ones for finished envs). Shape: (N, 2, 38).
        reward: Per-agent reward. Shape: (N, 2).
        terminated: Always False. Shape: (N,).
        truncated: True where the episode reached ``max_steps`` (and was reset). Shape: (N,).
        info: ``pos_error`` (N, 2), ``clearance`` (N,), ``cost`` (N,) (the shared safety cost of
            :mod:`marl_arms.envs.costs`), ``collision`` (N,), ``self_distance`` (N, 2),
            ``joints_clipped`` (N, 2), ``reward_terms`` (name -> (N, 2) weighted), ``state`` (N, 37); when an env
            finished, also ``final_observation`` (N, 2, 38), ``final_state`` (N, 37), ``final_q`` (N, 2, 7) and
            ``final_ee_pos`` (N, 2, 3) from before the reset; with
            the safety filter in the loop, ``safety_filter_slowdown`` (N, 2), the share of motion it took away; with
            ``dynamics_infos``, ``joint_torque`` (N, 2, 7), ``energy_j``, ``effort`` and ``peak_torque_share``
            (N, 2) of the step.
    """

    observations: torch.Tensor
    reward: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    info: dict


class BatchedDualArmEnv:
    """N copies of the dual-arm environment as torch tensors, auto-resetting.

    Args:
        config: Environment config (object, dict of its fields, or None for the defaults).
        num_envs: Number of environments N.
        device: Torch device (``cpu``, ``cuda``, ...).
        dtype: ``torch.float32`` (default) or ``torch.float64``.
        collision_backend: ``torch`` (closed-form capsule distances) or ``coal`` (reference, loop over envs).
        seed: Seed of the env's torch generator (reset distribution).
        compile: ``torch.compile`` the step's pure part and the observations (torch backend only; the first step
            then takes a while on CPU, later ones run fused kernels; results agree with eager to float rounding).
        close_start_share: Training curriculum (``reach`` only): the share of episodes whose start is drawn with the
            arms close, i.e. inter-arm clearance at most ``close_start_clearance`` (still collision-free). The rest
            start as in the ParallelEnv's ρ0. 0 (default) keeps ρ0 exactly; evaluation always uses ρ0.
        close_start_clearance: Largest start clearance of a close start (m); must exceed the threshold D.
        safety_filter_margin: Puts the safety filter in the loop (shielded training): each step's actions pass
            :func:`marl_arms.safety.safe_motion.safe_step` first, the same choice as
            :class:`marl_arms.safety.filter.SafetyFilter` makes at evaluation, so no step goes below D (m kept above D;
            None, the default, steps the actions as given).
        safety_filter_weight: Reward per step and agent times the share of motion the filter took away, averaged over
            both arms (a shared term like the collision penalty; the sign lives in the weight, e.g. -2). Reported in
            ``info["reward_terms"]["safety_filter"]``.
    """

    def __init__(self, config: EnvConfig | dict | None, num_envs: int, device: str | torch.device = "cpu",
                 dtype: torch.dtype = torch.float32, collision_backend: str = "torch", seed: int = 0,
                 compile: bool = False, close_start_share: float = 0.0, close_start_clearance: float = 0.1,
                 safety_filter_margin: float | None = None, safety_filter_weight: float = 0.0) -> None:
        self.config = config if isinstance(config, EnvConfig) else EnvConfig.from_dict(config)
        check_close_starts(self.config, close_start_share, close_start_clearance)
        check_training_filter(safety_filter_margin, safety_filter_weight)
        if safety_filter_margin is not None:
            check_kinematic(self.config)
        _check_batch(num_envs, dtype, collision_backend)
        self.safety_filter_margin = None if safety_filter_margin is None else float(safety_filter_margin)
        self.safety_filter_weight = float(safety_filter_weight)
        self.close_start_share, self.close_start_clearance = float(close_start_share), float(close_start_clearance)
        self.num_envs, self.device, self.dtype = num_envs, torch.device(device), dtype
        self.collision_backend, self.max_steps = collision_backend, self.config.max_steps
        self._build_parts()
        self._allocate_state()
        self.reset(seed)
        use_compile = compile and collision_backend == "torch"
        wrap = (lambda f: torch.compile(f, dynamic=False)) if use_compile else (lambda f: f)
        self._transition_fn, self._observe_fn, self._task_fn = (
            wrap(self._transition), wrap(self.observe), wrap(self._task_actions))

    # ------------------------------------------------------------------ setup
    def _build_parts(self) -> None:
        """The geometry, sampler, action map, shield, observer and reward terms of the config."""
        c = self.config
        self.base_poses = c.resolved_base_poses()
        self.arm_geometry = DualArmGeometry(self.base_poses, c.link_radii, self.dtype, self.device,
                                            self.collision_backend)
        self.fk = self.arm_geometry.fk
        self.rewards = RewardTerms(c.rewards)
        self.action_map = ActionMap(c, self.num_envs, self.fk, self.dtype, self.device)
        self._scale, self._base_rot = self.action_map.scale, self.action_map.base_rot
        # looked up per call, so that a wrapper on the env's ``_geometry`` sees the sampling's calls too
        self.sampler = EpisodeSampler(c, self.arm_geometry, lambda q: self._geometry(q), self.close_start_share,
                                      self.close_start_clearance)
        self.shield = BatchedShield(self.arm_geometry, self.action_map, c.collision_threshold)
        self.observer = BatchedObserver(c, self.base_poses, self.dtype, self.device)
        torque_mode = c.dynamics == "torque"
        self.dynamics = TorchDualArmDynamics(self.base_poses, dtype=self.dtype, device=self.device) \
            if c.dynamics_infos or self.rewards.needs_torques or torque_mode else None
        """The torch twin of the arms' dynamics, when ``dynamics_infos``, a torque reward term or ``dynamics: torque``
        asks."""
        self.drives = TorchDrives(self.dynamics, c.dt, c.drive_substeps, c.drive_frequency_hz,
                                  c.drive_damping_ratio, c.max_joint_speed) if torque_mode else None
        """With ``dynamics: torque``, the drives that move the arms to :meth:`next_q`'s targets (run eagerly: compiled,
        their unrolled substeps take minutes to compile)."""
        self.scenario = c.scenario()
        """The obstacle scenario (None without obstacles)."""
        self._base_rot = torch.as_tensor(self.base_poses[:, :3, :3], dtype=self.dtype, device=self.device)
        self._base_pos = torch.as_tensor(self.base_poses[:, :3, 3], dtype=self.dtype, device=self.device)

    def _allocate_state(self) -> None:
        """The episode state, batch last (joint or xyz first): elementwise ops and reductions stay contiguous."""
        c, n, kw = self.config, self.num_envs, {"dtype": self.dtype, "device": self.device}
        self._rows = torch.arange(n, device=self.device)
        self._num_targets = 1 if c.task in STATIC_TASKS else c.max_steps + 1
        self._q = torch.zeros(NUM_JOINTS, 2, n, **kw)
        tracked = c.observe_joint_motion or self.dynamics is not None
        self._joint_velocity = torch.zeros(NUM_JOINTS, 2, n, **kw) if tracked else None
        self._drive_velocity = torch.zeros(NUM_JOINTS, 2, n, **kw) if self.drives is not None else None
        """With ``dynamics: torque``, the drives' joint velocities (the observed ones), joint first."""
        self.t = torch.zeros(n, dtype=torch.long, device=self.device)
        """Steps taken in the current episode. Shape: (N,)."""
        self._targets = torch.zeros(3, 2, self._num_targets, n, **kw)
        self._ee = torch.zeros(3, 2, n, **kw)
        self.clearance = torch.zeros(n, **kw)
        """Signed inter-arm clearance at the current configurations (m). Shape: (N,)."""
        self._self_d = torch.zeros(2, n, **kw)
        self._sep = torch.zeros(3, n, **kw)  # separation direction, arm 0 -> arm 1
        self._allocate_obstacles()
        self._pose = c.target == "pose"
        self._target_rot = torch.zeros(self._num_targets, n, 2, 3, 3, **kw) if self._pose else None
        self._hand_rot = torch.zeros(n, 2, 3, 3, **kw) if self._pose else None

    def _allocate_obstacles(self) -> None:
        """Every env's obstacle paths, stored xyz first and step-major, (3, n, (T + 1) N), so that each env's
        obstacles at its own step are one contiguous gather; and the per-step obstacle contacts (nothing without
        obstacles)."""
        self.obstacle_clearance = torch.full((self.num_envs, 2), float("inf"), dtype=self.dtype, device=self.device)
        """Each arm's clearance to the obstacles at the current step (m; +inf without obstacles). Shape: (N, 2)."""
        if self.scenario is None:
            return
        s, n, kw = self.scenario, self.config.num_obstacles, {"dtype": self.dtype, "device": self.device}
        steps, self._obstacle_kinds = self.config.max_steps + 1, s.static_kinds + s.moving_kinds
        self._moving = torch.tensor([False] * len(s.static_kinds) + [True] * len(s.moving_kinds), device=self.device)
        self._moving_host = self._moving.cpu()  # the filter's slot kinds, read without a device sync
        self._paths = {name: torch.zeros(3, n, steps * self.num_envs, **kw) for name in ("starts", "ends",
                                                                                            "velocities")}
        self._radii = torch.ones(n, self.num_envs, **kw)
        self._obstacle_slots = torch.zeros(2, n, self.num_envs, **kw)  # per arm and slot clearance
        self._obstacle_vector = torch.zeros(3, 2, n, self.num_envs, **kw)

    @property
    def obstacle_paths(self) -> ObstaclePaths | None:
        """The obstacles of each env's episode at every step (views; None without obstacles)."""
        if self.scenario is None:
            return None
        n, steps = len(self._obstacle_kinds), self.config.max_steps + 1
        view = lambda x: x.reshape(3, n, steps, self.num_envs).permute(3, 2, 1, 0)  # noqa: E731 - (N, T + 1, n, 3)
        return ObstaclePaths(self._obstacle_kinds, view(self._paths["starts"]), view(self._paths["ends"]),
                             self._radii.T, view(self._paths["velocities"]), self._moving)

    def _obstacles_at(self, name: str, t: torch.Tensor) -> torch.Tensor:
        """Each env's obstacle ``starts``, ``ends`` or ``velocities`` at its step ``t`` (N,). Shape: (3, n, N)."""
        index = t.clamp(0, self.max_steps) * self.num_envs + self._rows
        return torch.index_select(self._paths[name], 2, index)

    def _obstacle_batch(self, t: torch.Tensor) -> ObstacleBatch:
        """Each env's obstacles at its step ``t`` (N,) (views of the xyz-first gathers, unvalidated)."""
        return ObstacleBatch.unchecked(self._obstacle_kinds, self._obstacles_at("starts", t).permute(2, 1, 0),
                                       self._obstacles_at("ends", t).permute(2, 1, 0), self._radii.T)

    def _obstacle_contacts(self, q: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per arm and slot, the clearance and nearest-point vector at joints ``q`` (7, 2, N) and steps ``t`` (N,)
        of all envs (:func:`~marl_arms.envs.obstacle_views.slot_contacts_xyz_first`): (2, n, N) and (3, 2, n, N)."""
        starts, ends = link_segments_xyz_first(self.fk, q)
        obstacles = self._obstacle_batch(t)
        gap = link_obstacle_gaps_xyz_first(starts, ends, obstacles)  # (3, 2, 3, n, N)
        radii = torch.tensor(list(self.config.link_radii), dtype=gap.dtype, device=gap.device)
        distance = (gap * gap).sum(0).sqrt() - (radii[:, None, None] + self._radii[None])  # (2, 3, n, N)
        return slot_contacts_xyz_first(gap, distance)

    def _write_obstacles(self, env_ids: torch.Tensor, paths: ObstaclePaths) -> None:
        """Writes new episodes' obstacle paths into rows ``env_ids``."""
        n, steps = len(self._obstacle_kinds), self.config.max_steps + 1
        for name in ("starts", "ends", "velocities"):
            self._paths[name] = _writable(self._paths[name])
            rows = getattr(paths, name).to(self.device, self.dtype).permute(3, 2, 1, 0)  # (3, n, T + 1, k)
            self._paths[name].view(3, n, steps, self.num_envs)[..., env_ids] = rows
        self._radii = _writable(self._radii)
        self._radii[:, env_ids] = paths.radii.to(self.device, self.dtype).T

    @property
    def q(self) -> torch.Tensor:
        """Joint angles of both arms (rad); a view, writable. Shape: (N, 2, 7)."""
        return self._q.permute(2, 1, 0)

    @property
    def ee_pos(self) -> torch.Tensor:
        """End-effector positions (world, m). Shape: (N, 2, 3)."""
        return self._ee.permute(2, 1, 0)

    @property
    def self_distance(self) -> torch.Tensor:
        """Signed self distance of each arm (m). Shape: (N, 2)."""
        return self._self_d.T

    @property
    def target_pos(self) -> torch.Tensor:
        """Targets of each step (track) or the one static target (reach) (world, m). Shape: (N, S, 2, 3)."""
        return self._targets.permute(3, 2, 1, 0)

    def geometry(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:class:`~marl_arms.robot.geometry.DualArmGeometry` of the configured backend: ``q`` (B, 2, 7) ->
        ``(ee_pos (B, 2, 3), clearance (B,), self_distance (B, 2))``."""
        return self.arm_geometry(q)

    def _geometry(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`~marl_arms.robot.geometry.DualArmGeometry.joint_first`: ``q`` (7, 2, B) -> ``(ee (3, 2, B),
        clearance (B,), self distance (2, B), separation direction (3, B))``."""
        return self.arm_geometry.joint_first(q)

    # ------------------------------------------------------------------ episodes
    def reset(self, seed: int | None = None) -> torch.Tensor:
        """Samples new episodes for all envs (reseeding first when ``seed`` is given).

        Returns:
            The observations. Shape: (N, 2, 38).
        """
        if seed is not None:
            self.sampler.generator.manual_seed(int(seed))
        self.reset_envs(self._rows)
        return self.observations()

    def reset_envs(self, env_ids: torch.Tensor) -> None:
        """Samples new collision-free episodes for the envs ``env_ids`` (shape (k,), long)."""
        if len(env_ids):
            q0, targets, target_q = self.sampler.sample(len(env_ids))
            self._start(env_ids, q0, targets, target_q, self._draw_obstacles(q0, target_q[:, 0]))

    def _draw_obstacles(self, q0: torch.Tensor, target_q: torch.Tensor) -> ObstaclePaths | None:
        """The scenario's obstacles for episodes from ``q0`` to ``target_q`` ((k, 2, 7) each), drawn from the
        sampler's generator; None without obstacles."""
        if self.scenario is None:
            return None
        c = self.config
        drawn = sample_episode_obstacles(self.sampler.generator, self.scenario, self.fk, c.link_radii,
                                         c.collision_threshold, q0, target_q, c.max_steps * c.dt, c.max_joint_speed,
                                         c.max_steps)
        return ObstaclePaths.from_scenario(drawn, c.max_steps, c.dt)

    def reset_to(self, episodes: Sequence[Episode], env_ids: torch.Tensor | Sequence[int] | None = None) -> None:
        """Starts given episodes (as the ParallelEnv's ``reset(options={"episode": ...})``).

        Args:
            episodes: One :class:`~marl_arms.envs.simulator.Episode` per env in ``env_ids``.
            env_ids: The envs to start (default: all, in order).
        """
        ids = self._rows if env_ids is None else torch.as_tensor(env_ids, dtype=torch.long, device=self.device)
        if len(episodes) != len(ids):
            raise ValueError(f"need one episode per env id: got {len(episodes)} episodes for {len(ids)} env ids")
        q0 = np.stack([np.asarray(e.q0, dtype=np.float64) for e in episodes])
        target_q = np.stack([np.asarray(e.target_q, dtype=np.float64) for e in episodes])
        self.set_episodes(ids, torch.as_tensor(q0), torch.as_tensor(target_q), self._episode_obstacles(episodes))

    def _episode_obstacles(self, episodes: Sequence[Episode]) -> ObstaclePaths | None:
        """The episodes' obstacles stacked; raises ``ValueError`` when they do not fit the config."""
        if self.scenario is None:
            if any(e.obstacles is not None for e in episodes):
                raise ValueError("episodes have obstacles but the env has none configured (env.obstacles is null)")
            return None
        kinds, steps = self._obstacle_kinds, self.config.max_steps + 1
        for k, e in enumerate(episodes):
            if e.obstacles is None or tuple(e.obstacles.kinds) != kinds or e.obstacles.num_steps != steps:
                got = None if e.obstacles is None else f"{list(e.obstacles.kinds)} over {e.obstacles.num_steps}"
                raise ValueError(f"episode {k} needs obstacles with the slot kinds {list(kinds)} over {steps} steps, "
                                 f"got {got}")
        return ObstaclePaths.stack([e.obstacles for e in episodes], self.dtype, self.device)

    def set_episodes(self, env_ids: torch.Tensor, q0: torch.Tensor, target_q: torch.Tensor,
                     obstacles: ObstaclePaths | None = None) -> None:
        """Starts episodes from start configurations and target-generating joint trajectories.

        Args:
            env_ids: The envs to start. Shape: (k,).
            q0: Start joint angles (rad). Shape: (k, 2, 7).
            target_q: Joint angles generating the target of each step. Shape: (k, max_steps + 1, 2, 7).
            obstacles: The episodes' obstacles (required with ``obstacles`` configured; None draws none).
        """
        if (obstacles is None) != (self.scenario is None):
            raise ValueError("set_episodes needs the episodes' obstacles exactly when the env has obstacles "
                             f"configured ({'none' if self.scenario is None else self._obstacle_kinds})")
        k, steps = len(env_ids), self.config.max_steps + 1
        if tuple(q0.shape) != (k, 2, NUM_JOINTS) or tuple(target_q.shape) != (k, steps, 2, NUM_JOINTS):
            raise ValueError(f"need q0 of shape {(k, 2, NUM_JOINTS)} and target_q of shape "
                             f"{(k, steps, 2, NUM_JOINTS)}, got {tuple(q0.shape)} and {tuple(target_q.shape)}")
        target_q = target_q.to(self.device, self.dtype)[:, : self._num_targets]
        ee, _, _, _ = self._geometry(target_q.reshape(-1, 2, NUM_JOINTS).permute(2, 1, 0))
        targets = ee.reshape(3, 2, k, self._num_targets).permute(0, 1, 3, 2)
        self._start(env_ids.to(self.device), q0.to(self.device, self.dtype), targets, target_q, obstacles)

    def _start(self, env_ids: torch.Tensor, q0: torch.Tensor, targets: torch.Tensor, target_q: torch.Tensor,
               obstacles: ObstaclePaths | None = None) -> None:
        """Writes new episodes into rows ``env_ids``: ``q0`` (k, 2, 7), ``targets`` (3, 2, S, k), their
        generating joint angles ``target_q`` (k, S, 2, 7) (the target rotations of ``target: pose``) and their
        obstacles."""
        if self._pose:
            self._target_rot, self._hand_rot = _writable(self._target_rot), _writable(self._hand_rot)
            k, steps = target_q.shape[:2]
            rot = self.fk.hand_rotation(target_q[:, : self._num_targets].reshape(-1, 2, NUM_JOINTS))
            self._target_rot[:, env_ids] = rot.reshape(k, steps, 2, 3, 3).transpose(0, 1)
            self._hand_rot[env_ids] = self.fk.hand_rotation(q0)
        q0 = q0.permute(2, 1, 0)
        self._q, self.t, self._ee, self.clearance, self._self_d, self._sep = (
            _writable(v) for v in (self._q, self.t, self._ee, self.clearance, self._self_d, self._sep))
        self._q[:, :, env_ids] = q0
        self.t[env_ids] = 0
        if self._joint_velocity is not None:
            self._joint_velocity = _writable(self._joint_velocity)
            self._joint_velocity[:, :, env_ids] = 0.0
        if self._drive_velocity is not None:
            self._drive_velocity = _writable(self._drive_velocity)
            self._drive_velocity[:, :, env_ids] = 0.0
        self._targets[..., env_ids] = targets
        ee, clearance, self_d, sep = self._geometry(q0)
        self._ee[:, :, env_ids], self.clearance[env_ids], self._self_d[:, env_ids] = ee, clearance, self_d
        self._sep[:, env_ids] = sep
        if obstacles is not None:
            self._write_obstacles(env_ids, obstacles)
            self._update_obstacles(*self._obstacle_contacts(self._q, self.t))

    def _update_obstacles(self, slots: torch.Tensor, vector: torch.Tensor) -> None:
        """Stores the per-slot obstacle contacts of all envs ((2, n, N), (3, 2, n, N)) and each arm's obstacle
        clearance."""
        self._obstacle_slots, self._obstacle_vector = slots, vector
        self.obstacle_clearance = slots.amin(1).T

    # ------------------------------------------------------------------ transition
    def check_actions(self, actions: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Validates actions (N, 2, 7) and returns them on the env's device and dtype; raises ``ValueError`` naming
        the bad value and what is allowed, leaving the env unchanged (:meth:`ActionMap.check`)."""
        return self.action_map.check(actions)

    def next_q(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint angles after validated joint-space actions (N, 2, 7), clipped to the limits, and the number of
        clipped joints; joint first: shapes (7, 2, N) and (2, N)."""
        return self.action_map.next_q(self._q, actions)

    def _task_actions(self, q: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The ``delta`` actions of task-space ``actions`` at ``q`` (compiled when asked). Shapes: (N, 2, 7)."""
        return self.action_map.task_deltas(q, actions)

    def _transition(self, actions: torch.Tensor, driven: tuple[torch.Tensor, torch.Tensor] | None = None) -> tuple:
        """The pure part of a step (compiled when asked): next joints, geometry, errors and rewards. ``driven``: the
        next joints and clip counts that the drives reached (``dynamics: torque``, :meth:`_drive`), else None.

        Returns:
            ``(q (7, 2, N), t (N,), ee (3, 2, N), clearance (N,), self distance (2, N), separation (3, N),
            pos_error (N, 2), reward (N, 2), weighted terms [(N, 2)], clipped (2, N), hand rotations (N, 2, 3, 3),
            orientation error (N, 2))``; the last two are None with position targets.
        """
        q, clipped = self.next_q(actions) if driven is None else driven
        t = self.t + 1
        ee, clearance, self_d, sep = self._geometry(q)
        diff = self._target(t) - ee
        pos_error = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt().T  # (N, 2)
        dq, dt = (q - self._q).permute(2, 1, 0), self.config.dt
        quantities = StepQuantities(pos_error, dq, clearance[:, None].expand(-1, 2),
                                    self.clearance[:, None].expand(-1, 2),
                                    self_d.T, self.config.collision_threshold, q=q.permute(2, 1, 0),
                                    joint_velocity=dq / dt, dt=dt)
        if self.dynamics is not None:
            quantities.torque = step_torques(self.dynamics, self.q, self._joint_velocity.permute(2, 1, 0), dq / dt, dt)
        contacts = None
        if self.scenario is not None:
            contacts = self._obstacle_contacts(q, t)
            quantities.obstacle_clearance = contacts[0].amin(1).T
        hand_rot = orient = None
        if self._pose:
            hand_rot = self.fk.hand_rotation(q.permute(2, 1, 0))
            error = rotation_error(self._rotation_target(t), hand_rot)
            orient = (error * error).sum(-1).sqrt()  # (N, 2)
            quantities.orient_error = orient
        reward, terms = self.rewards(quantities)
        return (q, t, ee, clearance, self_d, sep, pos_error, reward, terms, clipped, hand_rot, orient,
                quantities.torque, contacts)

    def _drive(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``dynamics: torque``: the drives' step towards :meth:`next_q`'s targets; stores their velocities and returns
        the joints they reached and the targets' clip counts, joint first: shapes (7, 2, N) and (2, N)."""
        target, clipped = self.next_q(actions)
        q, qd, _ = self.drives.step(self.q, self._drive_velocity.permute(2, 1, 0), target.permute(2, 1, 0))
        self._drive_velocity = qd.permute(2, 1, 0).contiguous()
        return q.permute(2, 1, 0).contiguous(), clipped

    def filter_actions(self, actions: torch.Tensor, margin: float | torch.Tensor | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The in-the-loop safety filter of validated joint-space actions (N, 2, 7) at the current state; nothing is
        stepped (:meth:`BatchedShield.filter_actions`). ``margin``: None for the env's ``safety_filter_margin``.

        Returns:
            ``(actions (N, 2, 7), slowdown (N, 2), changed (N,))``.
        """
        check_kinematic(self.config)
        margin = self.safety_filter_margin if margin is None else margin
        return self.shield.filter_actions(self._q, (self.clearance, self._self_d.T), actions, margin,
                                          self.filter_obstacles())

    def shield_actions(self, actions: torch.Tensor, margin: float | None = None, fast_margin: float | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`filter_actions` in the env's own action space (:meth:`BatchedShield.shield_actions`); nothing is
        stepped. ``margin``: None for the env's ``safety_filter_margin``.

        Returns:
            ``(actions (N, 2, 7), changed (N,))``: rows the filter left alone hold the input actions.
        """
        check_kinematic(self.config)
        margin = self.safety_filter_margin if margin is None else margin
        return self.shield.shield_actions(self._q, (self.clearance, self._self_d.T), actions, margin, fast_margin,
                                          self.filter_obstacles())

    def filter_obstacles(self) -> ObstacleBatch | None:
        """What the safety filter keeps clear of this step: the obstacles now, each moving one grown by
        ``max_speed · dt`` (where it can be at the next step) and swept ahead along its velocity
        (:func:`~marl_arms.safety.obstacle_margin.inflate_moving`, :data:`~marl_arms.safety.obstacle_margin.
        DEFAULT_LOOKAHEAD_S`, as the evaluation's filter); None without obstacles."""
        if self.scenario is None:
            return None
        velocities = self._obstacles_at("velocities", self.t).permute(2, 1, 0)  # (N, n, 3)
        return inflate_moving(self._obstacle_batch(self.t), self._moving_host, self.scenario.max_speed,
                              self.config.dt, velocities, DEFAULT_LOOKAHEAD_S)

    def step(self, actions: torch.Tensor | np.ndarray) -> BatchedStep:
        """Steps all envs; finished ones are reset and report their reset observations (see :class:`BatchedStep`)."""
        actions = self.check_actions(actions)
        if self.action_map.task_mode:  # from here on, the equivalent ``delta`` actions
            actions = self._task_fn(self.q, actions)
        slowdown = None
        if self.safety_filter_margin is not None:
            actions, slowdown, _ = self.filter_actions(actions)
        previous_q = self._q
        driven = None if self.drives is None else self._drive(actions)
        (self._q, self.t, self._ee, self.clearance, self._self_d, self._sep, pos_error, reward, terms, clipped,
         hand_rot, orient, torque, contacts) = self._transition_fn(actions, driven)
        obstacles = contacts is not None
        if obstacles:
            self._update_obstacles(*contacts)
        if self._joint_velocity is not None:
            self._joint_velocity = (self._q - previous_q) / self.config.dt
        truncated = self.t >= self.max_steps
        info = {"pos_error": pos_error, "clearance": self.clearance,
                "cost": near_collision(self.clearance, self._self_d.T, self.config.collision_threshold,
                                       self.config.cost_margin, self.obstacle_clearance if obstacles else None),
                "collision": self.clearance < self.config.collision_threshold, "self_distance": self._self_d.T,
                "joints_clipped": clipped.T, "reward_terms": dict(zip(self.rewards.names, terms))}
        if self._pose:
            self._hand_rot, info["orient_error"] = hand_rot, orient
        if obstacles:
            info["obstacle_clearance"] = self.obstacle_clearance
            info["obstacle_collision"] = self.obstacle_clearance < self.config.collision_threshold
        if self.config.dynamics_infos:
            info["joint_torque"] = torque
            info["energy_j"], info["effort"], info["peak_torque_share"] = step_costs(
                torque, self._joint_velocity.permute(2, 1, 0), self.dynamics.torque_limits, self.config.dt)
        if slowdown is not None:
            penalty = self.safety_filter_weight * slowdown.mean(1, keepdim=True).expand(-1, 2)
            reward = reward + penalty
            info["reward_terms"]["safety_filter"], info["safety_filter_slowdown"] = penalty, slowdown
        done_ids = torch.nonzero(truncated).flatten()
        if len(done_ids):
            self._reset_finished(done_ids, info)
        obs, info["state"] = self._observe_fn()
        return BatchedStep(obs, reward, torch.zeros_like(truncated), truncated, info)

    def _reset_finished(self, done_ids: torch.Tensor, info: dict) -> None:
        """Puts the last observations, state, joints and end effectors into ``info`` (``final_*``), then resets the
        envs ``done_ids`` (shape (k,), long)."""
        info["final_observation"], info["final_state"] = self._observe_fn()
        info["final_q"], info["final_ee_pos"] = self.q.clone(), self.ee_pos.clone()
        # the reset writes rows in place: keep the step's tensors in ``info`` intact
        self._ee, self.clearance, self._self_d, self._sep = (
            v.clone() for v in (self._ee, self.clearance, self._self_d, self._sep))
        if self._pose:
            self._hand_rot = self._hand_rot.clone()
        self.reset_envs(done_ids)  # the obstacle contacts are replaced, not written in place

    # ------------------------------------------------------------------ views
    def _target(self, t: torch.Tensor) -> torch.Tensor:
        """Targets of step ``t`` per env (world, m), xyz first. Shape: (3, 2, N)."""
        if self._num_targets == 1:
            return self._targets[:, :, 0]
        flat = self._targets.reshape(3, 2, -1)  # (3, 2, S * N): step-major
        return torch.index_select(flat, 2, t.clamp(0, self.max_steps) * self.num_envs + self._rows)

    def _rotation_target(self, t: torch.Tensor) -> torch.Tensor:
        """Target rotations of step ``t`` per env (world). Shape: (N, 2, 3, 3)."""
        if self._num_targets == 1:
            return self._target_rot[0]
        return self._target_rot[t.clamp(0, self.max_steps), self._rows]

    def _state_feature_first(self) -> torch.Tensor:
        """The global state with the feature axis first (:meth:`BatchedObserver.state`). Shape: (S, N)."""
        target = self._target(self.t + 1)
        rotation = self._rotation_target(self.t + 1) if self._pose else None
        velocity = (self._joint_velocity if self.drives is None else self._drive_velocity) \
            if self.config.observe_joint_motion else None
        return self.observer.state(self._q, self.t, target, self._ee, self.clearance, self._sep, rotation,
                                   self._hand_rot, velocity)

    def state(self) -> torch.Tensor:
        """The global state of each env (the ParallelEnv's layout). Shape: (N, 37)."""
        return self.observe()[1]

    def observe(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(observations (N, 2, 38), state (N, 37))`` (the longer layouts of ``target: pose``,
        ``observe_joint_motion`` and obstacles: see the env card; :meth:`BatchedObserver.observations`)."""
        s = self._state_feature_first()
        obs, state = self.observer.observations(s), s.T
        if self.scenario is None:
            return obs, state
        starts, ends, velocities = (self._obstacles_at(name, self.t) for name in ("starts", "ends", "velocities"))
        views = (obstacle_state_feature_first(starts, ends, self._radii, velocities, self._obstacle_slots),
                 obstacle_observations_feature_first(self._base_rot, self._base_pos, starts, ends, self._radii,
                                                     velocities, self._obstacle_slots, self._obstacle_vector))
        return torch.cat([obs, views[1]], -1), torch.cat([state, views[0].T], -1)

    def observations(self) -> torch.Tensor:
        """Per-agent observations. Shape: (N, 2, 38)."""
        return self.observe()[0]
