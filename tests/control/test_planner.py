"""The OMPL planner (:mod:`marl_arms.control.planner`): collision-free executed paths within the limits and the speed
limit, goals reached, the straight segment (exact, reproducible), the time split and the planned-within-budget shares,
the missing-OMPL message, bad settings, the CLI's planner block; obstacles read from hand-built states: a static
sphere on the straight segment is planned around (coal's distances), a far one changes nothing, a goal inside one is
not planned, moving obstacles are left out unless their snapshot is asked for."""

from __future__ import annotations

import dataclasses
import json
import sys
from importlib.util import find_spec

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.control import planner as planner_module
from marl_arms.control.controllers import split_state
from marl_arms.control.planner import (
    OMPL_SEED,
    EpisodePlan,
    OMPLMissingError,
    PlannerSettings,
    PlanningController,
    format_planner,
    ompl_seed,
    planned_within,
    state_obstacles,
    time_parameterise,
)
from marl_arms.envs.layout_spec import (
    OBSTACLE_STATE_SLOTS,
    STATE_JOINTS,
    STATE_TARGETS,
    obstacle_slots,
    obstacles_from_state,
    state_dim,
)
from marl_arms.envs.parallel_env import AGENTS, DualArmParallelEnv
from marl_arms.evaluation.episodes import run_episodes
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics
from marl_arms.robot.obstacle_distance import CoalObstacleChecker, link_segments
from trainers.cli import main

needs_ompl = pytest.mark.skipif(find_spec("ompl") is None, reason="needs OMPL (the planner extra)")
CONFIG = EnvConfig(max_steps=80)


def test_time_parameterisation_keeps_every_joint_within_the_step() -> None:
    """Waypoints end at the goal, no joint moves more than the step, a straight piece moves exactly the step."""
    rng = np.random.default_rng(0)
    path = np.cumsum(rng.normal(size=(6, 14)), 0)
    waypoints = time_parameterise(path, 0.05)
    steps = np.abs(np.diff(np.concatenate([path[:1], waypoints]), axis=0)).max(-1)
    assert steps.max() <= 0.05 + 1e-12
    np.testing.assert_allclose(waypoints[-1], path[-1])
    line = time_parameterise(np.array([[0.0, 0.0], [1.0, 0.5]]), 0.1)
    assert len(line) == 10 and np.allclose(np.abs(np.diff(line[:, 0])), 0.1)


@needs_ompl
def test_an_episode_played_again_is_planned_again() -> None:
    """``marl-arms eval --render`` plays the evaluation's first episodes again with the same controller: the same
    targets at a new start must plan again, not go on from the end of the last plan (which drove the arms straight
    through each other in the GIF)."""
    controller = PlanningController(CONFIG, PlannerSettings(time_budget=5.0, simplify_time=0.1))  # a wall-clock bound
    first, again = (run_episodes(controller, CONFIG, 1, seed=10_000) for _ in range(2))
    assert len(controller.plans) == 2
    for field in ("final_error", "min_clearance", "collided", "self_collided", "motion"):
        np.testing.assert_array_equal(getattr(again, field), getattr(first, field), err_msg=field)
    assert first.final_error.max() < 1e-3 and not first.collided.any()


@needs_ompl
def test_executed_paths_are_collision_free_within_limits_and_reach_the_goals() -> None:
    """Two episodes on the ParallelEnv: every step has clearance and self distances >= D (the env's own infos), stays
    inside the joint limits and the speed limit; the arms end at their IK goals."""
    controller = PlanningController(CONFIG, PlannerSettings(time_budget=5.0, simplify_time=0.1))  # a wall-clock bound
    max_step = CONFIG.max_joint_speed * CONFIG.dt
    d = CONFIG.collision_threshold
    for seed in (10_000, 10_001):
        env = DualArmParallelEnv(CONFIG)
        env.reset(seed=seed)
        for _ in range(CONFIG.max_steps):
            q_before = env.sim.q.copy()
            actions = controller(env.sim.observations()[None], env.state()[None])[0]
            infos = env.step({a: actions[i] for i, a in enumerate(AGENTS)})[4]
            for a in AGENTS:
                assert not infos[a]["collision"] and not infos[a]["self_collision"]
                assert infos[a]["clearance"] >= d and infos[a]["self_distance"] >= d
                assert infos[a]["joints_clipped"] == 0
            assert np.abs(env.sim.q - q_before).max() <= max_step + 1e-9
            assert (env.sim.q >= JOINT_LOWER - 1e-12).all() and (env.sim.q <= JOINT_UPPER + 1e-12).all()
        plan = controller.plans[-1]
        assert plan.planned and plan.steps <= CONFIG.max_steps and plan.validity_calls > 0
        assert max(infos[a]["pos_error"] for a in AGENTS) < 1e-3
    summary = controller.summary()
    assert summary["episodes"] == 2 and summary["planned_share"] == 1.0 and summary["fits_horizon_share"] == 1.0
    for plan in controller.plans:
        assert plan.planning_ms == pytest.approx(plan.solve_ms + plan.simplify_ms)
        assert plan.simplify_ms == 0.0 or not plan.direct


def plan_of(solve_ms: float, planned: bool = True) -> EpisodePlan:
    """An episode's record with only the fields :func:`planned_within` reads set."""
    return EpisodePlan(planned, solve_ms, solve_ms, 0.0, False, 0.0, 1.0, 10, 0, 0.004, np.zeros((10, 2, 7)))


def test_planned_within_counts_exact_paths_solved_in_each_budget_up_to_the_run_budget() -> None:
    """Shares at 1 s, 10 s (up to the budget) and the budget itself; an unplanned episode never counts."""
    plans = [plan_of(300.0), plan_of(1000.0), plan_of(4000.0), plan_of(9000.0), plan_of(500.0, planned=False)]
    assert planned_within(plans, 10.0) == {"planned_within_1s_share": 0.4, "planned_within_10s_share": 0.8}
    assert planned_within(plans, 5.0) == {"planned_within_1s_share": 0.4, "planned_within_5s_share": 0.6}
    assert planned_within(plans, 0.5) == {"planned_within_0.5s_share": 0.2}


@needs_ompl
def test_a_valid_straight_segment_is_the_path_exactly_and_reproducibly() -> None:
    """Start and goal a small joint move apart: the straight segment is the plan (no search, no simplification),
    the same in two planners; without the shortcut RRT-Connect searches and still ends at the goal."""
    env = DualArmParallelEnv(CONFIG)
    env.reset(seed=10_000)
    start = env.sim.q.copy()
    goal = start.copy()
    goal[0, 1] += 0.2
    goal[1, 3] -= 0.1
    first, second = (PlanningController(CONFIG).plan(start, goal) for _ in range(2))
    assert first.direct and first.planned and first.simplify_ms == 0.0
    assert first.path_length == pytest.approx(np.linalg.norm(goal - start))
    np.testing.assert_array_equal(first.waypoints, second.waypoints)
    assert first.steps == second.steps == int(np.ceil(0.2 / (CONFIG.max_joint_speed * CONFIG.dt) - 1e-9))
    searching = PlanningController(CONFIG, PlannerSettings(simplify_time=0.05))
    searching.direct_first = False
    searched = searching.plan(start, goal)
    assert searched.planned and not searched.direct
    np.testing.assert_allclose(searched.waypoints[-1], goal, atol=1e-9)
    assert ompl_seed() == OMPL_SEED  # the first planner of this process set OMPL's seed


def test_missing_ompl_names_the_install_command(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without OMPL the module imports (it did above) and building the planner says how to install it."""
    for name in ("ompl", "ompl.base", "ompl.geometric", "ompl.util"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(OMPLMissingError, match=r'pip install -e "\.\[planner\]"') as raised:
        PlanningController(CONFIG)
    assert isinstance(raised.value, ImportError) and isinstance(raised.value, ValueError)
    assert planner_module.INSTALL_HINT in str(raised.value)


@pytest.mark.parametrize(("settings", "named"), [({"time_budget": -1.0}, "-1.0"), ({"margin": -0.002}, "-0.002"),
                                                 ({"resolution": 0.0}, "0.0"), ({"ik_restarts": 0}, "0"),
                                                 ({"moving_snapshot": "yes"}, "yes")])
def test_bad_settings_are_clear_value_errors(settings: dict, named: str) -> None:
    name = next(iter(settings))
    with pytest.raises(ValueError, match=rf"{name}.*{named}"):
        PlannerSettings(**settings)


@needs_ompl
def test_moving_targets_and_other_action_modes_are_refused() -> None:
    with pytest.raises(ValueError, match="track"):
        PlanningController(EnvConfig(task="track"))
    with pytest.raises(ValueError, match="absolute"):
        PlanningController(EnvConfig(action_mode="absolute"))


@needs_ompl
def test_cli_eval_writes_the_planner_block(tmp_path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "planner.json"
    args = ["eval", "--kind", "planner", "--episodes", "1", "--max-steps", "60", "--planner-time", "0.5"]
    assert main([*args, "--json", str(out)]) == 0
    block = json.loads(out.read_text())["planner"]
    assert block["episodes"] == 1 and block["time_budget_s"] == 0.5
    assert {"planned_share", "fits_horizon_share", "planning_ms_median", "planning_ms_p95", "solve_ms_median",
            "solve_ms_p95", "simplify_ms_median", "simplify_ms_p95", "direct_share", "planned_within_0.5s_share",
            "path_length_rad_median"} <= set(block)
    assert "planned_within_1s_share" not in block  # a 1 s budget was not tried
    assert block["planned_within_0.5s_share"] <= block["planned_share"]
    assert "Info:" not in capsys.readouterr().out
    assert main(["eval", "--kind", "planner", "--episodes", "1", "--planner-time", "-1"]) == 2
    assert "-1" in capsys.readouterr().err
    assert main(["eval", "--kind", "ik", "--episodes", "1", "--planner-time", "1"]) == 2


# ------------------------------------------------------------------------------------------------ obstacles
STATIC = EnvConfig(max_steps=80, obstacles={"static_kinds": ["sphere"]})
MOVING = EnvConfig(max_steps=80, obstacles={"static_kinds": [], "moving_kinds": ["sphere"], "moving_motions": ["pass"]})
START = np.array([[-0.5, 0.3, 0.0, 0.8, 0.0, 0.0, 0.0], [0.0, 0.3, 0.0, 0.8, 0.0, 0.0, 0.0]])
GOAL = START + np.array([[1.0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 0]])
"""Arm 0 turns 1 rad about its first joint, arm 1 stays: well apart (slack 70 mm), so only an obstacle blocks."""
SETTINGS = PlannerSettings(time_budget=10.0, simplify_time=0.1, resolution=0.002)
"""A finer edge check than the default 0.005, so that the waypoints between checked states keep the bound too; a
budget of 10 s, not the default 1 s: these searches take well under 1 s on a free core, but the budget is wall-clock
and a loaded one (two pytest-xdist workers on one core beside other work) once ran out of it."""


def frames_of(q: np.ndarray, config: EnvConfig) -> np.ndarray:
    """World frames of configurations (K, 2, 7). Shape: (K, 2, 8, 4, 4)."""
    return forward_kinematics(torch.as_tensor(q), torch.as_tensor(config.resolved_base_poses())).numpy()


def hand_centre(q: np.ndarray, config: EnvConfig) -> np.ndarray:
    """The middle of arm 0's hand link axis at ``q`` (2, 7). Shape: (3,)."""
    fk = PlanningController(config).check.geometry.fk
    starts, ends = link_segments(fk, torch.as_tensor(q)[None])
    return (0.5 * (starts[0, 0, 2] + ends[0, 0, 2])).numpy()


def state_of(config: EnvConfig, q: np.ndarray, goal: np.ndarray, spheres: list[tuple[np.ndarray, float]]
             ) -> np.ndarray:
    """A global state built by hand: joints ``q``, targets at ``goal``'s end effectors, and one sphere per obstacle
    slot (centre, radius; velocity zero); the slots the planner does not read stay zero. Shape: (state_dim,)."""
    state = np.zeros(state_dim(config))
    state[STATE_JOINTS:STATE_JOINTS + 14] = q.reshape(-1)
    state[STATE_TARGETS:STATE_TARGETS + 6] = frames_of(goal, config)[:, -1, :3, 3].reshape(-1)
    first = obstacle_slots(config)[1]
    for k, (centre, radius) in enumerate(spheres):
        state[first + OBSTACLE_STATE_SLOTS * k:first + OBSTACLE_STATE_SLOTS * (k + 1)] = [*centre, *centre, radius,
                                                                                          0.0, 0.0, 0.0]
    return state


def run_first_step(controller: PlanningController, state: np.ndarray) -> tuple[EpisodePlan, np.ndarray]:
    """The controller's first step on one hand-built state: its plan and its action. Shapes: -, (2, 7)."""
    actions = controller(np.zeros((1, 2, 38)), state[None])
    return controller.plans[-1], actions[0]


def coal_distances(config: EnvConfig, q: np.ndarray, state: np.ndarray) -> np.ndarray:
    """coal's smallest link-obstacle distance of each configuration (K, 2, 7) to the state's obstacles. Shape: (K,)."""
    checker = CoalObstacleChecker(config.link_radii, state_obstacles(state, config).episode(0))
    return np.array([checker.distances(f).min() for f in frames_of(q, config)])


@needs_ompl
def test_a_static_sphere_on_the_straight_segment_is_planned_around() -> None:
    """A sphere on arm 0's hand halfway along the straight segment: the segment comes within D of it (coal), the plan
    searches around it, and every waypoint from the start to the goal keeps D + margin to it (coal)."""
    sphere = hand_centre(0.5 * (START + GOAL), STATIC)
    state = state_of(STATIC, START, GOAL, [(sphere, 0.04)])
    starts, ends, radii, velocities = obstacles_from_state(state, STATIC)
    np.testing.assert_array_equal(starts[0], sphere)  # the layout the planner reads
    assert radii[0] == 0.04 and (ends[0] == sphere).all() and (velocities == 0).all()
    controller = PlanningController(STATIC, SETTINGS)
    plan, _ = run_first_step(controller, state)
    assert plan.planned and not plan.direct and plan.obstacle_blocked
    assert plan.obstacles == plan.checked_obstacles == 1
    goal = plan.waypoints[-1]
    assert plan.goal_obstacle_clearance > STATIC.collision_threshold
    bound = STATIC.collision_threshold + plan.margin
    assert plan.margin == SETTINGS.margin
    executed = np.concatenate([START[None], plan.waypoints])
    assert coal_distances(STATIC, executed, state).min() >= bound
    straight = START + np.linspace(0.0, 1.0, 41)[:, None, None] * (goal - START)
    assert coal_distances(STATIC, straight, state).min() < STATIC.collision_threshold
    assert np.abs(np.diff(executed, axis=0)).max() <= STATIC.max_joint_speed * STATIC.dt + 1e-12
    summary = controller.summary()
    assert summary["obstacle_episodes"] == summary["obstacle_checked_episodes"] == 1
    assert summary["obstacle_blocked_share"] == 1.0 and summary["goal_in_obstacle_share"] == 0.0
    assert summary["moving_snapshot"] is False and summary["direct_share"] == 0.0
    assert "blocked by obstacle" in format_planner(summary)


@needs_ompl
def test_without_an_obstacle_on_it_the_straight_segment_is_the_path_as_without_obstacles() -> None:
    """A sphere far from both arms changes nothing: the straight segment, the same waypoints as a config without
    obstacles, whose plan and summary carry no obstacle figures."""
    far = state_of(STATIC, START, GOAL, [(np.array([1.5, 1.5, 1.5]), 0.04)])
    with_far, _ = run_first_step(PlanningController(STATIC, SETTINGS), far)
    plain = PlanningController(EnvConfig(max_steps=80), SETTINGS)
    none, _ = run_first_step(plain, far[:state_dim(plain.config)])
    for plan in (with_far, none):
        assert plan.planned and plan.direct and not plan.obstacle_blocked and plan.simplify_ms == 0.0
    np.testing.assert_array_equal(with_far.waypoints, none.waypoints)
    assert with_far.checked_obstacles == 1 and with_far.goal_obstacle_clearance > 1.0
    assert none.obstacles == none.checked_obstacles == 0 and none.goal_obstacle_clearance == np.inf
    assert "obstacle_episodes" not in plain.summary() and "obstacle" not in format_planner(plain.summary())


@needs_ompl
def test_a_goal_inside_an_obstacle_is_not_planned_and_moving_ones_are_left_out_unless_snapshot() -> None:
    """The IK does not see obstacles: a static sphere on the goal's hand leaves the episode unplanned (the start
    held, the goal's clearance recorded). The same sphere as a moving obstacle is left out of the check (the straight
    segment is the path); with ``moving_snapshot`` its place at the first step counts, and blocks the goal."""
    sphere = [(hand_centre(GOAL, STATIC), 0.04)]
    one_retry = dataclasses.replace(SETTINGS, goal_retries=1)  # every retry reaches the same target: one shows it
    static = PlanningController(STATIC, one_retry)
    plan, action = run_first_step(static, state_of(STATIC, START, GOAL, sphere))
    assert not plan.planned and plan.steps == 0 and plan.validity_calls == 0 and not plan.obstacle_blocked
    assert plan.goal_obstacle_clearance < STATIC.collision_threshold and plan.margin < 0
    np.testing.assert_array_equal(action, 0.0)  # holds the start
    assert static.summary()["goal_in_obstacle_share"] == 1.0 and static.summary()["planned_share"] == 0.0
    moving_state = state_of(MOVING, START, GOAL, sphere)
    ignored, _ = run_first_step(PlanningController(MOVING, SETTINGS), moving_state)
    assert ignored.planned and ignored.direct and ignored.obstacles == 1 and ignored.checked_obstacles == 0
    assert ignored.goal_obstacle_clearance == np.inf
    snapshot = PlanningController(MOVING, dataclasses.replace(one_retry, moving_snapshot=True))
    seen, _ = run_first_step(snapshot, moving_state)
    assert not seen.planned and seen.checked_obstacles == 1
    assert seen.goal_obstacle_clearance < MOVING.collision_threshold
    assert snapshot.summary()["moving_snapshot"] is True


@needs_ompl
def test_obstacles_of_another_layout_are_refused() -> None:
    """Two slots for a one-slot config, or two episodes at once: a ``ValueError`` naming the counts."""
    state = state_of(STATIC, START, GOAL, [(np.zeros(3), 0.04)])
    two = EnvConfig(obstacles={"static_kinds": ["sphere", "sphere"]})
    both = state_obstacles(state_of(two, START, GOAL, [(np.zeros(3), 0.04)] * 2), two)
    controller = PlanningController(STATIC, SETTINGS)
    with pytest.raises(ValueError, match="1 obstacle slot.*got 2"):
        controller.checked_obstacles(both)
    one = state_obstacles(state, STATIC)
    pair = type(one)(one.kinds, one.starts.repeat(2, 1, 1), one.ends.repeat(2, 1, 1), one.radii.repeat(2, 1))
    with pytest.raises(ValueError, match="one episode at a time"):
        controller.checked_obstacles(pair)


@needs_ompl
def test_a_goal_whose_elbow_sits_in_an_obstacle_is_solved_again_clear_of_it() -> None:
    """The IK ignores obstacles, so its goal may put a link into one; a sphere on arm 0's elbow at the goal is
    avoided by a goal from other restart seeds, reaching the same targets."""
    fk = PlanningController(STATIC).check.geometry.fk
    starts, ends = link_segments(fk, torch.as_tensor(GOAL)[None])
    elbow = ends[0, 0, 0].numpy()  # the end of arm 0's upper arm
    controller = PlanningController(STATIC, SETTINGS)
    state = state_of(STATIC, START, GOAL, [(elbow, 0.02)])
    retried = controller.goal_clear_of(state_obstacles(state, STATIC), split_state(state[None])[0][0], START,
                                       GOAL.copy())
    assert not np.allclose(retried, GOAL)
    controller.check.obstacles = controller.checked_obstacles(state_obstacles(state, STATIC))
    assert controller.check.obstacle_clearance(retried) >= STATIC.collision_threshold + SETTINGS.margin
    assert controller.check.obstacle_clearance(GOAL) < STATIC.collision_threshold
    hands = lambda q: link_segments(fk, torch.as_tensor(q)[None])[1][0, :, 2].numpy()  # noqa: E731
    np.testing.assert_allclose(hands(retried), hands(GOAL), atol=2e-3)  # the same targets reached
