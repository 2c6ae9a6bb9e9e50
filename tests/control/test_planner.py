"""The OMPL planner (:mod:`marl_arms.control.planner`): collision-free executed paths within the limits and the speed
limit, goals reached, the missing-OMPL message, bad settings, the CLI's planner block."""

from __future__ import annotations

import json
import sys
from importlib.util import find_spec

import numpy as np
import pytest

from marl_arms.config import EnvConfig
from marl_arms.control import planner as planner_module
from marl_arms.control.planner import OMPLMissingError, PlannerSettings, PlanningController, time_parameterise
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
    assert {"planned_share", "fits_horizon_share", "planning_ms_median", "planning_ms_p95",
            "path_length_rad_median"} <= set(block)
    assert "Info:" not in capsys.readouterr().out
    assert main(["eval", "--kind", "planner", "--episodes", "1", "--planner-time", "-1"]) == 2
    assert "-1" in capsys.readouterr().err
    assert main(["eval", "--kind", "ik", "--episodes", "1", "--planner-time", "1"]) == 2
