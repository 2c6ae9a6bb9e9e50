"""N dual-arm environments stepped at once as torch tensors (CPU or CUDA): the fast path for RL training.

This is the same environment as :class:`marl_arms.envs.parallel_env.DualArmParallelEnv`
(``tests/envs/test_batched_env.py`` proves the transitions equal, float64 to 1e-9, float32 to 1e-4): same kinematics
(Table 1), tasks and reset distribution (:mod:`marl_arms.envs.tasks`), action semantics, reward terms
(:class:`marl_arms.envs.rewards.RewardTerms`), observation and state layouts (see the ParallelEnv's module docstring)
and truncation after ``max_steps``. Finished environments reset automatically; :meth:`BatchedDualArmEnv.step` then
returns the reset observations and the last ones in ``info["final_observation"]``.

=====================  ==================================================================
``step(actions)``      actions ``(N, 2, 7)`` in [-1, 1] (finite values outside are clipped)
observations           ``(N, 2, 38)``: per agent, the ParallelEnv's observation layout
state                  ``(N, 37)``: the global state
reward                 ``(N, 2)``: per agent, shared collision penalty included
terminated/truncated   ``(N,)`` bool; no terminations, truncation at ``max_steps``
=====================  ==================================================================

Collision backends: ``torch`` (closed-form capsule distances of :mod:`marl_arms.robot.segment_distance`, the
accelerator) and ``coal`` (coal's per-pair functors in a loop over environments after vectorised FK, the reference).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from marl_arms.config import STATIC_TASKS, EnvConfig
from marl_arms.control.task_space import jacobian_map, joint_step_of, task_actions
from marl_arms.envs.costs import near_collision
from marl_arms.envs.rewards import RewardTerms, StepQuantities
from marl_arms.envs.simulator import (
    AFFINE_OBS_DIM,
    CLEARANCE_SLOT,
    ERROR_SLOT,
    FINE_ORIENT_RADIUS,
    JOINT_MOTION_SLOTS,
    POSE_SLOTS,
    STATE_DIM,
    Episode,
    fine_error,
    joint_motion_slots,
    near_contact,
    observation_map,
)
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
from marl_arms.robot.collision import AXIS_CONTACT, SELF_PAIRS, CoalCollisionChecker, capsule_poses
from marl_arms.robot.kinematics import (
    DH_A,
    DH_ALPHA,
    DH_D,
    DH_THETA_OFFSET,
    JOINT_LOWER,
    JOINT_UPPER,
    NUM_JOINTS,
    forward_kinematics,
)
from marl_arms.robot.orientation import rotation_error
from marl_arms.robot.segment_distance import segment_distance_xyz_first, segment_gap_xyz_first
from marl_arms.safety.safe_motion import (
    DEFAULT_LEVELS,
    check_safety_filter,
    reachable_box,
    safe_step,
    speed_margin,
    speed_pairs,
)

COLLISION_BACKENDS = ("torch", "coal")


def reuse_freed_memory(threshold_bytes: int = 32 << 20) -> bool:
    """Lets glibc keep freed memory blocks up to ``threshold_bytes`` instead of returning them to the OS.

    An eager step allocates fresh temporaries of a few hundred kB; above glibc's default mmap threshold each one is a
    new mapping whose pages fault in on first touch, which made the segment-distance kernel about 3x slower here.
    Process-wide and opt-in (the benchmark and trainers call it); a no-op returning False without glibc.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    return bool(libc.mallopt(m_mmap_threshold, threshold_bytes)) and bool(
        libc.mallopt(m_trim_threshold, 4 * threshold_bytes))


SIDE_BATCH = 64
"""Candidates per pending row and arm in one round of the ``cross`` task's per-arm side sampling."""
SAMPLING_BATCH = 1 << 15
"""Most candidate configurations one rejection-sampling round draws (bounds memory; small resets stay one call)."""


def _check_share(name: str, share: float) -> None:
    """Raises ``ValueError`` unless ``share`` is a number in [0, 1]."""
    if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= share <= 1.0:
        raise ValueError(f"{name} must be a number in [0, 1], got {share!r}")


def check_close_starts(config: EnvConfig, share: float, clearance: float) -> None:
    """Raises ``ValueError`` naming a bad close-start curriculum setting (see :class:`BatchedDualArmEnv`)."""
    _check_share("close_start_share", share)
    if share and config.task != "reach":
        raise ValueError(f"close_start_share applies to the reach task only (track episodes start on their "
                         f"trajectory, cross episodes on the own side), got {share!r} with task={config.task!r}; "
                         "set close_start_share=0")
    d = config.collision_threshold
    if isinstance(clearance, bool) or not isinstance(clearance, (int, float)) or (share and not clearance > d):
        raise ValueError(f"close_start_clearance must be a number > collision_threshold={d} m, got {clearance!r}")


def check_training_filter(margin: float | None, weight: float) -> None:
    """Raises ``ValueError`` naming a bad in-the-loop safety filter setting (see :class:`BatchedDualArmEnv`)."""
    if margin is not None:
        check_safety_filter(margin)
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not math.isfinite(weight):
        raise ValueError(f"safety_filter_weight must be a finite number, got {weight!r}")
    if weight and margin is None:
        raise ValueError(f"safety_filter_weight={weight!r} needs the filter in the loop: set safety_filter_margin "
                         "(e.g. 0.003) or the weight to 0")


def _exact(value: float) -> float:
    """Rounds cos/sin of Table 1's right angles (e.g. ``cos(pi/2) = 6e-17``) to exact 0 so their terms drop out."""
    return 0.0 if abs(value) < 1e-12 else float(value)


class TorchDualArmFK:
    """Fused forward kinematics of both arms, xyz first and the batch last (elementwise torch ops only).

    With ``P_k = P_{k-1} R_z(θ_k) T_z(d_k) T_x(a_k) R_x(α_k)`` only two columns rotate by ``θ_k`` and the origin moves
    by ``a_k x + d_k z``, so a joint costs a few elementwise operations instead of a 4x4 product. Equal to
    :func:`marl_arms.robot.kinematics.forward_kinematics` (tested).

    Args:
        base_poses: Base pose of each arm in the world. Shape: (2, 4, 4).
        dtype: Floating dtype of the results.
        device: Torch device.
    """

    def __init__(self, base_poses: np.ndarray, dtype: torch.dtype, device: torch.device) -> None:
        base = torch.as_tensor(base_poses, dtype=dtype, device=device)
        self._base_cols = [base[:, :3, k].T[:, :, None].contiguous() for k in range(4)]  # x, y, z, origin: (3, 2, 1)
        self._offset = torch.as_tensor(DH_THETA_OFFSET, dtype=dtype, device=device)
        self._joints = [(_exact(DH_D[i]), _exact(DH_A[i]), _exact(math.cos(DH_ALPHA[i])), _exact(math.sin(DH_ALPHA[i])))
                        for i in range(NUM_JOINTS)]

    def origins(self, q: torch.Tensor) -> list[torch.Tensor]:
        """World origins of frames 0..7.

        Args:
            q: Joint angles of both arms (rad). Shape: (B, 2, 7).

        Returns:
            Eight tensors of shape (3, 2, B) (xyz, arm, batch).
        """
        return self.origins_joint_first(q.permute(2, 1, 0))

    def hand_rotation(self, q: torch.Tensor) -> torch.Tensor:
        """World rotation of each hand (frame 7).

        Args:
            q: Joint angles of both arms (rad). Shape: (B, 2, 7).

        Returns:
            Shape: (B, 2, 3, 3).
        """
        _, _, columns = self._chain(q.permute(2, 1, 0))
        return torch.stack([v.expand(3, 2, q.shape[0]) for v in columns], 1).permute(3, 2, 0, 1)

    def jacobian(self, q: torch.Tensor) -> torch.Tensor:
        """World geometric Jacobian of each hand (:func:`marl_arms.control.ik.geometric_jacobian`, from the same
        recursion as :meth:`origins`).

        Args:
            q: Joint angles of both arms (rad). Shape: (B, 2, 7).

        Returns:
            Shape: (B, 2, 6, 7).
        """
        origins, axes, _ = self._chain(q.permute(2, 1, 0))
        full = lambda vs: torch.stack([v.expand(3, 2, q.shape[0]) for v in vs], 1)  # noqa: E731 - (3, k, 2, B)
        axis, lever = full(axes), origins[-1][:, None] - full(origins[:-1])
        return torch.cat([torch.linalg.cross(axis, lever, dim=0), axis], 0).permute(3, 2, 0, 1)

    def origins_joint_first(self, q: torch.Tensor) -> list[torch.Tensor]:
        """:meth:`origins` for joint angles laid out joint first. ``q``: (7, 2, B); returns eight (3, 2, B)."""
        return [v.expand(3, 2, q.shape[-1]) for v in self._chain(q)[0]]

    def _chain(self, q: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor], tuple[torch.Tensor, ...]]:
        """The recursion along the chain for joint-first ``q`` (7, 2, B): the origins of frames 0..7, the joint axes
        z_0..z_6 and the columns (x, y, z) of frame 7, each (3, 2, B) or broadcastable to it."""
        theta = (q + self._offset[:, None, None]).contiguous()  # (7, 2, B)
        cos, sin = theta.cos(), theta.sin()
        x, y, z, p = self._base_cols
        origins, axes = [p], []
        for i, (d, a, ca, sa) in enumerate(self._joints):
            axes.append(z)
            c, s = cos[i], sin[i]
            xr, yr = x * c + y * s, y * c - x * s  # columns after R_z(θ)
            if a:
                p = p + a * xr
            if d:
                p = p + d * z
            x, y, z = xr, _combine(ca, yr, sa, z), _combine(ca, z, -sa, yr)  # columns after R_x(α)
            origins.append(p)
        return origins, axes, (x, y, z)


def _writable(x: torch.Tensor) -> torch.Tensor:
    """``x``, or a normal copy when it was made under ``torch.inference_mode`` (as in rsl-rl's rollouts) and is about
    to be written in place outside it."""
    return x.clone() if x.is_inference() and not torch.is_inference_mode_enabled() else x


def _combine(wa: float, a: torch.Tensor, wb: float, b: torch.Tensor) -> torch.Tensor:
    """``wa a + wb b``, skipping zero weights and unit multiplications."""
    terms = [v if w == 1.0 else -v if w == -1.0 else w * v for w, v in ((wa, a), (wb, b)) if w]
    return terms[0] if len(terms) == 1 else terms[0] + terms[1]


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
            the safety filter in the loop, ``safety_filter_slowdown`` (N, 2), the share of motion it took away.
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
            then takes ~20-60 s on CPU, later ones run fused kernels; results agree with eager to float rounding).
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
        self.safety_filter_margin = None if safety_filter_margin is None else float(safety_filter_margin)
        self.safety_filter_weight = float(safety_filter_weight)
        self._pairs = speed_pairs(DEFAULT_LEVELS)
        self.close_start_share, self.close_start_clearance = float(close_start_share), float(close_start_clearance)
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if dtype not in (torch.float32, torch.float64):
            raise ValueError(f"dtype must be torch.float32 or torch.float64, got {dtype!r}")
        if collision_backend not in COLLISION_BACKENDS:
            raise ValueError(f"collision_backend must be one of {list(COLLISION_BACKENDS)}, got {collision_backend!r}")
        self.num_envs, self.device, self.dtype = num_envs, torch.device(device), dtype
        self.collision_backend = collision_backend
        self.max_steps = self.config.max_steps
        self._setup_constants()
        self._generator = torch.Generator(device=self.device)
        self.reset(seed)
        use_compile = compile and collision_backend == "torch"
        self._transition_fn = torch.compile(self._transition, dynamic=False) if use_compile else self._transition
        self._observe_fn = torch.compile(self.observe, dynamic=False) if use_compile else self.observe
        self._task_fn = torch.compile(self._task_actions, dynamic=False) if use_compile else self._task_actions

    # ------------------------------------------------------------------ setup
    def _setup_constants(self) -> None:
        c, kw = self.config, {"dtype": self.dtype, "device": self.device}
        self.base_poses = c.resolved_base_poses()
        self.fk = TorchDualArmFK(self.base_poses, self.dtype, self.device)
        self.rewards = RewardTerms(c.rewards)
        self._lo, self._hi = (torch.as_tensor(v, **kw)[:, None, None] for v in (JOINT_LOWER, JOINT_UPPER))  # (7, 1, 1)
        self._mid, self._half = 0.5 * (self._hi + self._lo), 0.5 * (self._hi - self._lo)
        self._scale = c.max_joint_speed * c.dt
        self._joint_mode = "delta" if c.action_mode == "task" else c.action_mode
        """How the joint update reads the (task-space actions' equivalent) joint actions: ``delta`` or ``absolute``."""
        self._task_mode = c.action_mode == "task"
        radii = torch.as_tensor(c.link_radii, **kw)
        self._inter_radii = (radii[:, None] + radii[None, :])[..., None]  # (3, 3, 1)
        (i, j), = SELF_PAIRS
        self._self_radii = radii[i] + radii[j]
        self._checker = CoalCollisionChecker(c.link_radii) if self.collision_backend == "coal" else None
        matrix, offset = observation_map(self.base_poses)
        self._obs_matrix = torch.as_tensor(matrix.reshape(2 * AFFINE_OBS_DIM, -1), **kw)  # (68, 37)
        self._obs_offset = torch.as_tensor(offset.reshape(-1, 1), **kw)  # (68, 1)
        self._rows = torch.arange(self.num_envs, device=self.device)
        self._times = torch.arange(c.max_steps + 1, **kw) * c.dt
        n, self._num_targets = self.num_envs, 1 if c.task in STATIC_TASKS else c.max_steps + 1
        self._mid_plane = tuple(torch.as_tensor(v, **kw) for v in mid_plane(self.base_poses))
        # internal layouts put the batch last (joint or xyz first): elementwise ops and reductions stay contiguous
        self._q = torch.zeros(NUM_JOINTS, 2, n, **kw)
        self._joint_velocity = torch.zeros(NUM_JOINTS, 2, n, **kw) if c.observe_joint_motion else None
        self.t = torch.zeros(n, dtype=torch.long, device=self.device)
        """Steps taken in the current episode. Shape: (N,)."""
        self._targets = torch.zeros(3, 2, self._num_targets, n, **kw)
        self._ee = torch.zeros(3, 2, n, **kw)
        self.clearance = torch.zeros(n, **kw)
        """Signed inter-arm clearance at the current configurations (m). Shape: (N,)."""
        self._self_d = torch.zeros(2, n, **kw)
        self._sep = torch.zeros(3, n, **kw)  # separation direction, arm 0 -> arm 1
        self._pose = c.target == "pose"
        self._target_rot = torch.zeros(self._num_targets, n, 2, 3, 3, **kw) if self._pose else None
        self._hand_rot = torch.zeros(n, 2, 3, 3, **kw) if self._pose else None
        self._base_rot = torch.as_tensor(self.base_poses[:, :3, :3], **kw)  # (2, 3, 3)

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

    # ------------------------------------------------------------------ geometry
    def geometry(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """End effectors and distances of configurations with the configured backend.

        Args:
            q: Joint angles (rad). Shape: (B, 2, 7).

        Returns:
            ``(ee_pos (B, 2, 3), clearance (B,), self_distance (B, 2))``.
        """
        ee, clearance, self_d, _ = self._geometry(q.permute(2, 1, 0))
        return ee.permute(2, 1, 0), clearance, self_d.T

    def _geometry(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`geometry` joint/xyz first, with the separation direction.

        Args:
            q: Joint angles, joint first. Shape: (7, 2, B).

        Returns:
            ``(ee (3, 2, B), clearance (B,), self distance (2, B), separation direction (3, B))``; the direction is
            the unit vector from arm 0's closest link point to arm 1's (zero where the two link axes meet).
        """
        if self._checker is not None:
            ee, clearance, self_d, separation = self._coal_geometry(q.permute(2, 1, 0))
            return ee.permute(2, 1, 0), clearance, self_d.T, separation.T
        o = self.fk.origins_joint_first(q)
        starts, ends = torch.stack([o[2], o[4], o[6]], 2), torch.stack([o[3], o[5], o[7]], 2)  # (3, arm, link, B)
        # arm-0 link i against arm-1 link j by broadcasting: (3, 3, 1, B) with (3, 1, 3, B) -> (3, 3, 3, B)
        gap = segment_gap_xyz_first(starts[:, 0, :, None], ends[:, 0, :, None], starts[:, 1, None], ends[:, 1, None])
        gap = gap.flatten(1, 2)  # (3, 9, B): arm 0's closest point minus arm 1's
        axis = (gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]).sqrt()  # (9, B)
        clearance, k = (axis - self._inter_radii.flatten(0, 1)).min(0)
        best = torch.gather(gap, 1, k[None, None].expand(3, 1, -1))[:, 0]  # (3, B)
        norm = torch.gather(axis, 0, k[None])
        separation = torch.where(norm > AXIS_CONTACT, -best / norm.clamp_min(AXIS_CONTACT), 0.0)
        (i, j), = SELF_PAIRS
        own = segment_distance_xyz_first(starts[:, :, i], ends[:, :, i], starts[:, :, j], ends[:, :, j])  # (2, B)
        return o[7], clearance, own - self._self_radii, separation

    def _coal_geometry(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        frames = forward_kinematics(q.detach().to("cpu", torch.float64), torch.as_tensor(self.base_poses)).numpy()
        rotations, centres = capsule_poses(frames)  # vectorised over all links: (B, 2, 3, 3, 3), (B, 2, 3, 3)
        out = np.empty((len(q), 6))
        for k in range(len(q)):
            self._checker.set_poses(rotations[k], centres[k])
            clearance, s0, s1, direction = self._checker.clearance_self_and_direction()
            out[k, :3], out[k, 3:] = (clearance, s0, s1), direction
        out_t = torch.as_tensor(out, dtype=self.dtype, device=self.device)
        ee = torch.as_tensor(frames[:, :, -1, :3, 3], dtype=self.dtype, device=self.device)
        return ee, out_t[:, 0], out_t[:, 1:3], out_t[:, 3:]

    # ------------------------------------------------------------------ episodes
    def reset(self, seed: int | None = None) -> torch.Tensor:
        """Samples new episodes for all envs (reseeding first when ``seed`` is given).

        Returns:
            The observations. Shape: (N, 2, 38).
        """
        if seed is not None:
            self._generator.manual_seed(int(seed))
        self.reset_envs(self._rows)
        return self.observations()

    def reset_envs(self, env_ids: torch.Tensor) -> None:
        """Samples new collision-free episodes for the envs ``env_ids`` (shape (k,), long)."""
        if len(env_ids) == 0:
            return
        c = self.config
        if c.task not in STATIC_TASKS:
            target_q, targets = self._sample_free(len(env_ids), self._draw_trajectories)
            self._start(env_ids, target_q[:, 0], targets, target_q)
        else:
            self._reset_static(env_ids, sided=c.task == "cross")

    def _reset_static(self, env_ids: torch.Tensor, sided: bool) -> None:
        """New ``reach`` episodes (``sided``: ``cross`` episodes) for the envs ``env_ids`` (shape (k,), long)."""
        k = len(env_ids)
        if k == 0:
            return
        if sided:
            draw_target, draw_start = (lambda m: self._draw_sided(m, True)), (lambda m: self._draw_sided(m, False))
            bounds = None
        else:
            draw_target = draw_start = lambda m: uniform_configs(self._rand(m, 1, 2, NUM_JOINTS))  # noqa: E731
            bounds = self._clearance_bounds(k, self.close_start_share, self.close_start_clearance)
        target_q, targets = self._sample_free(k, draw_target)
        q0, _ = self._sample_free(k, draw_start, bounds)
        self._start(env_ids, q0[:, 0], targets, target_q)

    def _clearance_bounds(self, k: int, share: float, clearance: float) -> torch.Tensor | None:
        """Largest allowed clearance per new episode (m): ``clearance`` for a ``share`` of them, inf for the ρ0
        rest; None without the curriculum (``share`` 0, and then no random numbers are drawn). Shape: (k,)."""
        if share == 0.0:
            return None
        u = self._rand(k)
        return torch.where(u < share, torch.full_like(u, clearance), torch.full_like(u, math.inf))

    def _rand(self, *shape: int) -> torch.Tensor:
        return torch.rand(shape, generator=self._generator, dtype=self.dtype, device=self.device)

    def _draw_sided(self, m: int, beyond: bool) -> torch.Tensor:
        """Task ``cross``: per arm, uniform configurations with the end effector past the mid-plane (``beyond``) or
        on the own side. Each round draws ``SIDE_BATCH`` candidates per pending row and arm and keeps the first on
        the asked side (about 6 % of arm 1's draws are past the mid-plane, so a round rarely leaves one pending).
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
            ee, clearance, self_d, _ = self._geometry(cand.reshape(-1, 2, NUM_JOINTS).permute(2, 1, 0))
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
        self.set_episodes(ids, torch.as_tensor(q0), torch.as_tensor(target_q))

    def set_episodes(self, env_ids: torch.Tensor, q0: torch.Tensor, target_q: torch.Tensor) -> None:
        """Starts episodes from start configurations and target-generating joint trajectories.

        Args:
            env_ids: The envs to start. Shape: (k,).
            q0: Start joint angles (rad). Shape: (k, 2, 7).
            target_q: Joint angles generating the target of each step. Shape: (k, max_steps + 1, 2, 7).
        """
        k, steps = len(env_ids), self.config.max_steps + 1
        if tuple(q0.shape) != (k, 2, NUM_JOINTS) or tuple(target_q.shape) != (k, steps, 2, NUM_JOINTS):
            raise ValueError(f"need q0 of shape {(k, 2, NUM_JOINTS)} and target_q of shape "
                             f"{(k, steps, 2, NUM_JOINTS)}, got {tuple(q0.shape)} and {tuple(target_q.shape)}")
        self._start_joints(env_ids.to(self.device), q0.to(self.device, self.dtype),
                           target_q.to(self.device, self.dtype)[:, : self._num_targets])

    def _start_joints(self, env_ids: torch.Tensor, q0: torch.Tensor, target_q: torch.Tensor) -> None:
        """:meth:`_start` from the targets' joint angles: ``q0`` (k, 2, 7), ``target_q`` (k, S, 2, 7)."""
        k = len(env_ids)
        ee, _, _, _ = self._geometry(target_q.reshape(-1, 2, NUM_JOINTS).permute(2, 1, 0))
        targets = ee.reshape(3, 2, k, self._num_targets).permute(0, 1, 3, 2)
        self._start(env_ids, q0, targets, target_q)

    def _start(self, env_ids: torch.Tensor, q0: torch.Tensor, targets: torch.Tensor, target_q: torch.Tensor
               ) -> None:
        """Writes new episodes into rows ``env_ids``: ``q0`` (k, 2, 7), ``targets`` (3, 2, S, k), and their
        generating joint angles ``target_q`` (k, S, 2, 7) (the target rotations of ``target: pose``)."""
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
        self._targets[..., env_ids] = targets
        ee, clearance, self_d, sep = self._geometry(q0)
        self._ee[:, :, env_ids], self.clearance[env_ids], self._self_d[:, env_ids] = ee, clearance, self_d
        self._sep[:, env_ids] = sep

    # ------------------------------------------------------------------ transition
    def check_actions(self, actions: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Validates actions and returns them on the env's device and dtype.

        Args:
            actions: Float actions in [-1, 1]. Shape: (N, 2, 7).

        Raises:
            ValueError: naming the bad value and what is allowed; the env is left unchanged.
        """
        if not isinstance(actions, (torch.Tensor, np.ndarray)):
            raise ValueError(f"actions must be a torch.Tensor of shape {(self.num_envs, 2, NUM_JOINTS)}, "
                             f"got {type(actions).__name__}")
        a = torch.as_tensor(actions)
        if tuple(a.shape) != (self.num_envs, 2, NUM_JOINTS):
            raise ValueError(f"actions must have shape {(self.num_envs, 2, NUM_JOINTS)} (envs, arms, joints), "
                             f"got shape {tuple(a.shape)}")
        if not a.is_floating_point():
            raise ValueError(f"actions must be a float tensor (values in [-1, 1]), got dtype {a.dtype}")
        a = a.to(self.device, self.dtype)
        if not bool(torch.isfinite(a).all()):
            env, arm = (int(v) for v in torch.nonzero(~torch.isfinite(a).all(-1))[0])
            raise ValueError(f"actions must be finite (allowed range [-1, 1]); env {env}, arm {arm} got "
                             f"{a[env, arm].tolist()}")
        return a

    def _task_actions(self, q: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The ``delta`` actions of task-space ``actions`` at ``q`` (compiled when asked). Shapes: (N, 2, 7)."""
        matrix = jacobian_map(self.fk.jacobian(q), self._base_rot, self.config)
        return joint_step_of(matrix, actions, self._scale)

    def next_q(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint angles after validated actions, clipped to the limits, and the number of clipped joints.

        Args:
            actions: Validated actions. Shape: (N, 2, 7).

        Returns:
            ``(q, clipped)``, joint first: shapes (7, 2, N) and (2, N).
        """
        a = actions.permute(2, 1, 0).clamp(-1.0, 1.0).contiguous()
        if self._joint_mode == "delta":
            raw = self._q + a * self._scale
        else:
            raw = self._mid + a * self._half
        q = torch.minimum(torch.maximum(raw, self._lo), self._hi)
        return q, (q != raw).sum(0)

    def _transition(self, actions: torch.Tensor) -> tuple:
        """The pure part of a step (compiled when asked): next joints, geometry, errors and rewards.

        Returns:
            ``(q (7, 2, N), t (N,), ee (3, 2, N), clearance (N,), self distance (2, N), separation (3, N),
            pos_error (N, 2), reward (N, 2), weighted terms [(N, 2)], clipped (2, N), hand rotations (N, 2, 3, 3),
            orientation error (N, 2))``; the last two are None with position targets.
        """
        q, clipped = self.next_q(actions)
        t = self.t + 1
        ee, clearance, self_d, sep = self._geometry(q)
        diff = self._target(t) - ee
        pos_error = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt().T  # (N, 2)
        quantities = StepQuantities(pos_error, (q - self._q).permute(2, 1, 0), clearance[:, None].expand(-1, 2),
                                    self.clearance[:, None].expand(-1, 2),
                                    self_d.T, self.config.collision_threshold, q=q.permute(2, 1, 0))
        hand_rot = orient = None
        if self._pose:
            hand_rot = self.fk.hand_rotation(q.permute(2, 1, 0))
            error = rotation_error(self._rotation_target(t), hand_rot)
            orient = (error * error).sum(-1).sqrt()  # (N, 2)
            quantities.orient_error = orient
        reward, terms = self.rewards(quantities)
        return q, t, ee, clearance, self_d, sep, pos_error, reward, terms, clipped, hand_rot, orient

    def filter_actions(self, actions: torch.Tensor, margin: float | torch.Tensor | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The in-the-loop safety filter: actions slowed per arm where they would come closer than D + margin.

        Reads the current state only (nothing is stepped), so it also answers "what would the filter do with these
        actions" (the shield distillation targets of :meth:`trainers.rsl_rl_env.MultiAgentVecEnv.shield`).

        Args:
            actions: Validated actions. Shape: (N, 2, 7).
            margin: Clearance to keep above D (m), a number or one per env (shape (N,)); None: the env's
                ``safety_filter_margin``.

        Returns:
            ``(actions, slowdown, changed)`` of shapes (N, 2, 7), (N, 2), (N,):
            rows the filter left alone (``changed`` False) hold the input actions; the slowdown is ``1 - α``, the
            share of each arm's motion it took away (above 1 where the arm backed off; 0 for a slide that keeps the
            motion's size).
        """
        q_next, _ = self.next_q(actions)
        q, step = self.q, (q_next - self._q).permute(2, 1, 0)
        box = reachable_box(q, self._lo.flatten(), self._hi.flatten(), self._joint_mode, self._scale)
        q_next, alpha, changed = safe_step(q, step, (self.clearance, self._self_d.T),
                                           lambda x: self.geometry(x)[1:], self._pairs, box,
                                           self.config.collision_threshold,
                                           self.safety_filter_margin if margin is None else margin)
        if self._joint_mode == "delta":
            new = (q_next - q) / self._scale
        else:
            new = (q_next - self._mid.flatten()) / self._half.flatten()
        return torch.where(changed[:, None, None], new.clamp(-1.0, 1.0), actions), 1.0 - alpha, changed

    def shield_actions(self, actions: torch.Tensor, margin: float | None = None, fast_margin: float | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`filter_actions` in the env's own action space; nothing is stepped.

        Joint-space actions go to the filter as they are. Task-space actions are mapped to the joint steps they ask
        for (as :meth:`step` does), filtered, and the filter's joint steps mapped back to the task-space actions that
        ask for them (:func:`marl_arms.control.task_space.task_actions`), each arm's scaled down, direction kept, where
        that leaves [-1, 1].

        Args:
            actions: Validated actions. Shape: (N, 2, 7).
            margin: Clearance to keep above D (m); None: the env's ``safety_filter_margin``.
            fast_margin: The clearance to keep at full speed (m): the margin then grows from ``margin`` for an env
                whose arms stand still to ``fast_margin`` for one that asks for full speed on some joint
                (:func:`marl_arms.safety.safe_motion.speed_margin`); None: ``margin`` at every speed.

        Returns:
            ``(actions (N, 2, 7), changed (N,))``: rows the filter left alone hold the input actions.
        """
        if fast_margin is not None:
            if self.config.action_mode == "absolute":
                raise ValueError("fast_margin scales the margin with the speed asked for, and absolute actions are "
                                 "positions: use action_mode 'delta' or 'task', or fast_margin=None")
            margin = speed_margin(actions, self.safety_filter_margin if margin is None else margin, fast_margin)
        if not self._task_mode:
            safe, _, changed = self.filter_actions(actions, margin)
            return safe, changed
        q = self.q
        matrix = jacobian_map(self.fk.jacobian(q), self._base_rot, self.config)
        safe, _, changed = self.filter_actions(joint_step_of(matrix, actions, self._scale), margin)
        back = task_actions(matrix, safe, self._scale)
        back = back / back.abs().amax(-1, keepdim=True).clamp_min(1.0)
        return torch.where(changed[:, None, None], back, actions), changed

    def step(self, actions: torch.Tensor | np.ndarray) -> BatchedStep:
        """Steps all envs; finished ones are reset and report their reset observations (see :class:`BatchedStep`)."""
        actions = self.check_actions(actions)
        if self._task_mode:  # from here on, the equivalent ``delta`` actions
            actions = self._task_fn(self.q, actions)
        slowdown = None
        if self.safety_filter_margin is not None:
            actions, slowdown, _ = self.filter_actions(actions)
        previous_q = self._q
        (self._q, self.t, self._ee, self.clearance, self._self_d, self._sep, pos_error, reward, terms, clipped,
         hand_rot, orient) = self._transition_fn(actions)
        if self._joint_velocity is not None:
            self._joint_velocity = (self._q - previous_q) / self.config.dt
        truncated = self.t >= self.max_steps
        info = {"pos_error": pos_error, "clearance": self.clearance,
                "cost": near_collision(self.clearance, self._self_d.T, self.config.collision_threshold,
                                       self.config.cost_margin),
                "collision": self.clearance < self.config.collision_threshold, "self_distance": self._self_d.T,
                "joints_clipped": clipped.T, "reward_terms": dict(zip(self.rewards.names, terms))}
        if self._pose:
            self._hand_rot, info["orient_error"] = hand_rot, orient
        if slowdown is not None:
            penalty = self.safety_filter_weight * slowdown.mean(1, keepdim=True).expand(-1, 2)
            reward = reward + penalty
            info["reward_terms"]["safety_filter"], info["safety_filter_slowdown"] = penalty, slowdown
        done_ids = torch.nonzero(truncated).flatten()
        if len(done_ids):
            info["final_observation"], info["final_state"] = self._observe_fn()
            info["final_q"], info["final_ee_pos"] = self.q.clone(), self.ee_pos.clone()
            # the reset writes rows in place: keep the step's tensors in ``info`` intact
            self._ee, self.clearance, self._self_d, self._sep = (
                v.clone() for v in (self._ee, self.clearance, self._self_d, self._sep))
            if self._pose:
                self._hand_rot = self._hand_rot.clone()
            self.reset_envs(done_ids)
        obs, info["state"] = self._observe_fn()
        return BatchedStep(obs, reward, torch.zeros_like(truncated), truncated, info)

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
        """The global state with the feature axis first. Shape: (S, N), S = :func:`~marl_arms.envs.simulator.state_dim`:
        37, plus 6 with ``target: pose``, plus 14 with ``observe_joint_motion``."""
        n = self.num_envs
        target = self._target(self.t + 1)
        rows = lambda v: v.permute(1, 0, 2).reshape(-1, n)  # noqa: E731 - (k, 2, N) -> (2k, N), arm-major
        time_left = 1.0 - self.t.to(self.dtype) / self.max_steps
        parts = [rows(self._q), rows(target), rows(self._ee), rows(target - self._ee), self.clearance[None],
                 time_left[None], self._sep]
        if self._pose:  # both arms' rotation errors to the next step's target, arm-major: (6, N)
            parts.append(rotation_error(self._rotation_target(self.t + 1), self._hand_rot).reshape(n, 6).T)
        if self._joint_velocity is not None:  # both arms' joint velocities over the last step, arm-major: (14, N)
            parts.append(rows(self._joint_velocity))
        return torch.cat(parts, 0)

    def state(self) -> torch.Tensor:
        """The global state of each env (the ParallelEnv's layout). Shape: (N, 37)."""
        return self._state_feature_first().T

    def observe(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(observations (N, 2, 38), state (N, 37))`` (the longer layouts of ``target: pose`` and
        ``observe_joint_motion``: see the env card); observations: an affine map of the
        state, the fine error, the near-contact clearance, (pose) the own rotation error and (joint motion) the own,
        then the other arm's joint velocities."""
        s = self._state_feature_first()
        affine = (self._obs_matrix @ s[:STATE_DIM] + self._obs_offset).T.reshape(self.num_envs, 2, AFFINE_OBS_DIM)
        contact = near_contact(affine[..., CLEARANCE_SLOT:CLEARANCE_SLOT + 1], self.config.collision_threshold)
        parts = [affine, fine_error(affine[..., ERROR_SLOT:ERROR_SLOT + 3]), contact]
        if self._pose:  # own rotation error in the own base frame, then magnified
            local = self._to_base(s[STATE_DIM:STATE_DIM + POSE_SLOTS])
            parts += [local, fine_error(local, FINE_ORIENT_RADIUS)]
        if self._joint_velocity is not None:  # own joints' velocities, then the other arm's
            start = joint_motion_slots(self.config)[1]
            velocity = s[start:start + JOINT_MOTION_SLOTS].T.reshape(self.num_envs, 2, NUM_JOINTS)
            parts.append(torch.cat([velocity, velocity.flip(1)], -1))
        return torch.cat(parts, -1), s.T

    def _to_base(self, world: torch.Tensor) -> torch.Tensor:
        """Each arm's world direction (arm-major rows, shape (6, N)) in its own base frame. Shape: (N, 2, 3)."""
        return (self._base_rot.transpose(-1, -2) @ world.T.reshape(self.num_envs, 2, 3, 1))[..., 0]

    def observations(self) -> torch.Tensor:
        """Per-agent observations. Shape: (N, 2, 38)."""
        return self.observe()[0]
