"""trainers.schedules and the entropy schedule of trainers.ppo.PPO: the bonus each update uses, resume, bad settings."""

from __future__ import annotations

import pytest

from trainers.config import TrainConfig, apply_overrides
from trainers.defaults import default_config
from trainers.schedules import linear_schedule
from trainers.train import build_runner, seed_everything

TINY = ["num_envs=16", "runner.num_steps_per_env=8", "runner.actor.hidden_dims=[32, 32]",
        "runner.critic.hidden_dims=[32, 32]", "env.max_steps=20", "eval_episodes=4", "time_limit_minutes=0",
        "runner.torch_compile_mode=null", "compile_env=false", "runner.algorithm.use_mixed_precision=false"]
SCHEDULE = ["runner.algorithm.entropy_coef=0.01", "runner.algorithm.entropy_coef_final=0.002",
            "runner.algorithm.entropy_decay_updates=2"]


def test_linear_schedule_starts_decays_and_holds():
    assert [linear_schedule(i, 0.01, 0.002, 4) for i in range(6)] == pytest.approx(
        [0.01, 0.008, 0.006, 0.004, 0.002, 0.002])
    assert linear_schedule(0, 0.01, 0.002, 0) == 0.002


@pytest.mark.parametrize("trainer", ["mappo", "mappo_shield", "mappo_lagrangian"])
def test_each_update_uses_the_scheduled_bonus_and_a_checkpoint_keeps_the_count(trainer):
    config = TrainConfig.from_dict(apply_overrides(default_config(trainer=trainer), [*TINY, *SCHEDULE]))
    seed_everything(0)
    runner = build_runner(config, None, "cpu", 0)
    used = []
    for _ in range(3):
        runner.learn(1, init_at_random_ep_len=True)
        used.append(runner.alg.entropy_coef)
    assert used == pytest.approx([0.01, 0.006, 0.002])
    saved = runner.alg.save()
    fresh = build_runner(config, None, "cpu", 0)
    assert fresh.alg.load(saved | {"iter": 2}, None, True)
    assert fresh.alg.updates_done == 3 and fresh.alg.scheduled_entropy_coef() == pytest.approx(0.002)


def test_without_a_schedule_the_bonus_is_rsl_rls_constant():
    config = TrainConfig.from_dict(apply_overrides(default_config(), [*TINY, "runner.algorithm.entropy_coef=0.004"]))
    runner = build_runner(config, None, "cpu", 0)
    runner.learn(2, init_at_random_ep_len=True)
    assert runner.alg.entropy_coef == 0.004 and runner.alg.updates_done == 2


@pytest.mark.parametrize("overrides, match", [
    (["runner.algorithm.entropy_decay_updates=100"], "entropy_coef_final is null"),
    (["runner.algorithm.entropy_coef_final=0.002"], "entropy_decay_updates must be an integer >= 1"),
    (["runner.algorithm.entropy_coef_final=-0.1", "runner.algorithm.entropy_decay_updates=10"],
     "entropy_coef_final must be a finite number >= 0, got -0.1"),
    (["runner.algorithm.entropy_coef=-1.0"], "entropy_coef must be a finite number >= 0, got -1.0"),
])
def test_bad_schedule_settings_are_clear_errors(overrides, match):
    with pytest.raises(ValueError, match=match):
        TrainConfig.from_dict(apply_overrides(default_config(trainer="mappo_shield"), overrides))
