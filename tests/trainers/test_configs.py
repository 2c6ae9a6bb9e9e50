"""configs/*.yaml mirror the embedded defaults, and bad config values are errors naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from marl_arms.config import TASKS, EnvConfig
from trainers.config import TRAINERS, TrainConfig, apply_overrides
from trainers.defaults import default_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.mark.parametrize("trainer", TRAINERS)
@pytest.mark.parametrize("task", TASKS)
def test_yaml_equals_embedded_default(trainer, task):
    name = trainer if task == "reach" else f"{trainer}_{task}"
    from_file = TrainConfig.from_yaml(str(CONFIGS / f"{name}.yaml"))
    assert from_file.to_dict() == TrainConfig.from_dict(default_config(trainer, task)).to_dict()


def test_env_yaml_equals_env_defaults():
    values = yaml.safe_load((CONFIGS / "env.yaml").read_text())
    assert EnvConfig.from_dict(values).to_dict() == EnvConfig().to_dict()


@pytest.mark.parametrize("override,message", [
    ("bogus=1", "unknown train config key.*bogus"),
    ("num_envs=many", "num_envs must be of type int.*many"),
    ("trainer=sac", "trainer must be one of.*sac"),
    ("env.bogus=1", "unknown env config key.*bogus"),
    ("env.collision_threshold=-1", "collision_threshold"),
    ("runner.bogus=1", "unknown runner key.*bogus"),
    ("runner.algorithm.learning_rat=0.1", "runner.algorithm: unknown key 'learning_rat'"),
    ("runner.algorithm.learning_rate=fast", "runner.algorithm.learning_rate must be of type float"),
    ("runner.actor.hidden_dims=12", "runner.actor.hidden_dims must be of type list"),
    ("runner.actor.distribution_cfg.init_sd=1", "distribution_cfg: unknown key 'init_sd'"),
    ("runner.critic.class_name=NoSuchModel", "runner.critic.class_name: cannot resolve"),
    ("runner.num_steps_per_env=0", "num_steps_per_env must be an integer >= 1"),
    ("close_start_share=2.0", "close_start_share must be a number in"),
    ("close_start_clearance=0.0", "close_start_clearance must be a number >"),
    ("close_target_share=0.3", r"close_target_share=0.3: this option was retired \(measured and not adopted, see "
                               r"docs/not-adopted.md\); only its off-value 0.0 is still accepted"),
    ("cross_share=0.3", "cross_share=0.3: this option was retired"),
    ("replay_share=0.5", "replay_share=0.5: this option was retired"),
    ("runner.algorithm.stall_error=0.02", "runner.algorithm.stall_error=0.02: this option was retired"),
    ("runner.algorithm.entropy_coef_final=0.002", "runner.algorithm.entropy_coef_final=0.002: this option was retired"),
    ("safety_filter_margin=0.2", r"safety filter margin must be a number in \[0, 0.1\] m, got 0.2"),
    ("safety_filter_weight=inf", "safety_filter_weight must be of type float"),
    ("unfiltered_share=0.25", "unfiltered_share=0.25: this option was retired"),
    ("torch_threads=-1", "torch_threads must be >= 0.*-1"),
    ("compile_env=maybe", "compile_env must be of type bool"),
    ("env.cost_margin=-0.01", "cost_margin.*>= 0.*-0.01"),
    ("env.cross_margin=-0.1", "cross_margin.*>= 0.*-0.1"),
    ("env.local_ratio=0.5", "env.local_ratio=0.5: this option was retired"),
    ("env.task=cross", "close_start_share applies to the reach task only"),
])
def test_bad_values_name_the_key(override, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig.from_dict(apply_overrides(default_config(), [override]))


def test_overrides_parse_yaml_values():
    values = apply_overrides(default_config(), ["runner.algorithm.learning_rate=3e-4", "env.task=track",
                                                "close_start_share=0", "runner.actor.hidden_dims=[64, 64]"])
    config = TrainConfig.from_dict(values)
    assert config.runner["algorithm"]["learning_rate"] == 3e-4
    assert config.env_config().task == "track"
    assert config.runner["actor"]["hidden_dims"] == [64, 64]
    with pytest.raises(ValueError, match="key=value"):
        apply_overrides(default_config(), ["novalue"])


def test_a_filter_penalty_needs_the_filter_in_the_loop():
    values = apply_overrides(default_config(), ["train_safety_filter=false", "safety_filter_weight=-2"])
    with pytest.raises(ValueError, match="safety_filter_weight=-2 needs the filter in the loop"):
        TrainConfig.from_dict(values)


BUDGET = ("seed", "iterations", "time_limit_minutes", "torch_threads")


def default_and_record(trainer: str, task: str, record: str) -> tuple[dict, dict]:
    """The default config of ``trainer`` on ``task`` and a run record's config, both without the budget keys and with
    the record's precision set to the default's (a CPU without native bf16 writes ``use_mixed_precision: false``) and
    both env sections filled in by :class:`EnvConfig` (a record from before an opt-in env key ran with its default;
    so did one from before ``shield_margin_fast`` or stall guidance, whose defaults are the behaviour before them)."""
    default = TrainConfig.from_dict(default_config(trainer, task)).to_dict()
    ran = TrainConfig.from_yaml(str(CONFIGS.parent / "results" / "run_records" / record / "config.yaml")).to_dict()
    default["env"], ran["env"] = (EnvConfig.from_dict(c["env"]).to_dict() for c in (default, ran))
    ran["runner"]["algorithm"]["use_mixed_precision"] = default["runner"]["algorithm"]["use_mixed_precision"]
    if "shield_margin_fast" in default["runner"]["algorithm"]:
        ran["runner"]["algorithm"].setdefault("shield_margin_fast", None)
    for key in BUDGET:
        ran.pop(key)
        default.pop(key)
    return default, ran


@pytest.mark.notebook
def test_the_main_job_trains_the_config_of_its_rows():
    """``python scripts/train_marl.py`` runs the config of ``main_amd512_seed*`` (the README's main table: close starts
    within 20 mm of D), ``shield_reach_fast02_neard04_seed*`` and ``main_zen3_seed*`` (with its rerun) but for budget,
    seed, threads and precision; that of ``main_fast02_seed*``, ``main_fast02_avx2_seed*`` and
    ``main_fast02_amd512_seed*`` (the margin that grows with speed, the rows it is measured against) but for the close
    starts; that of ``main_jv_seed*`` and ``shield_reach_jointvel_seed*`` (joint velocities in the observation, the rows
    it is measured against) but for the fast margin; and that of ``shield_reach_ent005_seed*`` (entropy bonus 0.005) but
    for both. The other trainers keep the default layout and 0.002 on reach."""
    near = [f"main_amd512_seed{seed}" for seed in (0, 1, 2, 3)] + [
        f"shield_reach_fast02_neard04_seed{seed}" for seed in (0, 1, 2, 3)] + [
        f"main_zen3_seed{seed}" for seed in (0, 1, 4)] + ["main_zen3_seed0_rerun"]
    for record in near:
        default, ran = default_and_record("mappo_shield", "reach", record)
        assert ran == default and ran["close_start_clearance"] == 0.04
    fast = [f"main_fast02_seed{seed}" for seed in (0, 1, 2, 3)] + [
        f"main_fast02_{machine}_seed{seed}" for machine in ("avx2", "amd512") for seed in (0, 1)]
    for record in fast:
        default, ran = default_and_record("mappo_shield", "reach", record)
        default["close_start_clearance"] = 0.1
        assert ran == default and ran["runner"]["algorithm"]["shield_margin_fast"] == 0.02
    jv = [f"main_jv_seed{seed}" for seed in (0, 1, 2, 3)] + [f"shield_reach_jointvel_seed{seed}" for seed in (0, 1)]
    for record in jv:
        default, ran = default_and_record("mappo_shield", "reach", record)
        default["runner"]["algorithm"]["shield_margin_fast"] = None
        default["close_start_clearance"] = 0.1
        assert ran == default and ran["env"]["observe_joint_motion"] is True
    for seed in (0, 1, 2, 3):
        default, ran = default_and_record("mappo_shield", "reach", f"shield_reach_ent005_seed{seed}")
        default["env"]["observe_joint_motion"] = False
        default["runner"]["algorithm"]["shield_margin_fast"] = None
        default["close_start_clearance"] = 0.1
        assert ran == default
    assert default_config("mappo", "reach")["env"]["observe_joint_motion"] is False
    assert default_config("mappo", "reach")["close_start_clearance"] == 0.1
    assert default_config("mappo_shield", "cross")["env"]["observe_joint_motion"] is False
    assert default_config("mappo", "reach")["runner"]["algorithm"]["entropy_coef"] == 0.002
    assert default_config("mappo_shield", "track")["runner"]["algorithm"]["entropy_coef"] == 0.002


@pytest.mark.notebook
def test_the_cross_default_trains_the_reward_of_its_readme_rows():
    """``--task cross`` runs the config of ``shield_cross_ent01_seed*`` (the 30 mm hinge and the larger entropy bonus)
    but for budget, seed, threads and precision."""
    for seed in (0, 1):
        default, ran = default_and_record("mappo_shield", "cross", f"shield_cross_ent01_seed{seed}")
        assert ran["env"] == default["env"] and ran["env"]["rewards"]["clearance_hinge"]["margin"] == 0.03
        assert ran["runner"]["algorithm"]["entropy_coef"] == 0.01
        assert ran == default
    assert EnvConfig(task="cross").rewards["clearance_hinge"]["margin"] == 0.05  # the env's own default stays


@pytest.mark.notebook
def test_the_three_epoch_rows_ran_the_main_job_with_three_epochs():
    """``main_zen3_ep3_seed*`` (docs/results/learning-throughput.md "Fewer epochs on a slow CPU") ran the default
    config but for ``runner.algorithm.num_learning_epochs=3``."""
    for seed in (0, 1, 4):
        default, ran = default_and_record("mappo_shield", "reach", f"main_zen3_ep3_seed{seed}")
        assert default["runner"]["algorithm"]["num_learning_epochs"] == 5
        default["runner"]["algorithm"]["num_learning_epochs"] = 3
        assert ran == default


@pytest.mark.notebook
def test_the_contact_lever_rows_ran_the_main_job_with_their_changes():
    """``shield_fast03_seed*`` (the distillation targets 30 mm above D at full speed), ``shield_distill3k_seed*``
    (the distillation term three times as heavy), ``shield_fast03_distill3k_seed*`` (both) and
    ``shield_fast03_distill3k_ep3_seed*`` (both, with 3 PPO epochs; docs/results/reach.md "The contacts on 100,000
    episodes") ran the default config but for those keys."""
    fast, heavy = {"shield_margin_fast": (0.02, 0.03)}, {"distill_coef": (1000.0, 3000.0)}
    epochs = {"num_learning_epochs": (5, 3)}
    for record, changes, seeds in (("shield_fast03", fast, (0, 1)), ("shield_distill3k", heavy, (0, 1)),
                                   ("shield_fast03_distill3k", {**fast, **heavy}, (0, 1, 4)),
                                   ("shield_fast03_distill3k_ep3", {**fast, **heavy, **epochs}, (0, 1, 4))):
        for seed in seeds:
            default, ran = default_and_record("mappo_shield", "reach", f"{record}_seed{seed}")
            for key, (before, value) in changes.items():
                assert default["runner"]["algorithm"][key] == before
                default["runner"]["algorithm"][key] = value
            assert ran == default
