"""The OMPL planner (:mod:`marl_arms.control.planner`): collision-free executed paths within the limits and the speed
limit, goals reached, the straight segment (exact, reproducible), the time split and the planned-within-budget shares,
the missing-OMPL message, bad settings, the CLI's planner block."""

from __future__ import annotations

import json
import sys
from importlib.util import find_spec

import numpy as np
import pytest

from marl_arms.config import EnvConfig
from marl_arms.control import planner as planner_module
from marl_arms.control.planner import (
    OMPL_SEED,
    EpisodePlan,
    OMPLMissingError,
    PlannerSettings,
    PlanningController,
    ompl_seed,
    planned_within,
    time_parameterise,
)
from marl_arms.envs.parallel_env import AGENTS, DualArmParallelEnv
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER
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
def test_executed_paths_are_collision_free_within_limits_and_reach_the_goals() -> None:
    """Two episodes on the ParallelEnv: every step has clearance and self distances >= D (the env's own infos), stays
    inside the joint limits and the speed limit; the arms end at their IK goals."""
    controller = PlanningController(CONFIG, PlannerSettings(time_budget=0.5, simplify_time=0.1))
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
                                                 ({"resolution": 0.0}, "0.0"), ({"ik_restarts": 0}, "0")])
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
