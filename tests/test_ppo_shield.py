"""trainers.ppo_shield: the targets are the filter's answer to the actor's mean, distillation pulls the mean there."""

from __future__ import annotations

import pytest
import torch

from trainers.config import TrainConfig, apply_overrides
from trainers.defaults import default_config
from trainers.ppo_shield import PPOShieldDistillation
from trainers.train import build_runner, seed_everything

TINY = ["num_envs=16", "runner.num_steps_per_env=8", "runner.actor.hidden_dims=[32, 32]",
        "runner.critic.hidden_dims=[32, 32]", "env.max_steps=8", "eval_episodes=4", "time_limit_minutes=0",
        "runner.torch_compile_mode=null", "compile_env=false", "close_start_share=1.0",
        "close_start_clearance=0.03", "runner.algorithm.class_name=trainers.ppo_shield:PPOShieldDistillation"]


def tiny_runner(*overrides: str):
    config = TrainConfig.from_dict(apply_overrides(default_config("mappo"), [*TINY, *overrides]))
    seed_everything(0)
    return build_runner(config, None, "cpu", 0)


def rollout(runner) -> None:
    """One rollout as rsl-rl's runner collects it (act, step, process)."""
    obs = runner.env.get_observations()
    with torch.inference_mode():
        for _ in range(runner.alg.storage.num_transitions_per_env):
            actions = runner.alg.act(obs)
            obs, rewards, dones, extras = runner.env.step(actions)
            runner.alg.process_env_step(obs, rewards, dones, extras)
        runner.alg.compute_returns(obs)


def test_targets_are_the_filters_answer_to_the_mean_action():
    runner = tiny_runner()
    alg, vec = runner.alg, runner.env
    assert isinstance(alg, PPOShieldDistillation)
    obs = vec.get_observations()
    with torch.inference_mode():
        alg.act(obs)
        mean = alg.actor(obs)  # the deterministic output: the distribution's mean
        expected, changed = vec.shield(mean)
    torch.testing.assert_close(alg.transition.shield_targets, expected)
    torch.testing.assert_close(alg.transition.shielded, changed)
    assert changed.any()  # close starts: the filter changes some rows


def test_distillation_pulls_the_mean_towards_the_targets():
    runner = tiny_runner("runner.algorithm.distill_epochs=20")
    alg = runner.alg
    rollout(runner)
    obs, targets = alg.storage.shielded_rows()
    assert len(targets) > 0
    with torch.no_grad():
        before = (alg._raw_actor(obs) - targets).pow(2).mean()
    loss = alg._distill()
    with torch.no_grad():
        after = (alg._raw_actor(obs) - targets).pow(2).mean()
    assert loss == pytest.approx(float(before), rel=1e-4)
    assert after < 0.5 * before
    alg.distill_epochs = 0
    assert alg._distill() == 0.0


def test_update_reports_the_distillation_and_the_shielded_share():
    runner = tiny_runner()
    rollout(runner)
    losses = runner.alg.update()
    assert losses["distill"] > 0.0
    assert 0.0 < losses["shielded_share"] < 1.0


@pytest.mark.parametrize("key, value", [("distill_epochs", -1), ("distill_epochs", 1.5), ("distill_epochs", True),
                                        ("shield_margin", -0.01), ("shield_margin", 0.5)])
def test_bad_distillation_settings_are_clear_errors(key, value):
    values = apply_overrides(default_config("mappo"), [*TINY])
    values["runner"]["algorithm"][key] = value
    with pytest.raises(ValueError, match=key):
        TrainConfig.from_dict(values)


def test_a_wider_shield_margin_changes_more_rows():
    vec = tiny_runner().env
    actions = torch.rand(vec.num_envs, 7, generator=torch.Generator().manual_seed(0)) * 2.0 - 1.0
    narrow, wide = vec.shield(actions)[1], vec.shield(actions, 0.03)[1]
    assert (narrow & ~wide).sum() == 0 and wide.sum() > narrow.sum()


def test_needs_the_filter_in_the_training_loop():
    with pytest.raises(ValueError, match="safety filter in the training loop"):
        tiny_runner("train_safety_filter=false", "safety_filter_weight=0.0")
