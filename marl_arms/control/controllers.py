"""Controllers for the evaluation that need no training: the IK reference, the classical tracker, and the
building blocks of one-shot controllers (:class:`LoadedController`, :func:`one_shot_controller`).

A :class:`LoadedController` is the controller ``controller(obs (E, 2, 38), state (E, 37)) -> actions (E, 2, 7)`` of
:mod:`marl_arms.evaluation.episodes`, the env config it was made for, and a label. Trained policies (rsl-rl runs, ONNX
exports, the paper's supervised network) are loaded into the same form by :mod:`trainers.loading`, which sits above
this environment library.

**One-shot controllers** (the paper's supervised network, IK) map the targets to *absolute* joint angles
``q_target``. They read the targets ``l_{t+1}`` from the state (indices 14-19) and reach ``q_target`` through the
env's action mode: ``delta`` (default) moves at most ``max_joint_speed · dt`` per joint and step,

    a = clip((q_target - q) / (max_joint_speed · dt), -1, 1),

so a far target takes several steps (the same speed limit the RL policies live with); ``absolute`` maps
``q_target`` onto [-1, 1] directly, ``a = (q_target - mid) / half_range``. ``q_target`` is recomputed only for rows
whose target moved (every step in ``track``, once per episode in ``reach``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.ik import solve_ik_pair
from marl_arms.control.task_space import TaskSpaceMap
from marl_arms.control.tracker import resolved_rate_tracker
from marl_arms.envs.layout_spec import STATE_TIME_LEFT
from marl_arms.evaluation.episodes import Controller
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER

OneShotSolver = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``solver(targets (N, 2, 3), q (N, 2, 7)) -> q_target (N, 2, 7)`` (world metres, radians)."""


@dataclass
class LoadedController:
    """A controller ready for :func:`marl_arms.evaluation.episodes.evaluate`.

    Attributes:
        name: Label for tables (``mappo``, ``joint``, ``ik``, ``fk_supervised``, ...).
        controller: ``controller(obs (E, 2, 38), state (E, 37)) -> actions (E, 2, 7)``.
        env_config: The env it was trained (or set up) for.
        source: The file or folder it came from ("" for the IK reference).
    """

    name: str
    controller: Controller
    env_config: EnvConfig
    source: str = ""


def with_task(config: EnvConfig, task: str | None) -> EnvConfig:
    """``config`` with ``task`` replaced (None keeps it); validated."""
    if task is None or task == config.task:
        return config
    return EnvConfig.from_dict({**config.to_dict(), "task": task})


# ---------------------------------------------------------------------------------------------- one-shot controllers
def actions_towards(q_target: np.ndarray, q: np.ndarray, config: EnvConfig) -> np.ndarray:
    """Actions that move ``q`` towards ``q_target`` under the env's joint action mode (``task`` is read as its
    equivalent ``delta`` actions, see :mod:`marl_arms.control.task_space`). Shapes: (E, 2, 7)."""
    if config.action_mode == "absolute":
        mid, half = (JOINT_UPPER + JOINT_LOWER) / 2, (JOINT_UPPER - JOINT_LOWER) / 2
        return np.clip((q_target - mid) / half, -1.0, 1.0)
    return np.clip((q_target - q) / (config.max_joint_speed * config.dt), -1.0, 1.0)


def split_state(state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The targets ``l_{t+1}`` (E, 2, 3) and joint angles (E, 2, 7) in a batch of states (E, 37)."""
    return state[:, 14:20].reshape(-1, 2, 3), state[:, 0:14].reshape(-1, 2, 7)


def starting_rows(state: np.ndarray) -> np.ndarray:
    """Rows of a batch of states (E, S) whose episode starts now (the share of it left is 1). Shape: (E,)."""
    return state[:, STATE_TIME_LEFT] >= 1.0


def moved_rows(cache: dict, targets: np.ndarray, tolerance: float, starting: np.ndarray | None = None
               ) -> tuple[np.ndarray, bool]:
    """Rows whose target moved since the last call (a new episode in ``reach``) or whose episode starts (the same
    episode played again, e.g. a GIF after its evaluation); remembers ``targets`` in ``cache``.

    Args:
        cache: The controller's memory (its ``targets`` entry is read and replaced).
        targets: This step's targets. Shape: (E, 2, 3).
        tolerance: Target change (m) that counts as a move.
        starting: Rows whose episode starts now (:func:`starting_rows`), or None. Shape: (E,).

    Returns:
        ``(moved (E,) bool, fresh)``; ``fresh``: the batch is new (first call or another size), every row moved.
    """
    last = cache.get("targets")
    fresh = last is None or last.shape != targets.shape
    moved = np.ones(len(targets), bool) if fresh else np.abs(targets - last).max(axis=(1, 2)) > tolerance
    if starting is not None:
        moved |= starting
    cache["targets"] = targets.copy()
    return moved, fresh


def one_shot_controller(solver: OneShotSolver, config: EnvConfig, tolerance: float = 1e-9) -> Controller:
    """Wraps a targets -> q solver as a step controller (re-solving only rows whose target moved).

    Args:
        solver: ``solver(targets (N, 2, 3), q (N, 2, 7)) -> q_target (N, 2, 7)``.
        config: The env config (action mode, speed, dt).
        tolerance: Target change (m) that triggers a new solve.
    """
    cache: dict[str, np.ndarray] = {}
    task_space = TaskSpaceMap(config, torch.as_tensor(config.resolved_base_poses())) \
        if config.action_mode == "task" else None

    def controller(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        targets, q = split_state(state)
        moved, fresh = moved_rows(cache, targets, tolerance, starting_rows(state))
        if fresh:
            cache["q_target"] = np.zeros_like(q)
        if moved.any():
            cache["q_target"][moved] = solver(targets[moved], q[moved])
        actions = actions_towards(cache["q_target"], q, config)
        if task_space is None:
            return actions
        return task_space.actions_for(torch.as_tensor(q), torch.as_tensor(actions)).numpy()

    return controller


def ik_solver(config: EnvConfig, collision_aware: bool = True, restarts: int = 4, iterations: int = 60
              ) -> OneShotSolver:
    """Batched DLS IK of both arms (:func:`marl_arms.control.ik.solve_ik_pair`), warm-started at the current q."""
    poses = config.resolved_base_poses()

    def solve(targets: np.ndarray, q: np.ndarray) -> np.ndarray:
        result = solve_ik_pair(targets, poses, link_radii=config.link_radii, threshold=config.collision_threshold,
                               collision_aware=collision_aware, restarts=restarts, iterations=iterations,
                               q_init=torch.as_tensor(q))
        return result.q.numpy()

    return solve


def ik_reference(config: EnvConfig | None = None, task: str | None = None, collision_aware: bool = True
                 ) -> LoadedController:
    """The classical reference: DLS IK (with null-space clearance repair) reached through delta steps."""
    config = with_task(config or EnvConfig(), task)
    name = "ik" if collision_aware else "ik_plain"
    return LoadedController(name, one_shot_controller(ik_solver(config, collision_aware), config), config)


TRACKERS = {"tracker": {}, "tracker_no_feedforward": {"feedforward": False}, "tracker_plain": {"limit_gain": 0.0}}
"""The classical tracker's reference variants by name: the default, without feed-forward, and without the joint-limit
weights (a plain DLS step, the tracker's first version)."""


def tracker_reference(config: EnvConfig | None = None, task: str | None = None, kind: str = "tracker"
                      ) -> LoadedController:
    """The classical tracker (:mod:`marl_arms.control.tracker`): resolved-rate control with velocity feed-forward and
    joint-limit weights, or the variant ``kind`` of :data:`TRACKERS`."""
    config = with_task(config or EnvConfig(), task)
    return LoadedController(kind, resolved_rate_tracker(config, **TRACKERS[kind]), config)


def reference_controller(kind: str, task: str | None = None, action_mode: str | None = None,
                         target: str | None = None, options: dict | None = None, obstacles: dict | None = None,
                         dynamics: str | None = None) -> LoadedController:
    """A classical reference by name (:data:`REFERENCES`: ``ik``, ``ik_plain``, one of :data:`TRACKERS` or
    ``planner``), on the default env with ``task``, ``action_mode``, ``target``, ``obstacles`` (an obstacle
    scenario mapping) and ``dynamics`` (``torque``: torque-driven arms, with the joint-motion slots they need; None:
    the defaults); ``options`` go to the planner (:func:`marl_arms.control.planner.planner_reference`, e.g.
    ``time_budget``)."""
    given = {"action_mode": action_mode, "target": target, "obstacles": obstacles, "dynamics": dynamics}
    if dynamics == "torque":
        given["observe_joint_motion"] = True
    if obstacles is not None and task is not None:
        given["task"] = task
    config = EnvConfig.from_dict({k: v for k, v in given.items() if v is not None})
    if kind in ("ik", "ik_plain"):
        return ik_reference(config, task, collision_aware=kind == "ik")
    if kind in TRACKERS:
        return tracker_reference(config, task, kind)
    if kind == "planner":
        from marl_arms.control.planner import planner_reference  # it builds on this module

        return planner_reference(config, task, **(options or {}))
    raise ValueError(f"unknown reference controller {kind!r}; known: {list(REFERENCES)}")


REFERENCES = ("ik", "ik_plain", *TRACKERS, "planner")
"""The classical controllers that need no file (``marl-arms eval --kind ...``; ``planner`` needs the ``planner``
extra, OMPL)."""
