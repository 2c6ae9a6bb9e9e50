"""trainers.ppo: the index_select storage yields rsl-rl's mini-batches; a bf16-trained checkpoint evaluates in fp32."""

from __future__ import annotations

import pytest
import torch
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from marl_arms.evaluation.episodes import evaluate
from trainers.config import TrainConfig, apply_overrides
from trainers.policy import build_actor, make_controller
from trainers.ppo import PPO, IndexSelectRolloutStorage
from trainers.presets import default_config
from trainers.runner import latest_checkpoint, safe_load_checkpoint
from trainers.train import build_runner, seed_everything, train

TINY = ["num_envs=16", "runner.num_steps_per_env=8", "runner.actor.hidden_dims=[32, 32]",
        "runner.critic.hidden_dims=[32, 32]", "env.max_steps=20", "eval_episodes=4", "time_limit_minutes=0",
        "runner.torch_compile_mode=null", "compile_env=false"]


def filled_storage(cls: type[RolloutStorage], steps: int = 3, envs: int = 5) -> RolloutStorage:
    """A storage of ``cls`` holding a seeded random rollout."""
    g = torch.Generator().manual_seed(0)
    obs = TensorDict({"policy": torch.zeros(envs, 4), "critic": torch.zeros(envs, 6)}, batch_size=[envs])
    storage = cls("rl", envs, steps, obs, [2])
    for _ in range(steps):
        t = RolloutStorage.Transition()
        t.observations = TensorDict({"policy": torch.rand(envs, 4, generator=g),
                                     "critic": torch.rand(envs, 6, generator=g)}, batch_size=[envs])
        t.actions, t.rewards, t.dones = torch.rand(envs, 2, generator=g), torch.rand(envs, generator=g), \
            torch.zeros(envs)
        t.values, t.actions_log_prob = torch.rand(envs, 1, generator=g), torch.rand(envs, generator=g)
        t.distribution_params = (torch.rand(envs, 2, generator=g), torch.rand(envs, 2, generator=g))
        storage.add_transition(t)
    storage.returns = torch.rand(steps, envs, 1, generator=g)
    storage.advantages = torch.rand(steps, envs, 1, generator=g)
    return storage


def test_index_select_storage_yields_rsl_rl_mini_batches():
    ours, theirs = filled_storage(IndexSelectRolloutStorage), filled_storage(RolloutStorage)
    torch.manual_seed(3)
    a = list(ours.mini_batch_generator(num_mini_batches=2, num_epochs=2))
    torch.manual_seed(3)
    b = list(theirs.mini_batch_generator(num_mini_batches=2, num_epochs=2))
    assert len(a) == len(b) == 4
    for x, y in zip(a, b):
        for key in ("policy", "critic"):
            assert torch.equal(x.observations[key], y.observations[key])
        for name in ("actions", "values", "advantages", "returns", "old_actions_log_prob"):
            assert torch.equal(getattr(x, name), getattr(y, name)), name
        assert all(torch.equal(p, q) for p, q in zip(x.old_distribution_params, y.old_distribution_params))
    with pytest.raises(ValueError, match="num_mini_batches"):
        next(ours.mini_batch_generator(num_mini_batches=0))


def test_ppo_subclass_updates_exactly_as_rsl_rl_ppo():
    params = {}
    for class_name in ("PPO", "trainers.ppo:PPO"):
        config = TrainConfig.from_dict(apply_overrides(default_config(), [
            *TINY, f"runner.algorithm.class_name={class_name}", "runner.algorithm.use_mixed_precision=false"]))
        seed_everything(0)
        runner = build_runner(config, None, "cpu", 0)
        assert isinstance(runner.alg, PPO) == (class_name != "PPO")
        runner.learn(2, init_at_random_ep_len=True)
        params[class_name] = [p.detach().clone() for p in runner.alg.actor.parameters()]
    assert all(torch.equal(p, q) for p, q in zip(params["PPO"], params["trainers.ppo:PPO"]))


def test_bf16_checkpoint_loads_and_evaluates_in_fp32(tmp_path):
    config = TrainConfig.from_dict(apply_overrides(default_config(), [*TINY, "iterations=2",
                                                                      "runner.algorithm.use_mixed_precision=true"]))
    train(config, tmp_path, evaluate_after=False)
    checkpoint = safe_load_checkpoint(latest_checkpoint(tmp_path))
    assert all(v.dtype in (torch.float32, torch.int64) for v in checkpoint["actor_state_dict"].values())
    actor = build_actor(config)
    actor.load_state_dict(checkpoint["actor_state_dict"])
    metrics = evaluate(make_controller(actor, "mappo"), config.env_config(), episodes=4, seed=config.eval.seed)
    assert metrics["episodes"] == 4 and metrics["pos_error_mm_mean"] > 0
