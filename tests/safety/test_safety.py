"""The safety filter: it leaves safe steps alone, never steps into a collision, and refuses bad settings."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.envs.simulator import Episode
from marl_arms.evaluation.episodes import evaluate
from marl_arms.safety.filter import FilteredController, SafetyFilter, evaluate_with_filter


def bang_bang(seed: int):
    """A reckless controller: every joint at full speed in a random direction, redrawn each step."""
    rng = np.random.default_rng(seed)
    return lambda obs, state: np.sign(rng.normal(size=(len(obs), 2, 7)))


@pytest.mark.parametrize("action_mode", ["delta", "absolute", "task"])
def test_filter_removes_every_collision_of_a_reckless_controller(action_mode: str) -> None:
    config = EnvConfig(max_steps=30, action_mode=action_mode)
    episodes = 20 if action_mode == "task" else 60  # the task mode's per-step Jacobian is the slow part
    plain = evaluate(bang_bang(0), config, episodes, seed=0)
    filtered = evaluate_with_filter(bang_bang(0), config, episodes, seed=0, margin=0.003)
    assert plain["collision_rate"] > 0.0 and plain["self_collision_rate"] > 0.0  # the test has teeth
    assert filtered["collision_rate"] == 0.0 and filtered["self_collision_rate"] == 0.0
    assert filtered["min_clearance_m"] >= config.collision_threshold
    assert 0.0 < filtered["safety_filter_interventions"] < 1.0


def test_safe_steps_pass_unchanged() -> None:
    env = DualArmParallelEnv(EnvConfig())
    env.reset(seed=1)
    assert env.sim.clearance > 0.1
    q = env.sim.q[None]
    actions = np.full((1, 2, 7), 0.01)
    out, intervened = SafetyFilter(env.config)(q, actions)
    assert not intervened[0]
    np.testing.assert_array_equal(out, actions)


def test_filtered_step_keeps_the_margin_or_does_not_close_in() -> None:
    config = EnvConfig(max_steps=5)
    shield = SafetyFilter(config, margin=0.003)
    starts = BatchedDualArmEnv(config, 64, dtype=torch.float64, seed=2, close_start_share=1.0,
                               close_start_clearance=0.04).q.numpy()  # arms 2-4 cm apart
    rng = np.random.default_rng(4)
    env = DualArmParallelEnv(config)
    checked = 0
    for q0 in starts:
        env.reset(options={"episode": Episode(q0, np.repeat(q0[None], config.max_steps + 1, 0))})
        q, actions = q0[None], np.sign(rng.normal(size=(1, 2, 7)))
        _, before, _ = shield._geometry(torch.as_tensor(q))
        _, after, _ = shield._geometry(torch.as_tensor(shield.next_q(q, actions)))
        if after[0] >= min(config.collision_threshold + 0.003, float(before[0])):
            continue  # the step is safe anyway
        out, intervened = shield(q, actions)
        assert intervened[0]
        env.step({"arm_0": out[0, 0], "arm_1": out[0, 1]})
        required = min(config.collision_threshold + 0.003, float(before[0]))
        assert env.sim.clearance >= required - 1e-6  # coal, the referee, agrees with the filter's kernels
        checked += 1
    assert checked >= 10


def test_filtered_controller_counts_interventions() -> None:
    config = EnvConfig(max_steps=10)
    controller = FilteredController(bang_bang(1), config)
    evaluate(controller, config, 20, seed=0)
    assert controller.steps == 200 and 0 < controller.interventions < 200
    assert controller.intervention_rate == controller.interventions / 200


@pytest.mark.parametrize("kwargs, message", [
    ({"margin": -0.01}, r"margin must be a number in \[0, 0.1\] m, got -0.01"),
    ({"margin": "wide"}, "margin must be a number"),
    ({"levels": (1.0, 0.5)}, r"levels must be numbers in \[-1, 1\] including 1 and 0, got \[1.0, 0.5\]"),
    ({"levels": (1.0, 2.0, 0.0)}, "levels must be numbers in"),
    ({"levels": (1.0, -1.5, 0.0)}, "levels must be numbers in"),
])
def test_bad_settings_are_refused(kwargs, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SafetyFilter(EnvConfig(), **kwargs)


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match=r"shape \(E, 2, 7\)"):
        SafetyFilter(EnvConfig())(np.zeros((3, 2, 7)), np.zeros((3, 14)))


def test_torque_driven_arms_are_refused_by_every_filter() -> None:
    """The filter projects one kinematic step: under ``dynamics: torque`` its guarantee would not hold."""
    config = EnvConfig(dynamics="torque", observe_joint_motion=True)
    message = "the safety filter projects one kinematic step and needs dynamics 'kinematic', got 'torque'"
    with pytest.raises(ValueError, match=message):
        SafetyFilter(config)
    with pytest.raises(ValueError, match=message):
        BatchedDualArmEnv(config, 2, safety_filter_margin=0.003)
    env = BatchedDualArmEnv(config, 2)
    q = env.q.clone()
    with pytest.raises(ValueError, match=message):
        env.shield_actions(torch.zeros(2, 2, 7))
    assert torch.equal(env.q, q)
