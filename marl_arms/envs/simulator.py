"""The dual-arm simulation of one environment in numpy: state, transition, episode sampling (ρ0).

This is the physics part behind :class:`marl_arms.envs.parallel_env.DualArmParallelEnv`, kept free of the PettingZoo
API. An episode is fully described by an :class:`Episode`: the start configuration and the joint configuration that
generates the target at every step (constant for ``reach``), so the batched env can be started from the same one.
The observation and state layouts are :mod:`marl_arms.envs.layout_spec`'s (its names stay importable from here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import torch

from marl_arms.config import STATIC_TASKS, EnvConfig
from marl_arms.control.task_space import TaskSpaceMap
from marl_arms.envs.fast_rewards import CompiledRewardTerms
from marl_arms.envs.layout_spec import (  # noqa: F401 - the slots this module does not use: re-exported
    AFFINE_OBS_DIM,
    CLEARANCE_SLOT,
    ERROR_SLOT,
    FINE_ERROR_RADIUS,
    FINE_ORIENT_RADIUS,
    JOINT_MOTION_SLOTS,
    NEAR_CONTACT_SCALE,
    OBS_DIM,
    OBSERVATION_INDEX,
    OBSTACLE_OBS_SLOTS,
    POSE_SLOTS,
    POSITION_SLOTS,
    SEPARATION_SLOT,
    STATE_CLEARANCE,
    STATE_DIM,
    STATE_ERRORS,
    STATE_HANDS,
    STATE_JOINTS,
    STATE_SEPARATION,
    STATE_TARGETS,
    STATE_TIME_LEFT,
    VECTOR_SLOTS,
    fine_error,
    joint_motion_slots,
    near_contact,
    observation_dim,
    observation_map,
    obstacle_slots,
    state_dim,
)
from marl_arms.envs.obstacle_episode import ObstaclePath, ObstaclePaths
from marl_arms.envs.obstacle_scenarios import sample_episode_obstacles
from marl_arms.envs.rewards import RewardTerms, StepQuantities
from marl_arms.envs.tasks import (
    mid_plane,
    on_side,
    past_mid_plane,
    trajectory_from_uniform,
    trajectory_q,
    uniform_configs,
)
from marl_arms.robot.collision import CoalCollisionChecker
from marl_arms.robot.drives import PinocchioDrives
from marl_arms.robot.dynamics import DualArmDynamics, step_torques
from marl_arms.robot.fast_fk import DualArmFK
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS, euler_zyx, forward_kinematics
from marl_arms.robot.obstacle_distance import CoalObstacleChecker
from marl_arms.robot.orientation import rotation_error
from marl_arms.robot.torch_fk import TorchDualArmFK

SIDE_BATCH = 64
"""Configurations one round of the per-arm side sampling of the ``cross`` task draws."""


@numba.njit(cache=True)
def _advance(q, action, delta_mode, scale, mid, half_range, lo, hi, out_q, out_dq, out_clipped):  # pragma: no cover
    """Compiled :meth:`DualArmSim.next_q`: writes the new q, Δq and per-arm clip counts."""
    for arm in range(q.shape[0]):
        count = 0
        for j in range(q.shape[1]):
            a = min(max(action[arm, j], -1.0), 1.0)
            raw = q[arm, j] + a * scale if delta_mode else mid[j] + a * half_range[j]
            new = min(max(raw, lo[j]), hi[j])
            count += new != raw
            out_q[arm, j] = new
            out_dq[arm, j] = new - q[arm, j]
        out_clipped[arm] = count


@numba.njit(cache=True)
def _views(q, frames, target, target_next, clearance, time_left, separation, ee, pos_error, state):  # pragma: no cover
    """Compiled end effectors, position errors (to ``target``) and the global state (with ``target_next``)."""
    for arm in range(2):
        acc = 0.0
        for k in range(3):
            ee[arm, k] = frames[arm, 7, k, 3]
            diff = target[arm, k] - ee[arm, k]
            acc += diff * diff
            state[STATE_TARGETS + 3 * arm + k] = target_next[arm, k]
            state[STATE_HANDS + 3 * arm + k] = ee[arm, k]
            state[STATE_ERRORS + 3 * arm + k] = target_next[arm, k] - ee[arm, k]
        pos_error[arm] = np.sqrt(acc)
        for j in range(7):
            state[STATE_JOINTS + 7 * arm + j] = q[arm, j]
    state[STATE_CLEARANCE] = clearance
    state[STATE_TIME_LEFT] = time_left
    for k in range(3):
        state[STATE_SEPARATION + k] = separation[k]


@numba.njit(cache=True)
def _observe(matrix, offset, state, error_slot, radius, clearance_slot, threshold, contact_scale,
             out):  # pragma: no cover - compiled
    """Compiled :meth:`DualArmSim.observations`: the affine map, :func:`fine_error` and :func:`near_contact`,
    into ``out`` (2, 38)."""
    for i in range(2):
        for r in range(matrix.shape[1]):
            acc = offset[i, r]
            for c in range(matrix.shape[2]):
                acc += matrix[i, r, c] * state[c]
            out[i, r] = acc
        e0, e1, e2 = out[i, error_slot], out[i, error_slot + 1], out[i, error_slot + 2]
        scale = max(math.sqrt(e0 * e0 + e1 * e1 + e2 * e2), radius)
        base = matrix.shape[1]
        out[i, base], out[i, base + 1], out[i, base + 2] = e0 / scale, e1 / scale, e2 / scale
        out[i, base + 3] = min(max((out[i, clearance_slot] - threshold) / contact_scale, -1.0), 1.0)


@numba.njit(cache=True)
def _obstacle_views(base_rot, base_pos, starts, ends, radii, velocities, clearance, vector, state,
                    obs):  # pragma: no cover - compiled
    """Compiled :func:`marl_arms.envs.obstacle_views.obstacle_state` into ``state`` (10 n + 2,) and
    :func:`~marl_arms.envs.obstacle_views.obstacle_observations` into ``obs`` (2, 14 n), for one env."""
    n = radii.shape[0]
    for k in range(n):
        for c in range(3):
            state[10 * k + c] = starts[k, c]
            state[10 * k + 3 + c] = ends[k, c]
            state[10 * k + 7 + c] = velocities[k, c]
        state[10 * k + 6] = radii[k]
    for arm in range(2):
        state[10 * n + arm] = clearance[arm].min()
        order = np.argsort(clearance[arm], kind="mergesort")
        for rank in range(n):
            k, base = order[rank], 14 * rank
            for j in range(3):  # R_iᵀ (p - t_i) and R_iᵀ v: column j of R_i
                ps = pe = pv = pw = 0.0
                for r in range(3):
                    rot = base_rot[arm, r, j]
                    ps += rot * (starts[k, r] - base_pos[arm, r])
                    pe += rot * (ends[k, r] - base_pos[arm, r])
                    pv += rot * velocities[k, r]
                    pw += rot * vector[arm, k, r]
                obs[arm, base + j], obs[arm, base + 3 + j] = ps, pe
                obs[arm, base + 7 + j], obs[arm, base + 10 + j] = pv, pw
            obs[arm, base + 6], obs[arm, base + 13] = radii[k], clearance[arm, k]


def check_clear_of_bases(path: ObstaclePath, shoulders: np.ndarray, link_radius: float) -> None:
    """Raises ``ValueError`` naming the slot, the step and the values where an obstacle has a bad radius or overlaps
    an arm's base (its shoulder, where every configuration's upper arm starts).

    Args:
        path: An episode's obstacles.
        shoulders: Each arm's base origin (world). Shape: (2, 3).
        link_radius: The upper arm's capsule radius (m).
    """
    radii = np.asarray(path.radii, dtype=np.float64)
    bad = ~np.isfinite(radii) | (radii <= 0)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"obstacle slot {k} ({path.kinds[k]}) needs a finite radius > 0 m, got {float(radii[k])!r}")
    for name in ("starts", "ends"):
        if not np.isfinite(getattr(path, name)).all():
            raise ValueError(f"obstacle {name} must be finite, got a NaN or inf entry")
    a, b = path.starts[:, None], path.ends[:, None]  # (T + 1, 1, n, 3)
    p = shoulders[None, :, None]  # (1, 2, 1, 3)
    d = b - a
    t = np.clip(((p - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0.0, 1.0)
    gap = np.linalg.norm(a + t[..., None] * d - p, axis=-1) - radii - link_radius  # (T + 1, 2, n)
    if (gap < 0).any():
        step, arm, k = (int(i) for i in np.argwhere(gap < 0)[0])
        raise ValueError(f"obstacle slot {k} ({path.kinds[k]}, radius {radii[k]:.3f} m) overlaps arm_{arm}'s base "
                         f"at step {step}: {gap[step, arm, k]:.3f} m from its shoulder; obstacles must leave the "
                         f"bases free")


@dataclass
class Episode:
    """Initial state and targets of one episode.

    Attributes:
        q0: Start joint angles of both arms (rad). Shape: (2, 7).
        target_q: Joint angles generating the target of each step ``t = 0..max_steps``; the target to reach at step
            ``t`` is ``FK(target_q[t])``. Shape: (max_steps + 1, 2, 7).
        obstacles: The obstacles of each step (with ``obstacles`` configured).
    """

    q0: np.ndarray
    target_q: np.ndarray
    obstacles: ObstaclePath | None = None
    """The episode's obstacles at every step (an env with ``obstacles`` configured; None without)."""


@dataclass
class StepResult:
    """Quantities of one transition (numpy, per arm on the leading axis of size 2)."""

    reward: np.ndarray
    terms: np.ndarray
    """Weighted value of each reward term. Shape: (num_terms, 2)."""
    pos_error: np.ndarray
    clearance: float
    self_distance: np.ndarray
    clipped: np.ndarray


class DualArmSim:
    """Two 7-DOF arms, their targets and the coal distance model.

    Args:
        config: A validated environment config.
    """

    def __init__(self, config: EnvConfig) -> None:
        self.config = config
        self.base_poses = config.resolved_base_poses()
        self.fk = DualArmFK(self.base_poses)
        self.checker = CoalCollisionChecker(config.link_radii)
        self.q = np.zeros((2, NUM_JOINTS))
        self.step_velocity = np.zeros((2, NUM_JOINTS))
        """Joint velocities over the last step, ``(q_t - q_{t-1}) / dt`` (rad/s; 0 after a reset). Shape: (2, 7)."""
        self.joint_velocity = self.step_velocity
        """The observed joint velocities (rad/s): :attr:`step_velocity`, or with ``dynamics: torque`` the drives'
        velocities at the end of the step. Shape: (2, 7)."""
        self.t = 0
        self.episode: Episode | None = None
        self.target_pos = np.zeros((config.max_steps + 1, 2, 3))
        self.ee_pos = np.zeros((2, 3))
        self.pos_error = np.zeros(2)
        self.clearance = 0.0
        self.separation = np.zeros(3)
        """Unit vector from arm 0's closest link point to arm 1's (world). Shape: (3,)."""
        self.self_distance = np.zeros(2)
        self.rewards = RewardTerms(config.rewards)
        torque_mode = config.dynamics == "torque"
        self.dynamics = DualArmDynamics(self.base_poses) \
            if config.dynamics_infos or self.rewards.needs_torques or torque_mode else None
        """Pinocchio's model of both arms, when ``dynamics_infos``, a torque reward term or ``dynamics: torque``
        asks."""
        self.drives = PinocchioDrives(self.dynamics, config.dt, config.drive_substeps, config.drive_frequency_hz,
                                      config.drive_damping_ratio, config.max_joint_speed) if torque_mode else None
        """With ``dynamics: torque``, the drives that move the arms to :meth:`next_q`'s targets."""
        self.torque = np.zeros((2, NUM_JOINTS))
        """The drive torques that gave the last step (N m; zeros after a reset or without :attr:`dynamics`).
        Shape: (2, 7)."""
        self._compiled_rewards = CompiledRewardTerms(self.rewards) if CompiledRewardTerms.supports(self.rewards) \
            else None
        self._clearance2 = np.zeros(2)
        self._delta = config.action_mode in ("delta", "task")
        self._task_space = TaskSpaceMap(config, torch.as_tensor(self.base_poses)) if config.action_mode == "task" \
            else None
        self._scale = config.max_joint_speed * config.dt
        self._half_range = 0.5 * (JOINT_UPPER - JOINT_LOWER)
        self._mid = 0.5 * (JOINT_UPPER + JOINT_LOWER)
        self._obs_matrix, self._obs_offset = observation_map(self.base_poses)
        self._pose = config.target == "pose"
        self.target_rot = np.zeros((config.max_steps + 1, 2, 3, 3))
        self.orient_error = np.zeros(2)
        """Geodesic angle of each hand to its target rotation (rad; zeros with position targets). Shape: (2,)."""
        self._mid_plane = mid_plane(self.base_poses)
        self._init_obstacles()
        self._state_dim, self._obs_dim = state_dim(config), observation_dim(config)
        self._obstacle_slots = obstacle_slots(config)

    def _init_obstacles(self) -> None:
        """The obstacle scenario, coal's link-obstacle checker and the per-step obstacle quantities."""
        self.scenario = self.config.scenario()
        self.obstacles: ObstaclePath | None = None
        """The current episode's obstacles at every step (None without obstacles)."""
        self.obstacle_clearance = np.full(2, np.inf)
        """Each arm's clearance to the obstacles (m; +inf without obstacles). Shape: (2,)."""
        if self.scenario is None:
            return
        self.obstacle_checker = CoalObstacleChecker(self.config.link_radii)
        self._sampling_fk = TorchDualArmFK(self.base_poses, torch.float64, "cpu")
        self._obstacle_clearance, self._obstacle_vector = np.zeros((2, 0)), np.zeros((2, 0, 3))
        rotations = self.base_poses[:, :3, :3]
        self._base_rot, self._base_pos = rotations.copy(), self.base_poses[:, :3, 3].copy()

    # ------------------------------------------------------------------ distances
    def geometry(self, q: np.ndarray) -> tuple[float, float, float]:
        """Moves the arms to ``q`` (shape (2, 7)) and returns ``(clearance, self distance arm 0, arm 1)`` (m)."""
        self._place(q)
        return self.checker.clearance_and_self()

    def _place(self, q: np.ndarray) -> None:
        """Moves the kinematics and the coal capsules to ``q`` (shape (2, 7))."""
        self.fk.update(q)
        self.checker.set_poses(self.fk.rotations, self.fk.centres)

    def _measure(self, q: np.ndarray) -> None:
        """Moves the arms to ``q`` (shape (2, 7)) and stores the clearance, self distances and separation direction,
        and with obstacles (at step :attr:`t`) each arm's obstacle clearance and nearest points."""
        self._place(q)
        self.clearance, s0, s1, self.separation = self.checker.clearance_self_and_direction()
        self.self_distance = np.array([s0, s1])
        if self.obstacles is not None:
            self._measure_obstacles()

    def _measure_obstacles(self) -> None:
        """coal's contacts of the links (placed) with the obstacles at step :attr:`t`."""
        if self.obstacles.moving.any():
            self.obstacle_checker.move_obstacles(self.obstacles.centres(self.t))
        self.obstacle_checker.set_link_poses(self.fk.rotations, self.fk.centres)
        self._obstacle_clearance, self._obstacle_vector = self.obstacle_checker.slot_contacts()
        self.obstacle_clearance = self._obstacle_clearance.min(-1)

    def configuration_is_free(self, q: np.ndarray) -> bool:
        """True when ``q`` (shape (2, 7)) has clearance and both self distances >= D."""
        d = self.config.collision_threshold
        clearance, s0, s1 = self.geometry(q)
        return clearance >= d and s0 >= d and s1 >= d

    # ------------------------------------------------------------------ episodes
    def _sample_free(self, rng: np.random.Generator, draw) -> np.ndarray:
        for _ in range(self.config.max_sampling_tries):
            candidate = draw()
            if all(self.configuration_is_free(q) for q in candidate.reshape(-1, 2, NUM_JOINTS)):
                return candidate
        raise RuntimeError(
            f"no collision-free sample in max_sampling_tries={self.config.max_sampling_tries} tries; "
            "the layout, link_radii or collision_threshold leave too little free space"
        )

    def _draw_sided(self, rng: np.random.Generator, beyond: bool) -> np.ndarray:
        """Per arm, a uniform configuration whose end effector is past the mid-plane (``beyond``) or on the own side
        (task ``cross``, see :mod:`marl_arms.envs.tasks`). Shape: (2, 7)."""
        out, need = np.empty((2, NUM_JOINTS)), np.ones(2, dtype=bool)
        for _ in range(self.config.max_sampling_tries):
            q = uniform_configs(rng.random((SIDE_BATCH, 2, NUM_JOINTS)))
            past = past_mid_plane(forward_kinematics(q, self.base_poses)[..., -1, :3, 3], *self._mid_plane)
            ok = on_side(past, self.config.cross_margin, beyond) & need
            for arm in np.flatnonzero(ok.any(0)):
                out[arm] = q[np.argmax(ok[:, arm]), arm]
            need &= ~ok.any(0)
            if not need.any():
                return out
        raise RuntimeError(f"no configuration of arm(s) {np.flatnonzero(need).tolist()} with the end effector "
                           f"{'past' if beyond else 'on the own side of'} the mid-plane by cross_margin="
                           f"{self.config.cross_margin} m in max_sampling_tries={self.config.max_sampling_tries} "
                           f"rounds")

    def sample_episode(self, rng: np.random.Generator) -> Episode:
        """Draws a collision-free episode for the configured task."""
        c = self.config
        if c.task in STATIC_TASKS:
            if c.task == "reach":
                draw_target = draw_start = lambda: uniform_configs(rng.random((2, NUM_JOINTS)))  # noqa: E731
            else:
                draw_target, draw_start = (lambda: self._draw_sided(rng, True)), (lambda: self._draw_sided(rng, False))
            target = self._sample_free(rng, draw_target)
            q0 = self._sample_free(rng, draw_start)
            target_q = np.repeat(target[None], c.max_steps + 1, axis=0)
            return Episode(q0, target_q, self._sample_obstacles(rng, q0, target))
        times = np.arange(c.max_steps + 1) * c.dt
        peak = c.track_speed_fraction * c.max_joint_speed

        def draw() -> np.ndarray:
            params = trajectory_from_uniform(rng.random((4, 2, NUM_JOINTS)), c.track_max_amplitude, peak)
            return trajectory_q(params, times)

        target_q = self._sample_free(rng, draw)
        return Episode(target_q[0].copy(), target_q)

    def _sample_obstacles(self, rng: np.random.Generator, q0: np.ndarray, target: np.ndarray) -> ObstaclePath | None:
        """The scenario's obstacles for an episode from ``q0`` to ``target`` (both (2, 7)), drawn by
        :func:`~marl_arms.envs.obstacle_scenarios.sample_episode_obstacles` from a torch generator seeded by ``rng``."""
        if self.scenario is None:
            return None
        c = self.config
        generator = torch.Generator().manual_seed(int(rng.integers(2**62)))
        q0, target = torch.as_tensor(q0)[None], torch.as_tensor(target)[None]
        with torch.inference_mode():  # a thousand small ops at batch 1: dispatch overhead is their cost
            drawn = sample_episode_obstacles(generator, self.scenario, self._sampling_fk, c.link_radii,
                                             c.collision_threshold, q0, target, c.max_steps * c.dt,
                                             c.max_joint_speed, c.max_steps)
        return ObstaclePaths.from_scenario(drawn, c.max_steps, c.dt).episode(0)

    def check_episode_obstacles(self, episode: Episode) -> None:
        """Raises ``ValueError`` when ``episode``'s obstacles do not fit the config (missing, unexpected, other slot
        kinds or length)."""
        if self.scenario is None:
            if episode.obstacles is not None:
                raise ValueError("episode has obstacles but the env has none configured (env.obstacles is null)")
            return
        kinds = self.scenario.static_kinds + self.scenario.moving_kinds
        path = episode.obstacles
        if path is None:
            raise ValueError(f"the env draws obstacles {list(kinds)}: the episode needs its obstacles "
                             f"(Episode.obstacles), got None")
        if tuple(path.kinds) != kinds or path.num_steps != self.config.max_steps + 1:
            raise ValueError(f"episode obstacles must have the slot kinds {list(kinds)} over "
                             f"{self.config.max_steps + 1} steps, got {list(path.kinds)} over {path.num_steps}")
        check_clear_of_bases(path, self.base_poses[:, :3, 3], self.config.link_radii[0])

    def reset(self, episode: Episode) -> None:
        """Starts ``episode``."""
        self.check_episode_obstacles(episode)
        self.episode = episode
        self.obstacles = episode.obstacles
        if self.obstacles is not None:
            self.obstacle_checker.set_obstacles(self.obstacles.at(0))
        self.t = 0
        self.q = np.array(episode.q0, dtype=np.float64)
        self.step_velocity = self.joint_velocity = np.zeros((2, NUM_JOINTS))
        self.torque = np.zeros((2, NUM_JOINTS))
        unique = episode.target_q[:1] if self.config.task in STATIC_TASKS else episode.target_q
        tips = forward_kinematics(unique, self.base_poses)[..., -1, :, :]
        tips = np.broadcast_to(tips, (len(episode.target_q), *tips.shape[1:]))
        self.target_pos = tips[..., :3, 3]
        self.target_euler = euler_zyx(tips[..., :3, :3])
        self.target_rot = tips[..., :3, :3]
        self._measure(self.q)
        self._refresh()

    # ------------------------------------------------------------------ transition
    def next_q(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The transition's joint update (with ``dynamics: torque``, the drives' targets).

        ``a`` is clipped to [-1, 1]; ``delta``: ``q + a · max_joint_speed · dt``, ``absolute``:
        ``mid + a · half_range``, ``task``: the ``delta`` action of :mod:`marl_arms.control.task_space`; then clipped to
        the joint limits.

        Args:
            action: Actions of both arms. Shape: (2, 7).

        Returns:
            ``(new q, Δq, number of joints clipped per arm)``, shapes (2, 7), (2, 7), (2,).
        """
        q, dq, clipped = np.empty((2, NUM_JOINTS)), np.empty((2, NUM_JOINTS)), np.empty(2, dtype=np.int64)
        if self._task_space is not None:
            action = self._task_space.joint_actions(torch.as_tensor(self.q), torch.as_tensor(action)).numpy()
        _advance(self.q, action, self._delta, self._scale, self._mid, self._half_range, JOINT_LOWER, JOINT_UPPER,
                 q, dq, clipped)
        return q, dq, clipped

    def step(self, action: np.ndarray) -> StepResult:
        """Applies ``action`` (shape (2, 7)) and returns the transition's quantities."""
        q, dq, clipped = self.next_q(action)
        previous_q, previous_velocity = self.q, self.step_velocity
        if self.drives is not None:
            q, drive_velocity, _ = self.drives.step(self.q, self.joint_velocity, q)
            dq = q - self.q
        self.q, self.step_velocity = q, dq / self.config.dt
        self.joint_velocity = self.step_velocity if self.drives is None else drive_velocity
        if self.config.dynamics_infos or self.rewards.needs_torques:
            self.torque = step_torques(self.dynamics, previous_q, previous_velocity, self.step_velocity,
                                       self.config.dt)
        self.t += 1
        prev_clearance = self.clearance
        self._measure(q)
        pos_error = self._refresh()
        reward, terms = self._rewards(pos_error, dq, prev_clearance, self.orient_error)
        return StepResult(reward, terms, pos_error, self.clearance, self.self_distance, clipped)

    def _rewards(self, pos_error: np.ndarray, dq: np.ndarray, prev_clearance: float, orient_error: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """The configured reward terms (compiled when every term has a compiled twin)."""
        d = self.config.collision_threshold
        if self._compiled_rewards is not None:
            return self._compiled_rewards(pos_error, dq, self.clearance, prev_clearance, self.self_distance, d,
                                          orient_error, self.q, self.obstacle_clearance)
        self._clearance2.fill(self.clearance)
        quantities = StepQuantities(pos_error, dq, self._clearance2, np.full(2, prev_clearance), self.self_distance, d,
                                    orient_error, self.q, self.step_velocity,
                                    self.torque if self.dynamics is not None else None, self.config.dt,
                                    self.obstacle_clearance if self.obstacles is not None else None)
        reward, terms = self.rewards(quantities)
        return reward, np.array(terms).reshape(len(terms), 2)

    def _refresh(self) -> np.ndarray:
        """Recomputes end effectors, the global state and the errors to this step's target (returned, (2,))."""
        self.ee_pos, self.pos_error = np.empty((2, 3)), np.empty(2)
        self._state = np.empty(self._state_dim)
        _views(self.q, self.fk.frames, self.target_pos[self.t], self.current_target(), self.clearance,
               1.0 - self.t / self.config.max_steps, self.separation, self.ee_pos, self.pos_error, self._state)
        if self._pose:
            hand = self.fk.frames[:, NUM_JOINTS, :3, :3]
            now = rotation_error(self.target_rot[self.t], hand)
            self.orient_error = np.sqrt((now * now).sum(-1))
            upcoming = now if self.config.task in STATIC_TASKS else rotation_error(
                self.target_rot[min(self.t + 1, self.config.max_steps)], hand)
            self._state[STATE_DIM:STATE_DIM + POSE_SLOTS] = upcoming.reshape(-1)
        if self.config.observe_joint_motion:
            start = joint_motion_slots(self.config)[1]
            self._state[start:start + JOINT_MOTION_SLOTS] = self.joint_velocity.reshape(-1)
        if self.obstacles is not None:
            p, t = self.obstacles, self.t
            self._obstacle_obs = np.empty((2, OBSTACLE_OBS_SLOTS * len(p.kinds)))
            _obstacle_views(self._base_rot, self._base_pos, p.starts[t], p.ends[t], p.radii, p.velocities[t],
                            self._obstacle_clearance, self._obstacle_vector, self._state[self._obstacle_slots[1]:],
                            self._obstacle_obs)
        return self.pos_error

    # ------------------------------------------------------------------ views
    def current_target(self) -> np.ndarray:
        """The target l_{t+1} the arms must reach at the next step (world, m). Shape: (2, 3)."""
        return self.target_pos[min(self.t + 1, self.config.max_steps)]

    def observations(self) -> np.ndarray:
        """Per-agent observations (see the env card): an affine map of :meth:`state`, the fine error and the
        near-contact clearance.

        Returns:
            Shape: (2, 38), plus the rotation errors (6) with ``target: pose``, plus the joint velocities (14) with
            ``observe_joint_motion``.
        """
        out = np.empty((2, self._obs_dim))
        _observe(self._obs_matrix, self._obs_offset, self._state, ERROR_SLOT, FINE_ERROR_RADIUS, CLEARANCE_SLOT,
                 self.config.collision_threshold, NEAR_CONTACT_SCALE, out)
        if self._pose:
            local = self._to_base(self._state[STATE_DIM:STATE_DIM + POSE_SLOTS])
            out[:, OBS_DIM:OBS_DIM + 3] = local
            out[:, OBS_DIM + 3:OBS_DIM + POSE_SLOTS] = fine_error(local, FINE_ORIENT_RADIUS)
        if self.config.observe_joint_motion:  # own joints' velocities, then the other arm's
            obs_start, state_start = joint_motion_slots(self.config)
            velocity = self._state[state_start:state_start + JOINT_MOTION_SLOTS].reshape(2, NUM_JOINTS)
            out[:, obs_start:obs_start + JOINT_MOTION_SLOTS] = np.concatenate([velocity, velocity[::-1]], 1)
        if self.obstacles is not None:
            out[:, self._obstacle_slots[0]:] = self._obstacle_obs
        return out

    def _to_base(self, world: np.ndarray) -> np.ndarray:
        """Each arm's world direction (flat, arm-major: shape (6,)) in its own base frame. Shape: (2, 3)."""
        return np.einsum("aji,aj->ai", self.base_poses[:, :3, :3], world.reshape(2, 3))

    def state(self) -> np.ndarray:
        """The global state for a centralised critic (see the env card). Shape: (:func:`state_dim`,)."""
        return self._state.copy()
