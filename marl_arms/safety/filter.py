"""A safety filter for any controller: it never steps the arms into a collision.

Each step the filter takes the controller's actions for both arms and turns them into the joint motion
``Δq = q_next - q`` they ask for. It then tries, in order: the motion as asked; the motion slid along the distance
limits (the part that closes in removed); versions ``q + (α_0 Δq_0, α_1 Δq_1)`` with each ``α`` from ``levels``, one
arm or both slowed; one arm backing off so that the other can pass; and last both standing still. It keeps the first
candidate whose inter-arm clearance and both self distances stay at least ``D + margin``. Where the arms are already
closer than that, it keeps the first candidate that does not bring them closer. Standing still always qualifies, so
an episode that starts collision-free never goes below D. The choice is :func:`marl_arms.safety.safe_motion.safe_step`,
which the batched env also uses for shielded training. The filter's distances are the torch capsule kernels of
:class:`marl_arms.robot.geometry.DualArmGeometry` (the batched env's), equal to coal's far inside the margin
(``tests/robot/test_geometry.py``).

With obstacles (``config.obstacles``), the filter reads each env's obstacles from the global state
(:func:`marl_arms.envs.layout_spec.obstacles_from_state`, world frame), grows every moving one by what it can move in
one step (``max_speed · dt``, :func:`marl_arms.safety.obstacle_margin.inflate_moving`: the agents do not know its
motion, only that it is at most that fast), sweeps it ``lookahead_s`` ahead along its velocity now (a pass keeps it,
so the arms start to give way a second before it arrives) and keeps every arm ``D + margin`` from them as well, with
the exact capsule distances of :mod:`marl_arms.robot.obstacle_distance`. Against a moving obstacle standing still
need not be safe: where no candidate keeps every limit, the filter takes the one farthest from the obstacles that
keeps the arms apart (see :func:`marl_arms.safety.safe_motion.safe_step`). A state whose moving obstacle is faster
than the covered speed is refused (``ValueError``).

This is a shield in its simplest form: a verified layer between a learned policy and the robot. The evaluation
reports how often it stepped in (``safety_filter_interventions``: the share of env-steps it changed). It does not
make the policy better: where no candidate gets past the other arm, the arms stop there, and the error stays.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.controllers import actions_towards
from marl_arms.control.task_space import TaskSpaceMap, task_actions
from marl_arms.evaluation.episodes import Controller, evaluate
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS
from marl_arms.robot.obstacles import ObstacleBatch
from marl_arms.safety.braking_filter import BrakingFilter
from marl_arms.safety.obstacle_margin import (
    DEFAULT_LOOKAHEAD_S,
    ObstacleClearance,
    check_lookahead,
    check_obstacle_speed,
    inflate_moving,
    state_obstacles,
    swept_kinds,
)
from marl_arms.safety.safe_motion import (
    DEFAULT_LEVELS,
    DEFAULT_MARGIN,
    check_kinematic,
    check_safety_filter,
    reachable_box,
    safe_step,
    speed_pairs,
)


class SafetyFilter:
    """Slows the arms' motion where it would bring them closer than ``D + margin`` (see the module docstring).

    Args:
        config: The env the actions are for (action mode, speed, layout, radii, D).
        margin: Clearance kept above D where the arms are not already closer (m).
        levels: Speed factors per arm in [-1, 1]; must include 1 (no change) and 0 (stand still); negative ones back
            an arm off (see :func:`marl_arms.safety.safe_motion.speed_pairs`).
        obstacle_speed: The moving obstacles' speed the filter covers (m/s): each grows by ``obstacle_speed · dt``
            per step. None: the scenario's ``max_speed``; below it, ``ValueError``.
        lookahead_s: How far ahead each moving obstacle is swept along its velocity now (s;
            :func:`~marl_arms.safety.obstacle_margin.inflate_moving`); 0 keeps only the one-step bound.
    """

    def __init__(self, config: EnvConfig, margin: float = DEFAULT_MARGIN,
                 levels: tuple[float, ...] = DEFAULT_LEVELS, obstacle_speed: float | None = None,
                 lookahead_s: float = DEFAULT_LOOKAHEAD_S) -> None:
        check_safety_filter(margin, tuple(levels))
        check_kinematic(config)
        check_lookahead(lookahead_s)
        self.config, self.margin, self.lookahead_s = config, float(margin), float(lookahead_s)
        scenario = config.scenario()
        self._obstacle_kinds = () if scenario is None else scenario.static_kinds + scenario.moving_kinds
        self._moving = torch.tensor([False] * len(self._obstacle_kinds))
        self.obstacle_speed = None
        """The moving obstacles' speed covered (m/s); None without obstacles."""
        if scenario is not None:
            self._moving[len(scenario.static_kinds):] = True
            self.obstacle_speed = _covered_speed(scenario.max_speed, obstacle_speed, bool(scenario.moving_kinds))
        self._filter_kinds = swept_kinds(self._obstacle_kinds, self._moving, self.lookahead_s)
        self._geometry = DualArmGeometry.from_config(config, torch.float64)
        self._pairs = speed_pairs(levels)  # (C, 2): (1, 1) first, (0, 0) last
        self._lo, self._hi = np.asarray(JOINT_LOWER), np.asarray(JOINT_UPPER)
        self._mid, self._half = 0.5 * (self._hi + self._lo), 0.5 * (self._hi - self._lo)
        self._scale = config.max_joint_speed * config.dt
        self._joint_mode = "absolute" if config.action_mode == "absolute" else "delta"
        self._task_space = TaskSpaceMap(config, torch.as_tensor(config.resolved_base_poses())) \
            if config.action_mode == "task" else None

    def next_q(self, q: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The configuration the env steps to (as the env's action mode and joint limits). Shape: (E, 2, 7)."""
        if self._task_space is not None:
            actions = self._task_space.joint_actions(torch.as_tensor(q), torch.as_tensor(actions)).numpy()
        a = np.clip(actions, -1.0, 1.0)
        raw = q + a * self._scale if self._joint_mode == "delta" else self._mid + a * self._half
        return np.clip(raw, self._lo, self._hi)

    def _as_actions(self, q_next: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The env's actions that step ``q`` to ``q_next`` (shapes (E, 2, 7)). Task-space actions come from the
        inverse of :func:`marl_arms.control.task_space.task_space_matrix`; an env whose step needs an action outside
        [-1, 1] gets zero actions (both arms stand still, which is always safe)."""
        joint = actions_towards(q_next, q, self.config)
        if self._task_space is None:
            return joint
        task = task_actions(self._task_space.matrix(torch.as_tensor(q)), torch.as_tensor(joint), self._scale)
        fits = (task.abs() <= 1.0 + 1e-9).flatten(1).all(1)
        return torch.where(fits[:, None, None], task.clamp(-1.0, 1.0), 0.0).numpy()

    def obstacles(self, state: np.ndarray) -> ObstacleBatch | None:
        """The obstacles the global states describe, each moving one grown by ``obstacle_speed · dt`` and swept
        ``lookahead_s`` ahead along its velocity.

        Args:
            state: Global states (:func:`marl_arms.envs.layout_spec.state_dim` slots). Shape: (E, S).

        Returns:
            ``E`` episodes' obstacle slots (world frame, float64; static, then moving); None without obstacles.

        Raises:
            ValueError: a state of the wrong length, a bad obstacle, or a moving obstacle faster than covered.
        """
        if not self._obstacle_kinds:
            return None
        obstacles, velocities = state_obstacles(state, self.config, self._obstacle_kinds)
        check_obstacle_speed(velocities[:, self._moving], self.obstacle_speed, "moving obstacle speed")
        return inflate_moving(obstacles, self._moving, self.obstacle_speed, self.config.dt, velocities,
                              self.lookahead_s)

    def __call__(self, q: np.ndarray, actions: np.ndarray, obstacles: ObstacleBatch | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Filters one step of actions.

        Args:
            q: Joint angles of both arms (rad). Shape: (E, 2, 7).
            actions: The controller's actions. Shape: (E, 2, 7).
            obstacles: With ``config.obstacles``, each row's obstacles to keep clear (E episodes, float64; moving
                ones already grown, as :meth:`obstacles` returns them); None (and required) without.

        Returns:
            ``(actions (E, 2, 7), intervened (E,) bool)``; rows it left alone hold the input actions unchanged.
        """
        q, actions = np.asarray(q, dtype=np.float64), np.asarray(actions, dtype=np.float64)
        if q.shape != actions.shape or q.shape[1:] != (2, NUM_JOINTS):
            raise ValueError(f"q and actions must both have shape (E, 2, {NUM_JOINTS}), got {q.shape} and "
                             f"{actions.shape}")
        q_t = torch.as_tensor(q)
        step = torch.as_tensor(self.next_q(q, actions)) - q_t
        _, clearance, self_d = self._geometry(q_t)
        q_next, _, changed = safe_step(q_t, step, (clearance, self_d), lambda x: self._geometry(x)[1:], self._pairs,
                                       reachable_box(q_t, torch.as_tensor(self._lo), torch.as_tensor(self._hi),
                                                     self._joint_mode, self._scale),
                                       self.config.collision_threshold, self.margin, self._clearance(obstacles, len(q)))
        intervened = changed.numpy()
        slowed = self._as_actions(q_next.numpy(), q)
        return np.where(intervened[:, None, None], slowed, actions), intervened

    def step(self, state: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`__call__` on what the env's global states (E, S) hold: the joints and the obstacles."""
        return self(state[:, : 2 * NUM_JOINTS].reshape(-1, 2, NUM_JOINTS), actions, self.obstacles(state))

    def _clearance(self, obstacles: ObstacleBatch | None, rows: int) -> ObstacleClearance | None:
        """The obstacle limits of :func:`safe_step` for ``rows`` envs; raises ``ValueError`` where the obstacles do not
        match the config."""
        if obstacles is None and self._obstacle_kinds:
            raise ValueError(f"the env has obstacle slots {list(self._obstacle_kinds)}: pass each row's obstacles "
                             "(SafetyFilter.obstacles(state)), got None")
        if obstacles is None:
            return None
        if not self._obstacle_kinds:
            raise ValueError(f"the env has no obstacles (config.obstacles is None), got obstacle slots "
                             f"{list(obstacles.kinds)}")
        if obstacles.kinds != self._filter_kinds or obstacles.num_episodes != rows:
            raise ValueError(f"obstacles must have the slots {list(self._filter_kinds)} for each of the {rows} rows "
                             f"(as SafetyFilter.obstacles(state) returns them: moving ones swept into capsules when "
                             f"lookahead_s > 0), got {list(obstacles.kinds)} for {obstacles.num_episodes}")
        return ObstacleClearance(self._geometry.fk, self.config.link_radii, obstacles)


def _covered_speed(max_speed: float, obstacle_speed: float | None, moving: bool) -> float:
    """The covered speed of a filter: ``obstacle_speed``, or the scenario's ``max_speed`` (m/s); raises ``ValueError``
    where it is not a finite number >= 0, or, with moving obstacles, below ``max_speed``."""
    if obstacle_speed is None:
        return float(max_speed)
    if isinstance(obstacle_speed, bool) or not isinstance(obstacle_speed, (int, float)) \
            or not 0.0 <= obstacle_speed < float("inf"):
        raise ValueError(f"obstacle_speed must be a finite number >= 0 (m/s), got {obstacle_speed!r}")
    if moving:
        check_obstacle_speed(max_speed, float(obstacle_speed), "obstacles.max_speed")
    return float(obstacle_speed)


class FilteredController:
    """A controller with a :class:`SafetyFilter` in front of the env (with ``dynamics: torque``, the
    :class:`~marl_arms.safety.braking_filter.BrakingFilter`); counts its interventions.

    Args:
        controller: ``controller(obs (E, 2, O), state (E, S)) -> actions (E, 2, 7)`` (the state also gives the
            filter the obstacles, where the env has any).
        config: The env config (see :class:`SafetyFilter`).
        margin: See :class:`SafetyFilter`.
    """

    def __init__(self, controller: Controller, config: EnvConfig, margin: float = DEFAULT_MARGIN) -> None:
        self.controller = controller
        self.filter = BrakingFilter(config, margin) if config.dynamics == "torque" else SafetyFilter(config, margin)
        self.steps = self.interventions = 0

    def __call__(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        actions, intervened = self.filter.step(state, np.asarray(self.controller(obs, state), dtype=np.float64))
        self.steps += len(state)
        self.interventions += int(intervened.sum())
        return actions

    @property
    def intervention_rate(self) -> float:
        """Share of env-steps whose actions the filter changed."""
        return self.interventions / max(self.steps, 1)


def evaluate_with_filter(controller: Controller, config: EnvConfig, episodes: int = 1000, seed: int = 10_000,
                         margin: float = DEFAULT_MARGIN, evaluator: Callable[..., dict] = evaluate) -> dict:
    """:func:`marl_arms.evaluation.episodes.evaluate` (or another ``evaluator`` of the same signature, e.g.
    :func:`marl_arms.evaluation.batched.evaluate_batched`) of ``controller`` behind a :class:`FilteredController`.

    Returns:
        The evaluation metrics plus ``safety_filter_interventions`` (share of env-steps changed) and
        ``safety_filter_margin_m``.
    """
    filtered = FilteredController(controller, config, margin)
    metrics = evaluator(filtered, config, episodes, seed)
    metrics.update(safety_filter_interventions=filtered.intervention_rate, safety_filter_margin_m=float(margin))
    return metrics
