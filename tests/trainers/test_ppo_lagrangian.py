"""trainers.ppo_lagrangian: λ's dual ascent, the cost GAE is rsl-rl's, settings are checked, a run learns λ."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from marl_arms.envs.simulator import OBS_DIM, STATE_DIM
from trainers.cli import main as cli_main
from trainers.config import TrainConfig, apply_overrides
from trainers.ppo_lagrangian import PPOLagrangian, dual_ascent
from trainers.presets import default_config
from trainers.train import build_runner, seed_everything, train

TINY = ["num_envs=16", "runner.num_steps_per_env=8", "runner.actor.hidden_dims=[32, 32]",
        "runner.critic.hidden_dims=[32, 32]", "env.max_steps=8", "eval_episodes=4", "time_limit_minutes=0",
        "runner.torch_compile_mode=null", "compile_env=false"]


def tiny_runner(*overrides: str, trainer: str = "mappo_lagrangian"):
    config = TrainConfig.from_dict(apply_overrides(default_config(trainer), [*TINY, *overrides]))
    seed_everything(0)
    return build_runner(config, None, "cpu", 0)


@pytest.mark.parametrize("trainer, width", [("mappo_lagrangian", STATE_DIM + OBS_DIM + 2),
                                            ("ippo_lagrangian", OBS_DIM + 2)])
def test_cost_critic_sees_what_the_critic_sees(trainer: str, width: int) -> None:
    """MAPPO-Lagrangian's cost critic is centralised (global state + policy input); IPPO-Lagrangian's is local."""
    alg = tiny_runner(trainer=trainer).alg
    assert isinstance(alg, PPOLagrangian)
    first = next(m for m in alg._raw_cost_critic.modules() if isinstance(m, torch.nn.Linear))
    assert first.in_features == width


def test_dual_ascent_rises_above_the_limit_and_falls_to_zero_below():
    assert dual_ascent(1.0, episode_cost=3.0, cost_limit=1.0, lr=0.5) == pytest.approx(2.0)
    assert dual_ascent(1.0, episode_cost=0.0, cost_limit=1.0, lr=0.5) == pytest.approx(0.5)
    assert dual_ascent(0.2, episode_cost=0.0, cost_limit=1.0, lr=0.5) == 0.0  # projected onto λ >= 0


def test_cost_returns_come_from_the_same_gae_as_the_rewards():
    runner = tiny_runner()
    alg = runner.alg
    assert isinstance(alg, PPOLagrangian)
    st, g = alg.storage, torch.Generator().manual_seed(1)
    obs = runner.env.get_observations()
    for step in range(st.num_transitions_per_env):  # a hand-built rollout: the costs are the rewards
        st.observations[step].copy_(obs)
        st.rewards[step] = st.costs[step] = torch.rand(st.num_envs, 1, generator=g)
        st.values[step] = st.cost_values[step] = torch.rand(st.num_envs, 1, generator=g)
        st.dones[step] = (torch.rand(st.num_envs, 1, generator=g) < 0.2).byte()
    alg.cost_critic.load_state_dict(alg.critic.state_dict())
    alg.lagrangian, alg._finished_costs = 0.0, []
    with torch.inference_mode():
        alg.compute_returns(obs)
    torch.testing.assert_close(st.cost_returns, st.returns)
    raw = st.returns - st.values  # rsl-rl normalises the reward advantages; the cost ones are only centred
    torch.testing.assert_close(st.cost_advantages, raw - raw.mean())
    torch.testing.assert_close(st.advantages, (raw - raw.mean()) / raw.std(), rtol=1e-4, atol=1e-5)


def test_combined_advantage_keeps_unit_scale_whatever_lambda():
    """At a large λ the combined advantage is (A − λ A_c) / (1 + λ) restandardised: the policy step does not shrink
    as 1 / (1 + λ) (which let the entropy bonus blow the action std up in a real run)."""
    runner = tiny_runner()
    alg, g = runner.alg, torch.Generator().manual_seed(2)
    st, obs = alg.storage, runner.env.get_observations()
    for step in range(st.num_transitions_per_env):
        st.observations[step].copy_(obs)
        st.rewards[step] = torch.rand(st.num_envs, 1, generator=g)
        st.costs[step] = (torch.rand(st.num_envs, 1, generator=g) < 0.05).float()
        st.values[step] = st.cost_values[step] = torch.zeros(st.num_envs, 1)
        st.dones[step] = torch.zeros(st.num_envs, 1, dtype=torch.uint8)
    alg.lagrangian, alg._finished_costs = 9.0, []
    with torch.inference_mode():
        alg.compute_returns(obs)
    assert float(st.advantages.std()) == pytest.approx(1.0, abs=1e-4)
    assert float(st.advantages.mean()) == pytest.approx(0.0, abs=1e-5)
    reward_adv = (st.returns - st.values - (st.returns - st.values).mean()) / (st.returns - st.values).std()
    expected = reward_adv - 9.0 * st.cost_advantages
    torch.testing.assert_close(st.advantages, (expected - expected.mean()) / expected.std(), rtol=1e-4, atol=1e-4)


def test_lambda_rises_when_episodes_cost_more_than_the_limit_and_falls_below():
    runner = tiny_runner("runner.algorithm.cost_limit=0.0", "runner.algorithm.lagrangian_init=0.0")
    costs = torch.ones(runner.env.num_envs)  # every step costs: far above a limit of 0
    step = runner.env.step

    def costly_step(actions):
        obs, rewards, dones, extras = step(actions)
        return obs, rewards, dones, {**extras, "costs": costs}

    runner.env.step = costly_step
    runner.learn(2, init_at_random_ep_len=False)
    assert runner.alg.lagrangian > 0.0 and runner.alg.last_episode_cost == pytest.approx(8.0)
    costs.zero_()
    runner.alg.cost_limit = 1.0
    risen = runner.alg.lagrangian
    runner.learn(2)
    assert runner.alg.lagrangian == pytest.approx(max(0.0, risen - 2 * 0.05 * 1.0))
    saved = runner.alg.save()
    assert saved["lagrangian"] == runner.alg.lagrangian and "cost_critic_state_dict" in saved


def test_lambda_stops_at_its_cap():
    assert dual_ascent(1.9, 10.0, 0.0, 0.05, upper=2.0) == 2.0
    assert dual_ascent(1.9, 10.0, 0.0, 0.05) == pytest.approx(2.4)
    assert dual_ascent(2.0, 0.0, 1.0, 0.05, upper=2.0) == pytest.approx(1.95)
    runner = tiny_runner("runner.algorithm.cost_limit=0.0", "runner.algorithm.lagrangian_init=0.0",
                         "runner.algorithm.lagrangian_max=0.3")
    step = runner.env.step
    runner.env.step = lambda actions: (lambda o, r, d, e: (o, r, d, {**e, "costs": torch.ones(runner.env.num_envs)}))(
        *step(actions))
    runner.learn(2, init_at_random_ep_len=False)  # uncapped: 2 steps of 0.05 · 8 would give λ = 0.8
    assert runner.alg.lagrangian == pytest.approx(0.3)


@pytest.mark.parametrize("key, value, message", [
    ("cost_limit", -1.0, "cost_limit must be a finite number >= 0"),
    ("lagrangian_lr", 0.0, "lagrangian_lr must be a finite number > 0"),
    ("lagrangian_init", float("nan"), "lagrangian_init"),
    ("lagrangian_max", 0.5, r"lagrangian_max must be >= lagrangian_init \(1.0\) or null, got 0.5"),
    ("lagrangian_max", -1.0, "lagrangian_max must be a finite number > 0 or null"),
])
def test_bad_lagrangian_settings_are_clear_errors(key, value, message):
    values = apply_overrides(default_config("mappo_lagrangian"), [f"runner.algorithm.{key}={value}"])
    with pytest.raises(ValueError, match=message):
        TrainConfig.from_dict(values)


def test_the_env_reports_the_shared_cost_per_agent_row():
    runner = tiny_runner()
    actions = torch.zeros(runner.env.num_envs, 7)
    _, _, _, extras = runner.env.step(actions)
    costs = extras["costs"].reshape(-1, 2)
    assert torch.equal(costs[:, 0], costs[:, 1]) and set(costs.unique().tolist()) <= {0.0, 1.0}
    assert isinstance(runner.env.get_observations(), TensorDict)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_constrained_trainer_collides_less_than_mappo_on_the_same_seed(tmp_path):
    """Cross task without any collision penalty in the reward: only the cost tells the constrained trainer."""
    no_penalty = [f"env.rewards.{k}.weight=0.0" for k in ("collision", "clearance_hinge", "clearance_barrier",
                                                            "self_collision")]
    cheap = ["num_envs=128", "iterations=20", "runner.algorithm.num_learning_epochs=2", "eval_episodes=0",
             "time_limit_minutes=0", "env.max_steps=40", "runner.num_steps_per_env=16",
             "runner.actor.hidden_dims=[64, 64]", "runner.critic.hidden_dims=[64, 64]",
             "runner.torch_compile_mode=null", "compile_env=false", "seed=3", "train_safety_filter=false",
             "safety_filter_weight=0.0", *no_penalty]
    costs = {}
    for trainer, extra in (("mappo", []), ("mappo_lagrangian", ["runner.algorithm.cost_limit=0.0",
                                                                "runner.algorithm.lagrangian_init=5.0"])):
        config = TrainConfig.from_dict(apply_overrides(default_config(trainer, "cross"), [*cheap, *extra]))
        seed_everything(config.seed)
        runner = build_runner(config, None, "cpu", config.seed)
        seen, step = [], runner.env.step

        def recording_step(actions, seen=seen, step=step):
            out = step(actions)
            seen.append(float(out[3]["costs"].mean()))
            return out

        runner.env.step = recording_step
        runner.learn(config.iterations, init_at_random_ep_len=True)
        costs[trainer] = sum(seen[-len(seen) // 3:]) / (len(seen) // 3)  # the last third of training
    assert costs["mappo_lagrangian"] < 0.5 * costs["mappo"], costs


def test_a_constrained_run_evaluates_with_the_cli(tmp_path):
    values = apply_overrides(default_config("mappo_lagrangian", "cross"), [*TINY, "iterations=1"])
    train(TrainConfig.from_dict(values), tmp_path, evaluate_after=False)
    assert cli_main(["eval", str(tmp_path), "--episodes", "2", "--json", str(tmp_path / "eval.json")]) == 0
    assert (tmp_path / "eval.json").is_file()
