"""trainers.ppo_shield: the targets are the filter's answer to the actor's mean, distillation pulls the mean there."""

from __future__ import annotations

import pytest
import torch

from trainers.config import TrainConfig, apply_overrides
from trainers.ppo_shield import PPOShieldDistillation
from trainers.presets import default_config
from trainers.train import build_runner, seed_everything

TINY = ["num_envs=16", "runner.num_steps_per_env=8", "runner.actor.hidden_dims=[32, 32]",
        "runner.critic.hidden_dims=[32, 32]", "env.max_steps=8", "eval_episodes=4", "time_limit_minutes=0",
        "runner.torch_compile_mode=null", "compile_env=false", "close_start_share=1.0",
        "close_start_clearance=0.03"]


def tiny_runner(*overrides: str):
    config = TrainConfig.from_dict(apply_overrides(default_config("mappo_shield"), [*TINY, *overrides]))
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
        expected, changed = vec.shield(mean, 0.01, 0.02)  # the default targets keep 10 mm above D, 20 at full speed
    assert (alg.shield_margin, alg.shield_margin_fast) == (0.01, 0.02)
    torch.testing.assert_close(alg.transition.shield_targets, expected)
    torch.testing.assert_close(alg.transition.shielded, changed)
    assert changed.any()  # close starts: the filter changes some rows


def test_distillation_term_is_the_mean_over_all_rows():
    runner = tiny_runner()
    alg = runner.alg
    rollout(runner)
    obs, targets = alg.storage.shielded_rows()
    assert 0 < len(targets) < alg.storage.shielded.numel()
    all_obs = alg.storage.observations.flatten(0, 1)
    per_row = torch.where(alg.storage.shielded.flatten()[:, None],
                          (alg._raw_actor(all_obs) - alg.storage.shield_targets.flatten(0, 1)).pow(2), 0.0)
    torch.testing.assert_close(alg.distillation_loss(obs, targets), per_row.mean(-1).mean())


def test_the_term_pulls_the_mean_towards_the_targets_where_ppo_alone_does_not():
    """The same rollout, its targets moved 0.5 away from the mean, and one update (at a fixed learning rate of 0.01)
    with ``distill_coef`` 0 and 1000."""
    gaps = []
    for coef in (0.0, 1000.0):
        runner = tiny_runner(f"runner.algorithm.distill_coef={coef}", "runner.algorithm.learning_rate=0.01",
                             "runner.algorithm.schedule=fixed")
        rollout(runner)
        st = runner.alg.storage
        with torch.no_grad():
            st.shield_targets.copy_(runner.alg._raw_actor(st.observations.flatten(0, 1)).view_as(st.shield_targets)
                                    + 0.5)
        obs, targets = st.shielded_rows()
        runner.alg.update()
        with torch.no_grad():
            gaps.append(float((runner.alg._raw_actor(obs) - targets).pow(2).mean()))
    assert gaps[0] > 0.2  # PPO alone stays about 0.5 away
    assert gaps[1] < 0.5 * gaps[0]


def test_update_reports_the_distillation_and_the_shielded_share():
    runner = tiny_runner()
    rollout(runner)
    losses = runner.alg.update()
    assert losses["distill"] > 0.0  # the mean of the term over PPO's steps
    assert 0.0 < losses["shielded_share"] < 1.0


@pytest.mark.parametrize("key, value", [("distill_coef", -1.0), ("distill_coef", float("inf")), ("distill_coef", True),
                                        ("shield_margin", -0.01), ("shield_margin", 0.5),
                                        ("shield_margin_fast", -0.01), ("shield_margin_fast", "0.02")])
def test_bad_distillation_settings_are_clear_errors(key, value):
    values = apply_overrides(default_config("mappo_shield"), [*TINY])
    values["runner"]["algorithm"][key] = value
    with pytest.raises(ValueError, match=key):
        TrainConfig.from_dict(values)


def test_a_wider_shield_margin_changes_more_rows():
    vec = tiny_runner().env
    actions = torch.rand(vec.num_envs, 7, generator=torch.Generator().manual_seed(0)) * 2.0 - 1.0
    narrow, wide = vec.shield(actions)[1], vec.shield(actions, 0.03)[1]
    assert (narrow & ~wide).sum() == 0 and wide.sum() > narrow.sum()


def test_a_fast_margin_gives_each_env_the_margin_of_its_speed():
    """``fast_margin``: an env whose action asks for a share s of full speed (its largest |action|) gets the answer of
    the margin ``margin + s · (fast_margin - margin)``, as if filtered alone at that margin (starts up to 40 mm
    above D, where margins of 10-30 mm differ)."""
    vec = tiny_runner("close_start_clearance=0.06").env
    g = torch.Generator().manual_seed(0)
    share = torch.linspace(0.0, 1.0, vec.env.num_envs)  # (N,): from standing still to full speed
    actions = torch.rand(vec.num_envs, 7, generator=g) * 2.0 - 1.0
    actions = actions * (share / actions.view(-1, 14).abs().amax(1)).repeat_interleave(2)[:, None]  # max |a| = share
    safe, changed = vec.shield(actions, 0.01, 0.03)
    for env, s in enumerate(share.tolist()):
        alone = vec.shield(actions, 0.01 + s * 0.02)
        torch.testing.assert_close(safe[2 * env:2 * env + 2], alone[0][2 * env:2 * env + 2])
        assert torch.equal(changed[2 * env:2 * env + 2], alone[1][2 * env:2 * env + 2])
    assert not torch.allclose(safe, vec.shield(actions, 0.01)[0])  # the test has teeth: not the 10 mm answer


def test_the_algorithm_asks_for_its_fast_margin():
    runner = tiny_runner("runner.algorithm.shield_margin_fast=0.03")
    alg, asked = runner.alg, []
    shield = alg.shield
    alg.shield = lambda actions, margin, fast: asked.append((margin, fast)) or shield(actions, margin, fast)
    with torch.inference_mode():
        alg.act(runner.env.get_observations())
    assert asked == [(0.01, 0.03)]


def test_a_fast_margin_with_absolute_actions_is_refused_with_the_config():
    values = apply_overrides(default_config("mappo_shield"), [*TINY, "env.action_mode=absolute"])
    with pytest.raises(ValueError, match="shield_margin_fast=0.02 scales the margin"):
        TrainConfig.from_dict(values)


def test_a_fast_margin_needs_speed_actions():
    with pytest.raises(ValueError, match="absolute actions are positions"):
        vec = tiny_runner("env.action_mode=absolute").env
        vec.shield(torch.zeros(vec.num_envs, 7), 0.01, 0.03)


def test_needs_the_filter_in_the_training_loop():
    with pytest.raises(ValueError, match="safety_filter.in_loop: true"):
        tiny_runner("train_safety_filter=false", "safety_filter_weight=0.0")


def test_distils_task_space_actions_in_task_space():
    """With ``action_mode: task`` the targets are task-space actions (the filter's joint steps mapped back)."""
    runner = tiny_runner("env.action_mode=task")
    alg, vec = runner.alg, runner.env
    rollout(runner)
    assert alg.storage.shielded.any()
    targets = alg.storage.shield_targets[alg.storage.shielded]
    assert targets.abs().max() <= 1.0 + 1e-6
    assert vec.env.config.action_mode == "task"
    before = [p.clone() for p in alg.actor.parameters()]
    losses = alg.update()
    assert losses["distill"] > 0.0
    assert any(not torch.equal(a, b) for a, b in zip(before, alg.actor.parameters()))


def test_the_mappo_shield_trainer_distils_on_every_task():
    for task in ("reach", "cross", "track"):
        config = TrainConfig.from_dict(default_config("mappo_shield", task))
        assert config.safety_filter.in_loop
        assert config.runner["algorithm"]["class_name"].endswith("PPOShieldDistillation")
        # 10 mm targets on reach and track; the filter's own 3 mm on cross, where passing needs the closeness
        assert config.runner["algorithm"]["shield_margin"] == (None if task == "cross" else 0.01)
        # on reach the margin grows to 20 mm at full speed; one margin elsewhere
        assert config.runner["algorithm"]["shield_margin_fast"] == (0.02 if task == "reach" else None)
