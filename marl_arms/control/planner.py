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
    with_task,
)
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER

INSTALL_HINT = 'pip install -e ".[planner]"'
OMPL_SEED = 45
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
    """

    time_budget: float = 1.0
    margin: float = 0.004
    resolution: float = 0.005
    simplify_time: float = 1.0
    ik_restarts: int = 16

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
    """``checker(q) -> bool``: joint limits, clearance and both self distances >= ``bound`` (m), counted.

    Args:
        config: The env (layout, link radii).
    """

    def __init__(self, config: EnvConfig) -> None:
        self.geometry, self.threshold = DualArmGeometry.from_config(config), config.collision_threshold
        self.bound, self.calls = config.collision_threshold, 0

    def distance(self, q: np.ndarray) -> float:
        """``min(clearance, self distances)`` of ``q`` (14 joint angles or shape (2, 7)), m."""
        with torch.inference_mode():
            _, clearance, self_d = self.geometry(torch.as_tensor(q, dtype=torch.float64).reshape(1, 2, 7))
            return float(torch.minimum(clearance[0], self_d[0].min()))

    def slack(self, q: np.ndarray) -> float:
        """``min(clearance, self distances) - D`` of ``q`` (shape (2, 7)), m."""
        return self.distance(q) - self.threshold

    def __call__(self, q: np.ndarray) -> bool:
        """Whether ``q`` (14 joint angles, arm 0 first) is valid."""
        self.calls += 1
        if (q < JOINT_LOWER_14).any() or (q > JOINT_UPPER_14).any():
            return False
        return self.distance(q) >= self.bound


JOINT_LOWER_14, JOINT_UPPER_14 = np.tile(JOINT_LOWER, 2), np.tile(JOINT_UPPER, 2)


class PlanningController:
    """``controller(obs (E, 2, 38), state (E, 37)) -> actions (E, 2, 7)`` that plans once per episode (see the module
    docstring).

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
        self.plans: list[EpisodePlan] = []
        self._cache: dict[str, np.ndarray] = {}
        self._rows: list[EpisodePlan] = []
        self._t = np.zeros(0, int)

    def __call__(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Plans the rows whose episode began and returns the next step of each row's path. Shape: (E, 2, 7)."""
        targets, q = split_state(state)
        moved, fresh = moved_rows(self._cache, targets, 1e-9)
        if fresh:
            self._rows, self._t = [None] * len(q), np.zeros(len(q), int)
        if moved.any():
            start = time.perf_counter()
            goals = self.solve_goals(targets[moved], q[moved])
            ik_ms = (time.perf_counter() - start) * 1e3 / int(moved.sum())
            for k, goal in zip(np.flatnonzero(moved), goals):
                self._rows[k] = self.plan(q[k], goal, ik_ms)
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

    def plan(self, start: np.ndarray, goal: np.ndarray, ik_ms: float = 0.0) -> EpisodePlan:
        """Plans from ``start`` to ``goal`` (shapes (2, 7)) and time-parameterises the path."""
        margin = min(self.settings.margin, self.check.slack(start), self.check.slack(goal))
        calls = self.check.calls
        if margin >= 0:
            path, solve_ms, simplify_ms, direct = self._solve(start.reshape(-1), goal.reshape(-1), margin)
        else:
            path, solve_ms, simplify_ms, direct = None, 0.0, 0.0, False
        timing = dict(planning_ms=solve_ms + simplify_ms, solve_ms=solve_ms, simplify_ms=simplify_ms, direct=direct,
                      ik_ms=ik_ms)
        calls = self.check.calls - calls
        if path is None:
            return EpisodePlan(False, **timing, path_length=float("nan"), steps=0, validity_calls=calls,
                               margin=margin, waypoints=start[None].copy())
        waypoints = time_parameterise(path, self.max_step).reshape(-1, 2, 7)
        steps = len(waypoints)
        if steps == 0:  # the start is the goal
            waypoints = goal[None].copy()
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=-1).sum())
        return EpisodePlan(True, **timing, path_length=length, steps=steps, validity_calls=calls, margin=margin,
                           waypoints=waypoints)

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
               ) -> tuple[np.ndarray | None, float, float, bool]:
        """The straight segment if it is valid, else RRT-Connect and simplification: ``(path (K, 14) or None without
        an exact solution, solve ms, simplify ms, straight segment)``."""
        setup, ends = self._setup(start, goal, margin)
        tick = time.perf_counter()
        if self.direct_first and setup.getSpaceInformation().checkMotion(*ends):
            return np.stack([start, goal]), (time.perf_counter() - tick) * 1e3, 0.0, True
        setup.solve(self.settings.time_budget)
        solve_ms = (time.perf_counter() - tick) * 1e3
        if not setup.haveExactSolutionPath():
            return None, solve_ms, 0.0, False
        tick = time.perf_counter()
        path = setup.getSolutionPath()
        if self.simplify:
            self.simplify_path(setup, path)
        simplify_ms = (time.perf_counter() - tick) * 1e3
        states = [[path.getState(k)[i] for i in range(14)] for k in range(path.getStateCount())]
        return np.array(states), solve_ms, simplify_ms, False

    def summary(self, max_steps: int | None = None) -> dict:
        """The episodes' planner figures: share planned within the budget (and within each of
        :data:`REPORTED_BUDGETS` up to it), share whose path fits in ``max_steps`` (default: the env's), planning,
        solve and simplification times (median, p95, ms), path length median (rad), and more."""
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
        return out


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
    ])
