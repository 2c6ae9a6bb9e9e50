"""rsl-rl adapters: shapes, agent-row <-> env mapping, time-outs, and a real OnPolicyRunner on each."""

from __future__ import annotations

import copy

import pytest
import torch
from rsl_rl.runners import OnPolicyRunner

from marl_arms.config import EnvConfig
from marl_arms.control.task_space import jacobian_map, task_actions
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.simulator import OBS_DIM, STATE_DIM
from trainers.rsl_rl_env import (
    JointVecEnv,
    MultiAgentVecEnv,
    agent_rows_to_env,
    agent_to_joint_actions,
    env_to_agent_rows,
    joint_to_agent_actions,
    repeat_per_agent,
)

NUM_ENVS, MAX_STEPS = 8, 6

TRAIN_CFG = {
    "num_steps_per_env": 4,
    "save_interval": 100,
    "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
    "logger": "tensorboard",
    "check_for_nan": True,
    "algorithm": {"class_name": "PPO", "num_learning_epochs": 1, "num_mini_batches": 2, "learning_rate": 1e-3},
    "actor": {"class_name": "MLPModel", "hidden_dims": [16], "activation": "elu", "obs_normalization": True,
              "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 0.5, "std_type": "scalar"}},
    "critic": {"class_name": "MLPModel", "hidden_dims": [16], "activation": "elu", "obs_normalization": True},
}


def _env(num_envs: int = NUM_ENVS, task: str = "reach") -> BatchedDualArmEnv:
    return BatchedDualArmEnv(EnvConfig(task=task, max_steps=MAX_STEPS), num_envs, seed=0)


def test_mapping_round_trips() -> None:
    x = torch.arange(NUM_ENVS * 2 * 7.0).reshape(NUM_ENVS, 2, 7)
    rows = env_to_agent_rows(x)
    assert rows.shape == (2 * NUM_ENVS, 7)
    torch.testing.assert_close(rows[3], x[1, 1])  # env-major: row 2e + i is env e, agent i
    torch.testing.assert_close(agent_rows_to_env(rows), x)
    torch.testing.assert_close(env_to_agent_rows(agent_rows_to_env(rows)), rows)
    torch.testing.assert_close(joint_to_agent_actions(agent_to_joint_actions(x)), x)
    torch.testing.assert_close(agent_to_joint_actions(x)[2, 7:], x[2, 1])
    torch.testing.assert_close(repeat_per_agent(torch.arange(3)), torch.tensor([0, 0, 1, 1, 2, 2]))


@pytest.mark.parametrize("critic, critic_dim", [("global", STATE_DIM + OBS_DIM + 2), ("local", OBS_DIM + 2)])
def test_multi_agent_shapes_and_rows(critic: str, critic_dim: int) -> None:
    env = _env()
    vec = MultiAgentVecEnv(env, critic=critic)
    obs = vec.get_observations()
    assert vec.num_envs == 2 * NUM_ENVS and vec.num_actions == 7
    assert obs["policy"].shape == (2 * NUM_ENVS, OBS_DIM + 2) and obs["critic"].shape == (2 * NUM_ENVS, critic_dim)
    torch.testing.assert_close(obs["policy"][1::2, -2:], torch.tensor([[0.0, 1.0]]).expand(NUM_ENVS, 2))
    torch.testing.assert_close(agent_rows_to_env(obs["policy"][:, :OBS_DIM]), env.observations())
    if critic == "global":
        torch.testing.assert_close(obs["critic"][0::2, :STATE_DIM], env.state())
    actions = torch.rand(2 * NUM_ENVS, 7) * 2 - 1
    reference = copy.deepcopy(env)
    obs, rewards, dones, extras = vec.step(actions)
    expected = reference.step(agent_rows_to_env(actions))
    assert rewards.shape == dones.shape == extras["time_outs"].shape == (2 * NUM_ENVS,)
    torch.testing.assert_close(agent_rows_to_env(rewards), expected.reward)  # per-agent rewards, env-major
    torch.testing.assert_close(agent_rows_to_env(obs["policy"][:, :OBS_DIM]), expected.observations)
    assert {"Metrics/pos_error_mm", "Metrics/collision_rate", "Metrics/clearance_mean_m"} <= set(extras["log"])
    assert all(f"Reward/{name}" in extras["log"] for name in env.rewards.names)


def test_multi_agent_time_outs_and_episode_length() -> None:
    vec = MultiAgentVecEnv(_env())
    vec.episode_length_buf = torch.randint(0, MAX_STEPS, (2 * NUM_ENVS,))  # what init_at_random_ep_len does
    buf = agent_rows_to_env(vec.episode_length_buf)
    torch.testing.assert_close(buf[:, 0], buf[:, 1])  # both agents of an env stay in step
    for _ in range(MAX_STEPS):
        _, _, dones, extras = vec.step(torch.zeros(2 * NUM_ENVS, 7))
        assert dones.dtype == torch.bool and dones.ndim == 1
        torch.testing.assert_close(dones, extras["time_outs"])  # only time-outs, never terminations
        pairs = agent_rows_to_env(dones)
        assert (pairs[:, 0] == pairs[:, 1]).all()
    assert agent_rows_to_env(vec.episode_length_buf).max() < MAX_STEPS


def test_joint_shapes() -> None:
    env = _env()
    vec = JointVecEnv(env)
    obs = vec.get_observations()
    assert vec.num_envs == NUM_ENVS and vec.num_actions == 14
    assert obs["policy"].shape == obs["critic"].shape == (NUM_ENVS, 2 * OBS_DIM)
    torch.testing.assert_close(obs["policy"], env.observations().reshape(NUM_ENVS, 2 * OBS_DIM))
    reference = copy.deepcopy(env)
    actions = torch.rand(NUM_ENVS, 14) * 2 - 1
    _, rewards, dones, extras = vec.step(actions)
    expected = reference.step(joint_to_agent_actions(actions))
    assert rewards.shape == dones.shape == extras["time_outs"].shape == (NUM_ENVS,)
    torch.testing.assert_close(rewards, expected.reward.sum(1))
    vec.episode_length_buf = torch.full((NUM_ENVS,), MAX_STEPS - 1)
    _, _, dones, extras = vec.step(actions)
    assert dones.all() and extras["time_outs"].all()


def test_bad_adapter_input() -> None:
    with pytest.raises(ValueError, match="critic"):
        MultiAgentVecEnv(_env(), critic="shared")
    with pytest.raises(ValueError, match="shape"):
        MultiAgentVecEnv(_env()).step(torch.zeros(NUM_ENVS, 14))
    with pytest.raises(ValueError, match="shape"):
        JointVecEnv(_env()).step(torch.zeros(2 * NUM_ENVS, 7))


@pytest.mark.parametrize("make", [
    lambda: MultiAgentVecEnv(_env()),
    lambda: MultiAgentVecEnv(_env(task="track"), critic="local"),
    lambda: JointVecEnv(_env()),
], ids=["mappo", "ippo_local_critic", "joint"])
def test_on_policy_runner_trains(make, tmp_path) -> None:
    vec = make()
    runner = OnPolicyRunner(vec, copy.deepcopy(TRAIN_CFG), log_dir=str(tmp_path), device="cpu")
    runner.learn(num_learning_iterations=2, init_at_random_ep_len=True)
    runner.learn(num_learning_iterations=1, init_at_random_ep_len=True)  # again, after inference-mode rollouts
    assert runner.current_learning_iteration >= 1
    for _ in range(MAX_STEPS):  # outside inference mode the env still steps and resets
        vec.step(torch.zeros(vec.num_envs, vec.num_actions))
    assert any(p.name.startswith("events") for p in tmp_path.iterdir())  # the logger wrote the extras
    assert torch.isfinite(next(runner.alg.actor.parameters())).all()


def _shielded_env(num_envs: int = 64) -> BatchedDualArmEnv:
    return BatchedDualArmEnv(EnvConfig(max_steps=MAX_STEPS), num_envs, seed=3, close_start_share=1.0,
                             close_start_clearance=0.03, safety_filter_margin=0.003)


@pytest.mark.parametrize("make, width", [(MultiAgentVecEnv, 7), (JointVecEnv, 14)], ids=["agent_rows", "joint"])
def test_shield_answers_what_the_step_then_applies_and_steps_nothing(make, width) -> None:
    """``shield`` is the in-the-loop filter's answer at the current state: stepping the same actions moves the joints
    by the shielded actions, and asking changes neither the state nor the step counter."""
    vec = make(_shielded_env())
    actions = torch.rand(vec.num_envs, width, generator=torch.Generator().manual_seed(0)) * 2.0 - 1.0
    q, t = vec.env.q.clone(), vec.env.t.clone()
    safe, changed = vec.shield(actions)
    assert safe.shape == actions.shape and changed.shape == (vec.num_envs,) and changed.dtype == torch.bool
    torch.testing.assert_close(vec.env.q, q)
    torch.testing.assert_close(vec.env.t, t)
    assert 0 < int(changed.sum()) < vec.num_envs  # close starts: some rows need the filter, others not
    torch.testing.assert_close(safe[~changed], actions[~changed])
    assert not torch.allclose(safe[changed], actions[changed])
    vec.step(actions)
    moved = (vec.env.q - q) / vec.env.config.max_joint_speed / vec.env.config.dt  # delta actions, in [-1, 1]
    rows = vec._from_env(moved, torch.zeros(vec.env.num_envs, dtype=torch.bool))[0]
    torch.testing.assert_close(rows[changed], safe[changed], atol=1e-5, rtol=0)


def test_shield_needs_the_filter_in_the_loop_and_a_row_shaped_action() -> None:
    with pytest.raises(ValueError, match="safety_filter_margin"):
        MultiAgentVecEnv(_env()).shield(torch.zeros(2 * NUM_ENVS, 7))
    vec = MultiAgentVecEnv(_shielded_env(8))
    with pytest.raises(ValueError, match=r"shape \(16, 7\)"):
        vec.shield(torch.zeros(8, 14))
    q = vec.env.q.clone()
    with pytest.raises(ValueError, match="margin must be a number in"):
        vec.shield(torch.zeros(16, 7), margin=-0.01)
    torch.testing.assert_close(vec.env.q, q)


def test_shield_answers_in_task_space_with_task_space_actions() -> None:
    """Task-space actions: the shielded actions ask for the joint steps the filter makes of the asked ones."""
    env = BatchedDualArmEnv(EnvConfig(max_steps=MAX_STEPS, action_mode="task"), 64, seed=3, close_start_share=1.0,
                            close_start_clearance=0.03, safety_filter_margin=0.003)
    vec = MultiAgentVecEnv(env)
    actions = torch.rand(vec.num_envs, 7, generator=torch.Generator().manual_seed(1)) * 2.0 - 1.0
    safe, changed = vec.shield(actions)
    assert 0 < int(changed.sum()) < vec.num_envs
    torch.testing.assert_close(safe[~changed], actions[~changed])
    asked = env._task_actions(env.q, vec._to_env(actions))
    filtered, _, env_changed = env.filter_actions(asked)
    got = env._task_actions(env.q, vec._to_env(safe))
    back = task_actions(jacobian_map(env.fk.jacobian(env.q), env._base_rot, env.config), filtered, env._scale)
    inside = env_changed & (back.abs().amax((-2, -1)) <= 1.0)  # where the mapped-back action needed no rescaling
    assert inside.any()
    torch.testing.assert_close(got[inside], filtered[inside], atol=1e-6, rtol=0)
    assert safe.abs().max() <= 1.0 + 1e-9
