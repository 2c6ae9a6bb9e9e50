"""A classical motion planner as a peer controller: IK goals, an OMPL path in the composite joint space, executed
under the env's joint speed limit.

For each episode (the first step of a static task, ``reach`` or ``cross``) the controller

1. takes goal configurations of both arms from the collision-aware IK
   (:func:`marl_arms.control.controllers.ik_solver`, :func:`marl_arms.control.ik.solve_ik_pair`);
2. plans a path from the start to the goals in the composite 14-D joint space: a state is valid when it is inside
   the joint limits and the inter-arm clearance and both self distances are at least ``D + margin``
   (:class:`marl_arms.robot.geometry.DualArmGeometry`, the torch capsule kernels, on one row); edges are checked at
   ``resolution`` (a fraction of the space's extent). When the straight segment from the start to the goal is valid
   it is the path (the shortest one, no search, no randomness); otherwise OMPL's RRT-Connect searches for at most
   ``time_budget`` seconds and the path is shortened by OMPL's path simplifier for at most ``simplify_time``
   seconds (``atLeastOnce=False``: ``simplifySolution`` would always finish a first full round, whatever its time);
3. time-parameterises the path under the speed limit ``s = max_joint_speed · dt``: the waypoints lie ``s`` apart
   along the path's largest-joint (L∞) arc length, so every joint moves at most ``s`` per step and, on a straight
   piece, the joint that moves most moves exactly ``s``. Both arms follow the one composite path, so they stay
   coordinated;
4. executes it through the env's ``delta`` steps (:func:`marl_arms.control.controllers.actions_towards`), then
   holds the goal. An episode without a plan holds its start (the planner does not move without a path).

With obstacles (``config.obstacles``) the controller reads each episode's obstacles from its first state
(:func:`state_obstacles`, :func:`marl_arms.envs.layout_spec.obstacles_from_state`, world frame) and a valid state also
needs both arms' clearance to every static obstacle to be at least ``D + margin``: the exact closed-form distances of
:mod:`marl_arms.robot.obstacle_distance` (:func:`~marl_arms.robot.obstacle_distance.link_segments`,
:func:`~marl_arms.robot.obstacle_distance.link_obstacle_distances`,
:func:`~marl_arms.robot.obstacle_distance.arm_obstacle_clearance`) on the same one row, so the straight segment,
the search, the simplifier and every edge check avoid them. **Moving obstacles are left out** of the check
(``PlannerSettings.moving_snapshot`` puts their place at the episode's first step in, as if they stood still there).
The planner plans once, at reset, so it cannot react to a moving obstacle whatever it does: a snapshot is a phantom
(a moving obstacle is drawn to meet the arm's straight motion at a later time, somewhere else), it detours around
space that is empty when the arm gets there, and it can make the episode unplannable for nothing (the scenario keeps
a moving obstacle clear of the target only at the last step, not at t = 0, so the snapshot may cover the goal).
Leaving them out plans the path the planner would take without them and leaves the reaction where it belongs: the
learned policy (and the safety filter) see where the obstacle is at every step. The goals' IK
(:func:`marl_arms.control.ik.solve_ik_pair`) has no hook for extra constraints, so it does not look at the obstacles:
a goal within ``D + margin`` of a static obstacle is solved again with up to ``goal_retries`` other restart seeds,
the first one clear of them kept; a goal still closer than ``D`` is not planned (the start is held) and the record
says so (``EpisodePlan.goal_obstacle_clearance``).

A start or goal closer than ``D + margin`` (but not below ``D``) lowers that episode's margin to its slack, since OMPL
needs valid end states. Every episode leaves an :class:`EpisodePlan` in :attr:`PlanningController.plans`;
:meth:`PlanningController.summary` condenses them (the ``planner`` block of ``marl-arms eval --kind planner``).

OMPL is optional (``pip install -e ".[planner]"``): this module imports without it, building a planner raises
:class:`OMPLMissingError`.

Seeding: OMPL has one process-wide seed (``ompl.util.RNG.setSeed``), accepted only before OMPL creates its first
random generator; every planner, sampler and simplifier then seeds its own generator from that one sequence, in the
order they are created, and the bindings expose none of them (``setLocalSeed`` exists only on an ``RNG`` made in
Python). :func:`import_ompl` sets :data:`OMPL_SEED` at the process's first use, so one process's sequence of searched
episodes is reproducible as long as no search or simplification is cut by its time cap; an episode's own plan is not
(it depends on the episodes planned before it in that process). Straight-segment episodes are exact and order-free.
"""

from __future__ import annotations

import atexit
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from marl_arms.config import STATIC_TASKS, EnvConfig
from marl_arms.control.controllers import (
    LoadedController,
    actions_towards,
    ik_solver,
    moved_rows,
    split_state,
    starting_rows,
    with_task,
)
from marl_arms.control.ik import solve_ik_pair
from marl_arms.envs.layout_spec import obstacles_from_state
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER
from marl_arms.robot.obstacle_distance import arm_obstacle_clearance, link_obstacle_distances, link_segments
from marl_arms.robot.obstacles import ObstacleBatch

INSTALL_HINT = 'pip install -e ".[planner]"'
OMPL_SEED = 45
GOAL_RETRY_SEED = 46
"""First seed of the IK's random restarts in :meth:`PlanningController.goal_clear_of` (the same for every episode)."""
"""OMPL's process-wide seed, set at the process's first :func:`import_ompl` (if OMPL has not drawn a number yet)."""
REPORTED_BUDGETS = (1.0, 10.0)
"""Solve budgets (s) whose planned share the summary reports (those up to the run's ``time_budget``, and that)."""
_seed_state: dict[str, int | None] = {}


class OMPLMissingError(ImportError, ValueError):
    """OMPL is not installed (a ``ValueError`` too, so the CLI reports it as a bad input)."""


def import_ompl() -> tuple:
    """OMPL's ``base`` and ``geometric`` modules, its console output limited to errors.

    Raises:
        OMPLMissingError: without OMPL; the message names the install command.
    """
    try:
        from ompl import base, geometric, util
    except ImportError as exc:
        raise OMPLMissingError(f"the planner needs OMPL >= 2.0.1, which is not installed: {INSTALL_HINT}") from exc
    if "seed" not in _seed_state:
        util.setLogLevel(util.LOG_NONE)  # a refused seed logs an error; getSeed says whether it was taken
        util.RNG.setSeed(OMPL_SEED)
        _seed_state["seed"] = OMPL_SEED if util.RNG.getSeed() == OMPL_SEED else None
    util.setLogLevel(util.LOG_ERROR)
    return base, geometric


def ompl_seed() -> int | None:
    """The process-wide OMPL seed :func:`import_ompl` set, or None (OMPL had drawn numbers before, or not imported)."""
    return _seed_state.get("seed")


def silence_exit_messages() -> None:
    """Sends stderr to /dev/null at interpreter exit: OMPL's nanobind bindings print "leaked instances" warnings
    there after the program's work is done (harmless, see the nanobind docs)."""
    def mute() -> None:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 2)

    atexit.register(mute)


@dataclass
class PlannerSettings:
    """The planner's knobs (defaults here only).

    Attributes:
        time_budget: RRT-Connect's solve time per episode at most (s), > 0.
        margin: Clearance kept above D by every planned state (m), >= 0.
        resolution: Edge validity checking resolution, a fraction of the joint space's extent, in (0, 1].
        simplify_time: The path simplifier's time per episode at most (s), > 0 (its last step may overrun).
        ik_restarts: Restarts of the collision-aware IK that picks the goals.
        goal_retries: With obstacles, further IK solves from random starts when the goal lies within D + margin of a
            checked obstacle (:meth:`PlanningController.goal_clear_of`).
        moving_snapshot: Put the moving obstacles' places at the episode's first step into the validity check (as
            if they stood still there). Off by default: the plan cannot react to them either way (see the module
            docstring).
    """

    time_budget: float = 1.0
    margin: float = 0.004
    resolution: float = 0.005
    simplify_time: float = 1.0
    ik_restarts: int = 16
    goal_retries: int = 8
    moving_snapshot: bool = False

    def __post_init__(self) -> None:
        for name in ("time_budget", "simplify_time"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"planner {name} must be a positive number of seconds, got {value!r}")
        if not (isinstance(self.margin, int | float) and math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"planner margin must be >= 0 (m), got {self.margin!r}")
        if not (isinstance(self.resolution, int | float) and 0 < self.resolution <= 1):
            raise ValueError(f"planner resolution must be in (0, 1], got {self.resolution!r}")
        if not (isinstance(self.ik_restarts, int) and self.ik_restarts >= 1):
            raise ValueError(f"planner ik_restarts must be an integer >= 1, got {self.ik_restarts!r}")
        if not (isinstance(self.goal_retries, int) and self.goal_retries >= 0):
            raise ValueError(f"planner goal_retries must be an integer >= 0, got {self.goal_retries!r}")
        if not isinstance(self.moving_snapshot, bool):
            raise ValueError(f"planner moving_snapshot must be true or false, got {self.moving_snapshot!r}")


@dataclass
class EpisodePlan:
    """What the planner did in one episode.

    Attributes:
        planned: An exact path was found within the time budget.
        planning_ms: Solve plus simplification (ms).
        solve_ms: The straight-segment check plus RRT-Connect's search (ms; the time to a first exact path; the
            OMPL problem's construction before the check is not counted).
        simplify_ms: The path simplifier (ms; 0 for a straight segment or without a path).
        direct: The straight segment from the start to the goal was valid (no search).
        ik_ms: This episode's share of the batched IK (ms).
        path_length: Length of the simplified path in the composite joint space (rad, Euclidean over 14 joints).
        steps: Env steps the executed path needs (0 without a plan).
        validity_calls: Calls of the validity function.
        margin: The margin the episode was planned with (m).
        waypoints: Joint angles to reach at each step. Shape: (steps, 2, 7).
        obstacles: Obstacles in the episode's first state (static and moving; 0 without obstacles).
        checked_obstacles: Of them, those in the validity check (the static ones; with ``moving_snapshot`` all).
        obstacle_blocked: The straight segment was invalid with the checked obstacles and valid without them (looked
            at only when the end states were valid and the segment was not the path; neither timed nor counted in
            ``validity_calls``).
        goal_obstacle_clearance: The goal's signed clearance to the checked obstacles (m, both arms' minimum; +inf
            without). The IK does not see the obstacles: below ``D`` the episode is not planned.
    """

    planned: bool
    planning_ms: float
    solve_ms: float
    simplify_ms: float
    direct: bool
    ik_ms: float
    path_length: float
    steps: int
    validity_calls: int
    margin: float
    waypoints: np.ndarray = field(repr=False)
    obstacles: int = 0
    checked_obstacles: int = 0
    obstacle_blocked: bool = False
    goal_obstacle_clearance: float = math.inf


def time_parameterise(path: np.ndarray, max_step: float) -> np.ndarray:
    """Waypoints ``max_step`` apart along the path's largest-joint (L∞) arc length, ending at its last state.

    Consecutive waypoints then differ by at most ``max_step`` in every joint (the L∞ distance of two points on a
    polyline is at most the L∞ arc length between them).

    Args:
        path: States of a polyline, start first. Shape: (K, J).
        max_step: Largest joint change per step (rad), > 0.

    Returns:
        The waypoints after the start. Shape: (ceil(L / max_step), J), L = L∞ arc length.
    """
    seg = np.abs(np.diff(path, axis=0)).max(-1)
    keep = np.concatenate([[True], seg > 0])
    path, arc = path[keep], np.concatenate([[0.0], np.cumsum(seg[seg > 0])])
    steps = math.ceil(arc[-1] / max_step - 1e-9)
    s = np.minimum(np.arange(1, steps + 1) * max_step, arc[-1])
    return np.stack([np.interp(s, arc, path[:, j]) for j in range(path.shape[1])], -1)


class ValidityChecker:
    """``checker(q) -> bool``: joint limits, clearance, both self distances and (with :attr:`obstacles`) both arms'
    clearance to the obstacles >= ``bound`` (m), counted.

    Args:
        config: The env (layout, link radii).

    Attributes:
        obstacles: One episode's obstacles to keep clear of (world frame), or None.
    """

    def __init__(self, config: EnvConfig) -> None:
        self.geometry, self.threshold = DualArmGeometry.from_config(config), config.collision_threshold
        self.bound, self.calls = config.collision_threshold, 0
        self.link_radii = torch.tensor(config.link_radii, dtype=torch.float64)
        self.obstacles: ObstacleBatch | None = None

    def arm_distance(self, q: torch.Tensor) -> float:
        """``min(clearance, self distances)`` of ``q`` (shape (1, 2, 7), float64), m."""
        _, clearance, self_d = self.geometry(q)
        return float(torch.minimum(clearance[0], self_d[0].min()))

    def obstacle_distance(self, q: torch.Tensor) -> float:
        """Both arms' clearance to :attr:`obstacles` of ``q`` (shape (1, 2, 7), float64), m; +inf without."""
        if self.obstacles is None:
            return math.inf
        starts, ends = link_segments(self.geometry.fk, q)
        return float(arm_obstacle_clearance(link_obstacle_distances(starts, ends, self.link_radii,
                                                                    self.obstacles)).min())

    def obstacle_clearance(self, q: np.ndarray) -> float:
        """:meth:`obstacle_distance` of ``q`` (14 joint angles or shape (2, 7)), m."""
        with torch.inference_mode():
            return self.obstacle_distance(torch.as_tensor(q, dtype=torch.float64).reshape(1, 2, 7))

    def distance(self, q: np.ndarray) -> float:
        """``min(clearance, self distances, obstacle clearance)`` of ``q`` (14 joint angles or shape (2, 7)), m."""
        with torch.inference_mode():
            row = torch.as_tensor(q, dtype=torch.float64).reshape(1, 2, 7)
            return min(self.arm_distance(row), self.obstacle_distance(row))

    def slack(self, q: np.ndarray) -> float:
        """``distance(q) - D`` of ``q`` (shape (2, 7)), m."""
        return self.distance(q) - self.threshold

    def __call__(self, q: np.ndarray) -> bool:
        """Whether ``q`` (14 joint angles, arm 0 first) is valid (the obstacles are measured only when the arms
        pass)."""
        self.calls += 1
        if (q < JOINT_LOWER_14).any() or (q > JOINT_UPPER_14).any():
            return False
        with torch.inference_mode():
            row = torch.as_tensor(q, dtype=torch.float64).reshape(1, 2, 7)
            return self.arm_distance(row) >= self.bound and self.obstacle_distance(row) >= self.bound


JOINT_LOWER_14, JOINT_UPPER_14 = np.tile(JOINT_LOWER, 2), np.tile(JOINT_UPPER, 2)


def state_obstacles(state: np.ndarray, config: EnvConfig) -> ObstacleBatch | None:
    """One state's obstacles (world frame, slot order static then moving, as ``config.obstacles`` lays them out).

    Args:
        state: One global state. Shape: (:func:`marl_arms.envs.layout_spec.state_dim`,).
        config: The env.

    Returns:
        The obstacles as one episode's batch (``n`` slots; copies, validated), or None without ``config.obstacles``.
    """
    scenario = config.scenario()
    if scenario is None:
        return None
    starts, ends, radii, _ = (torch.tensor(np.asarray(v), dtype=torch.float64)[None]
                              for v in obstacles_from_state(np.asarray(state, dtype=np.float64), config))
    return ObstacleBatch(scenario.static_kinds + scenario.moving_kinds, starts, ends, radii)


class PlanningController:
    """``controller(obs (E, 2, obs_dim), state (E, state_dim)) -> actions (E, 2, 7)`` that plans once per episode
    (see the module docstring).

    Args:
        config: The env (a static task, ``delta`` actions).
        settings: The planner's settings.

    Raises:
        OMPLMissingError: without OMPL.
        ValueError: for a moving-target task or a non-``delta`` action mode.
    """

    direct_first = True
    """Take the straight segment when it is valid (a benchmark turns it off to compare searches on every episode)."""
    simplify = True
    """Shorten the searched path with OMPL's path simplifier."""

    def __init__(self, config: EnvConfig, settings: PlannerSettings | None = None) -> None:
        if config.task not in STATIC_TASKS:
            raise ValueError(f"the planner plans once per episode: task must be one of {list(STATIC_TASKS)}, "
                             f"got {config.task!r}")
        if config.action_mode != "delta":
            raise ValueError(f"the planner executes its path through delta steps, got action_mode "
                             f"{config.action_mode!r}")
        self.ob, self.og = import_ompl()
        self.config, self.settings = config, settings or PlannerSettings()
        self.max_step = config.max_joint_speed * config.dt
        self.solve_goals = ik_solver(config, collision_aware=True, restarts=self.settings.ik_restarts)
        self.check = ValidityChecker(config)
        scenario = config.scenario()
        self.moving_slots = 0 if scenario is None else len(scenario.moving_kinds)
        self.plans: list[EpisodePlan] = []
        self._cache: dict[str, np.ndarray] = {}
        self._rows: list[EpisodePlan] = []
        self._t = np.zeros(0, int)

    def __call__(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Plans the rows whose episode began (around the obstacles of their first state, with
        ``config.obstacles``) and returns the next step of each row's path. Shape: (E, 2, 7)."""
        targets, q = split_state(state)
        moved, fresh = moved_rows(self._cache, targets, 1e-9, starting_rows(state))
        if fresh:
            self._rows, self._t = [None] * len(q), np.zeros(len(q), int)
        if moved.any():
            start = time.perf_counter()
            goals = self.solve_goals(targets[moved], q[moved])
            ik_ms = (time.perf_counter() - start) * 1e3 / int(moved.sum())
            for k, goal in zip(np.flatnonzero(moved), goals):
                obstacles = state_obstacles(state[k], self.config)
                goal = self.goal_clear_of(obstacles, targets[k], q[k], goal)
                self._rows[k] = self.plan(q[k], goal, ik_ms, obstacles)
                self._t[k] = 0
                self.plans.append(self._rows[k])
        next_q = np.stack([self._next(k, q[k]) for k in range(len(q))])
        self._t += 1
        return actions_towards(next_q, q, self.config)

    def _next(self, k: int, q: np.ndarray) -> np.ndarray:
        """Row ``k``'s joint angles to reach this step (the start without a plan). Shape: (2, 7)."""
        plan = self._rows[k]
        if not plan.planned or plan.steps == 0:
            return plan.waypoints[-1] if plan.planned else q
        return plan.waypoints[min(self._t[k], plan.steps - 1)]

    def goal_clear_of(self, obstacles: ObstacleBatch | None, targets: np.ndarray, q: np.ndarray, goal: np.ndarray
                      ) -> np.ndarray:
        """``goal``, or where it lies within ``D + margin`` of a checked obstacle, the first of up to
        ``settings.goal_retries`` IK solutions with other seeds of its random restarts that clears them (the IK itself
        has no obstacle constraint); ``goal`` when none does.

        Args:
            obstacles: The episode's obstacles at its first step, or None.
            targets: Both arms' target positions (world). Shape: (2, 3).
            q: The episode's start. Shape: (2, 7).
            goal: The IK's goal from the start. Shape: (2, 7).
        """
        self.check.obstacles = self.checked_obstacles(obstacles)
        clear = self.config.collision_threshold + self.settings.margin
        if self.check.obstacles is None or self.check.obstacle_clearance(goal) >= clear:
            return goal
        c = self.config
        for r in range(self.settings.goal_retries):
            candidate = solve_ik_pair(targets[None], c.resolved_base_poses(), link_radii=c.link_radii,
                                      threshold=c.collision_threshold, collision_aware=True,
                                      restarts=self.settings.ik_restarts, seed=GOAL_RETRY_SEED + r).q[0].numpy()
            if self.check.obstacle_clearance(candidate) >= clear and self.check.slack(candidate) >= 0:
                return candidate
        return goal

    def plan(self, start: np.ndarray, goal: np.ndarray, ik_ms: float = 0.0, obstacles: ObstacleBatch | None = None
             ) -> EpisodePlan:
        """Plans from ``start`` to ``goal`` and time-parameterises the path.

        Args:
            start: Joint angles at the episode's start. Shape: (2, 7).
            goal: Goal joint angles. Shape: (2, 7).
            ik_ms: This episode's share of the batched IK (ms), recorded.
            obstacles: The episode's obstacles at its first step (one episode; with ``config.obstacles`` its slots
                in the config's order, the moving ones last), or None.

        Returns:
            The episode's record, with the waypoints to execute.
        """
        self.check.obstacles = checked = self.checked_obstacles(obstacles)
        margin = min(self.settings.margin, self.check.slack(start), self.check.slack(goal))
        calls = self.check.calls
        if margin >= 0:
            path, solve_ms, simplify_ms, direct, blocked = self._solve(start.reshape(-1), goal.reshape(-1), margin)
        else:
            path, solve_ms, simplify_ms, direct, blocked = None, 0.0, 0.0, False, False
        record = dict(planning_ms=solve_ms + simplify_ms, solve_ms=solve_ms, simplify_ms=simplify_ms, direct=direct,
                      ik_ms=ik_ms, validity_calls=self.check.calls - calls, margin=margin,
                      obstacles=0 if obstacles is None else obstacles.num_obstacles,
                      checked_obstacles=0 if checked is None else checked.num_obstacles, obstacle_blocked=blocked,
                      goal_obstacle_clearance=self.check.obstacle_clearance(goal))
        if path is None:
            return EpisodePlan(False, **record, path_length=float("nan"), steps=0, waypoints=start[None].copy())
        waypoints = time_parameterise(path, self.max_step).reshape(-1, 2, 7)
        steps = len(waypoints)
        if steps == 0:  # the start is the goal
            waypoints = goal[None].copy()
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=-1).sum())
        return EpisodePlan(True, **record, path_length=length, steps=steps, waypoints=waypoints)

    def checked_obstacles(self, obstacles: ObstacleBatch | None) -> ObstacleBatch | None:
        """The slots of one episode's ``obstacles`` that the validity check keeps clear of: the static ones, and the
        moving ones (the last :attr:`moving_slots`) only with ``moving_snapshot``; None when that leaves none.

        Raises:
            ValueError: for more than one episode, or a slot count other than the config's.
        """
        if obstacles is None:
            return None
        if obstacles.num_episodes != 1:
            raise ValueError(f"the planner plans one episode at a time, got obstacles of {obstacles.num_episodes}")
        if self.config.obstacles is not None and obstacles.num_obstacles != self.config.num_obstacles:
            raise ValueError(f"the config has {self.config.num_obstacles} obstacle slot(s), got "
                             f"{obstacles.num_obstacles}")
        keep = obstacles.num_obstacles - (0 if self.settings.moving_snapshot else self.moving_slots)
        if keep == 0:
            return None
        return ObstacleBatch.unchecked(obstacles.kinds[:keep], obstacles.starts[:, :keep], obstacles.ends[:, :keep],
                                       obstacles.radii[:, :keep])

    def _setup(self, start: np.ndarray, goal: np.ndarray, margin: float) -> tuple:
        """OMPL's ``SimpleSetup`` of one query (validity at ``D + margin``, the planner of :meth:`configure`, set
        up) and its start and goal states."""
        ob = self.ob
        space = ob.RealVectorStateSpace(14)
        bounds = ob.RealVectorBounds(14)
        for i, (lo, hi) in enumerate(zip(JOINT_LOWER_14, JOINT_UPPER_14)):
            bounds.setLow(i, float(lo))
            bounds.setHigh(i, float(hi))
        space.setBounds(bounds)
        setup = self.og.SimpleSetup(space)
        self.check.bound = self.config.collision_threshold + margin
        setup.setStateValidityChecker(lambda s: self.check(np.fromiter((s[i] for i in range(14)), float, 14)))
        setup.getSpaceInformation().setStateValidityCheckingResolution(self.settings.resolution)
        ends = []
        for values in (start, goal):
            s = space.allocState()
            for i, v in enumerate(values):
                s[i] = float(v)
            ends.append(s)
        setup.setStartAndGoalStates(*ends)
        self.configure(setup)
        setup.setup()
        return setup, ends

    def configure(self, setup) -> None:
        """Sets the search's planner on ``setup`` (RRT-Connect; a benchmark may override it, e.g. with an
        optimization objective)."""
        setup.setPlanner(self.og.RRTConnect(setup.getSpaceInformation()))

    def simplify_path(self, setup, path) -> None:
        """Shortens ``path`` in place for at most ``simplify_time`` (``atLeastOnce=False``: OMPL's
        ``simplifySolution`` would finish a first full round of shortcuts and smoothing whatever its time)."""
        setup.getPathSimplifier().simplify(path, self.settings.simplify_time, False)

    def _solve(self, start: np.ndarray, goal: np.ndarray, margin: float
               ) -> tuple[np.ndarray | None, float, float, bool, bool]:
        """The straight segment if it is valid, else RRT-Connect and simplification: ``(path (K, 14) or None without
        an exact solution, solve ms, simplify ms, straight segment, straight segment blocked by an obstacle)``."""
        setup, ends = self._setup(start, goal, margin)
        tick = time.perf_counter()
        if self.direct_first and setup.getSpaceInformation().checkMotion(*ends):
            return np.stack([start, goal]), (time.perf_counter() - tick) * 1e3, 0.0, True, False
        setup.solve(self.settings.time_budget)
        solve_ms = (time.perf_counter() - tick) * 1e3
        blocked = self.obstacle_blocked(setup, ends, known_invalid=self.direct_first)
        if not setup.haveExactSolutionPath():
            return None, solve_ms, 0.0, False, blocked
        tick = time.perf_counter()
        path = setup.getSolutionPath()
        if self.simplify:
            self.simplify_path(setup, path)
        simplify_ms = (time.perf_counter() - tick) * 1e3
        states = [[path.getState(k)[i] for i in range(14)] for k in range(path.getStateCount())]
        return np.array(states), solve_ms, simplify_ms, False, blocked

    def obstacle_blocked(self, setup, ends: list, known_invalid: bool) -> bool:
        """Whether the straight segment between ``ends`` is invalid with the checked obstacles and valid without
        them (OMPL's ``checkMotion``; the validity calls are not counted). False without obstacles.

        Args:
            setup: The episode's ``SimpleSetup``.
            ends: Its start and goal states.
            known_invalid: The segment is already known to be invalid with the obstacles (skips that check).
        """
        obstacles, calls = self.check.obstacles, self.check.calls
        if obstacles is None:
            return False
        motion = setup.getSpaceInformation().checkMotion
        try:
            if not known_invalid and motion(*ends):
                return False
            self.check.obstacles = None
            return bool(motion(*ends))
        finally:
            self.check.obstacles, self.check.calls = obstacles, calls

    def summary(self, max_steps: int | None = None) -> dict:
        """The episodes' planner figures: share planned within the budget (and within each of
        :data:`REPORTED_BUDGETS` up to it), share whose path fits in ``max_steps`` (default: the env's), planning,
        solve and simplification times (median, p95, ms), path length median (rad), and more; with ``config.obstacles``
        also :meth:`obstacle_summary`."""
        if not self.plans:
            return {"episodes": 0}
        horizon = self.config.max_steps if max_steps is None else max_steps
        planned = np.array([p.planned for p in self.plans])
        steps = np.array([p.steps for p in self.plans])
        lengths = np.array([p.path_length for p in self.plans if p.planned])
        median = (lambda v: float(np.median(v))) if planned.any() else (lambda v: float("nan"))
        out = {
            "episodes": len(self.plans), "time_budget_s": self.settings.time_budget,
            "simplify_time_s": self.settings.simplify_time, "margin_m": self.settings.margin,
            "ompl_seed": ompl_seed(), "planned_share": float(planned.mean()),
            **planned_within(self.plans, self.settings.time_budget),
            "fits_horizon_share": float((planned & (steps <= horizon)).mean()),
            "direct_share": float(np.mean([p.direct for p in self.plans])),
        }
        for key in ("planning_ms", "solve_ms", "simplify_ms"):
            values = np.array([getattr(p, key) for p in self.plans])
            out[f"{key}_median"], out[f"{key}_p95"] = float(np.median(values)), float(np.percentile(values, 95))
        out.update({
            "ik_ms_median": float(np.median([p.ik_ms for p in self.plans])),
            "path_length_rad_median": median(lengths), "path_steps_median": median(steps[planned]),
            "validity_calls_median": float(np.median([p.validity_calls for p in self.plans])),
            "margin_lowered_share": float(np.mean([p.margin < self.settings.margin for p in self.plans])),
        })
        if self.config.obstacles is not None:
            out.update(self.obstacle_summary())
        return out

    def obstacle_summary(self) -> dict:
        """The obstacle figures of the summary (only with ``config.obstacles``): episodes with obstacles, with
        checked obstacles, shares whose straight segment an obstacle blocked and whose goal lay within ``D`` of a
        checked obstacle (not planned), and whether the moving obstacles' snapshot was checked."""
        d = self.config.collision_threshold
        return {
            "obstacle_episodes": int(sum(p.obstacles > 0 for p in self.plans)),
            "obstacle_checked_episodes": int(sum(p.checked_obstacles > 0 for p in self.plans)),
            "obstacle_blocked_share": float(np.mean([p.obstacle_blocked for p in self.plans])),
            "goal_in_obstacle_share": float(np.mean([p.goal_obstacle_clearance < d for p in self.plans])),
            "moving_snapshot": self.settings.moving_snapshot,
        }


def planned_within(plans: list[EpisodePlan], time_budget: float) -> dict[str, float]:
    """``planned_within_<b>s_share`` for each ``b`` of :data:`REPORTED_BUDGETS` up to ``time_budget``, and for
    ``time_budget``: the share of episodes with an exact path whose solve took at most ``b`` seconds.

    RRT-Connect stops at its first exact path, so one run at the largest budget answers every smaller one.
    """
    budgets = sorted({b for b in REPORTED_BUDGETS if b <= time_budget} | {float(time_budget)})
    solved = np.array([p.solve_ms if p.planned else np.inf for p in plans])
    return {f"planned_within_{b:g}s_share": float((solved <= b * 1e3).mean()) for b in budgets}


def planner_reference(config: EnvConfig | None = None, task: str | None = None, **settings) -> LoadedController:
    """The planner as a :class:`~marl_arms.control.controllers.LoadedController` named ``planner``; ``settings``
    are :class:`PlannerSettings`' fields (e.g. ``time_budget``)."""
    config = with_task(config or EnvConfig(), task)
    return LoadedController("planner", PlanningController(config, PlannerSettings(**settings)), config)


def format_planner(summary: dict) -> str:
    """The :meth:`PlanningController.summary` block as plain-text lines."""
    if not summary.get("episodes"):
        return "planner: no episodes"
    return "\n".join([
        f"{'planner: planned in budget':<30}{summary['planned_share']:>12.1%}",
        f"{'planner: path fits horizon':<30}{summary['fits_horizon_share']:>12.1%}",
        *[f"{'planner: planned within ' + key[15:-7] + ' s':<30}{value:>12.1%}"
          for key, value in summary.items() if key.startswith("planned_within_")],
        f"{'planner: straight segment':<30}{summary['direct_share']:>12.1%}",
        f"{'planner: time median (ms)':<30}{summary['planning_ms_median']:>12.1f}",
        f"{'planner: time p95 (ms)':<30}{summary['planning_ms_p95']:>12.1f}",
        f"{'planner: solve p95 (ms)':<30}{summary['solve_ms_p95']:>12.1f}",
        f"{'planner: simplify p95 (ms)':<30}{summary['simplify_ms_p95']:>12.1f}",
        f"{'planner: path median (rad)':<30}{summary['path_length_rad_median']:>12.2f}",
        f"{'planner: path steps median':<30}{summary['path_steps_median']:>12.0f}",
        *([f"{'planner: obstacle episodes':<30}{summary['obstacle_episodes']:>12d}",
           f"{'planner: blocked by obstacle':<30}{summary['obstacle_blocked_share']:>12.1%}",
           f"{'planner: goal in obstacle':<30}{summary['goal_in_obstacle_share']:>12.1%}"]
          if "obstacle_episodes" in summary else []),
    ])
