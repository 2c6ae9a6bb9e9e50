"""The presets of ``configs/`` over the base config, ``marl-arms config``, and bad config values as errors naming the
key."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from marl_arms.config import TASKS, EnvConfig
from trainers.cli import main as cli_main
from trainers.config import TrainConfig, apply_overrides
from trainers.config_reference import markdown
from trainers.presets import CONFIGS, default_config, layer, load_overlay, overlay_files, preset_files, resolve_file
from trainers.registry import REGISTRY, TRAINERS

ROOT = Path(__file__).resolve().parents[2]


def test_the_dataclass_defaults_are_the_base_preset():
    assert TrainConfig().to_dict() == TrainConfig.from_dict(default_config("mappo", "reach")).to_dict()


@pytest.mark.parametrize("trainer", TRAINERS)
@pytest.mark.parametrize("task", TASKS)
def test_every_preset_resolves_to_its_trainer_task_and_registry_row(trainer: str, task: str):
    values = default_config(trainer, task)
    assert (values["trainer"], values["env"]["task"]) == (trainer, task)
    assert values["runner"]["obs_groups"] == REGISTRY[trainer].obs_groups
    assert values["runner"]["algorithm"]["class_name"] == REGISTRY[trainer].algorithm
    TrainConfig.from_dict(values)


def _leaves(values: dict, path: tuple = ()) -> list[tuple[tuple, object]]:
    out = []
    for key, value in values.items():
        out += _leaves(value, (*path, key)) if isinstance(value, dict) and (*path, key) != ("env", "rewards") else [
            ((*path, key), value)]
    return out


def _at(values: dict, path: tuple) -> object:
    for key in path:
        values = values.get(key, {}) if isinstance(values, dict) else {}
    return values


def _without(values: dict, path: tuple) -> dict:
    out = dict(values)
    if len(path) == 1:
        out.pop(path[0])
    else:
        out[path[0]] = _without(out[path[0]], path[1:])
    return out


def test_every_key_of_a_preset_file_changes_some_preset(monkeypatch):
    """A file states only what differs: without any one of its keys, some trainer's preset on some task changes."""
    everything = {(t, k): default_config(t, k) for t in TRAINERS for k in TASKS}
    real = load_overlay
    for path in preset_files():
        for leaf, _ in _leaves(real(path)):
            if leaf in (("trainer",), ("env", "task")):
                continue
            monkeypatch.setattr("trainers.presets.load_overlay",
                                lambda p, leaf=leaf, path=path: _without(real(p), leaf) if p == path else real(p))
            assert any(default_config(t, k) != v for (t, k), v in everything.items()), f"{path.name}: {leaf}"
    monkeypatch.undo()


def test_every_preset_file_is_used():
    used = {p for trainer in TRAINERS for task in TASKS for p in overlay_files(trainer, task)}
    assert used == set(preset_files())


def test_layering_merges_mappings_and_the_reward_terms_and_replaces_the_rest():
    base = {"a": {"x": 1, "y": [1, 2]}, "b": {"z": 1},
            "env": {"rewards": {"t": {"weight": 1.0, "std": 0.1}, "v": {"weight": 3.0}}, "dt": 0.05}}
    out = layer(base, {"a": {"y": [3]}, "b": None,
                       "env": {"rewards": {"t": {"std": 0.2}, "u": {"weight": 2.0}, "v": None}}})
    assert out == {"a": {"x": 1, "y": [3]}, "b": None,  # null removes only a reward term; elsewhere it replaces
                   "env": {"rewards": {"t": {"weight": 1.0, "std": 0.2}, "u": {"weight": 2.0}}, "dt": 0.05}}
    assert list(out["env"]["rewards"]) == ["t", "u"]  # the base's order, new terms last: the same sum order
    assert base["a"]["y"] == [1, 2] and "v" in base["env"]["rewards"]  # the base is left unchanged


def test_a_config_file_naming_one_reward_term_keeps_the_other_terms(tmp_path: Path):
    """A file that prices energy keeps the position terms: the term merges into the preset's terms."""
    own = tmp_path / "energy.yaml"
    own.write_text("env:\n  rewards:\n    mechanical_energy: {weight: -0.3}\n    motion_l1: null\n")
    rewards = resolve_file(own)["env"]["rewards"]
    default = default_config("mappo_shield", "reach")["env"]["rewards"]
    assert rewards["mechanical_energy"] == {"weight": -0.3} and "motion_l1" not in rewards
    assert {k: v for k, v in rewards.items() if k != "mechanical_energy"} == {
        k: v for k, v in default.items() if k != "motion_l1"}


def test_a_partial_config_file_is_layered_over_the_preset_of_its_trainer_and_task(tmp_path: Path):
    own = tmp_path / "mine.yaml"
    own.write_text("trainer: ippo\nenv: {task: cross}\nrunner: {algorithm: {learning_rate: 0.0003}}\n")
    values = resolve_file(own)
    expected = default_config("ippo", "cross")
    expected["runner"]["algorithm"]["learning_rate"] = 0.0003
    assert values == expected
    with pytest.raises(ValueError, match="--trainer joint conflicts with trainer 'ippo'"):
        resolve_file(own, trainer="joint")
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(ValueError, match="must hold a mapping"):
        resolve_file(tmp_path / "list.yaml")


def test_a_whole_run_config_resolves_to_itself(tmp_path: Path):
    whole = tmp_path / "config.yaml"
    values = default_config("mappo_lagrangian", "track")
    whole.write_text(yaml.safe_dump(values))
    assert resolve_file(whole) == values


def test_config_show_prints_the_resolved_preset(capsys):
    assert cli_main(["config", "show", "mappo_shield", "--task", "cross", "--json", "--set", "seed=3"]) == 0
    shown = json.loads(capsys.readouterr().out)
    expected = TrainConfig.from_dict({**default_config("mappo_shield", "cross"), "seed": 3}).to_dict()
    assert shown == expected
    assert cli_main(["config", "show", "ippo", "--set", "bogus=1"]) == 2
    assert "unknown train config key" in capsys.readouterr().err


def test_the_configuration_reference_is_generated_from_the_code():
    """``docs/configuration.md`` is ``marl-arms config reference``: regenerate it after changing a config field."""
    assert (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8") == markdown()
    for key in ("reset.close_start_share", "env.observe_joint_motion", "safety_filter.margin"):
        assert f"| `{key}` |" in markdown()


@pytest.mark.parametrize("override,message", [
    ("bogus=1", "unknown train config key.*bogus"),
    ("env.dynamics=torque", "dynamics 'torque' makes the joint velocities state: set observe_joint_motion: true"),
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
    ("safety_filter_weight=inf", "safety_filter.weight must be of type float"),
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
    with pytest.raises(ValueError, match="safety_filter.weight=-2 needs the safety filter in the loop"):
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
        assert ran == default and ran["reset"]["close_start_clearance"] == 0.04
    fast = [f"main_fast02_seed{seed}" for seed in (0, 1, 2, 3)] + [
        f"main_fast02_{machine}_seed{seed}" for machine in ("avx2", "amd512") for seed in (0, 1)]
    for record in fast:
        default, ran = default_and_record("mappo_shield", "reach", record)
        default["reset"]["close_start_clearance"] = 0.1
        assert ran == default and ran["runner"]["algorithm"]["shield_margin_fast"] == 0.02
    jv = [f"main_jv_seed{seed}" for seed in (0, 1, 2, 3)] + [f"shield_reach_jointvel_seed{seed}" for seed in (0, 1)]
    for record in jv:
        default, ran = default_and_record("mappo_shield", "reach", record)
        default["runner"]["algorithm"]["shield_margin_fast"] = None
        default["reset"]["close_start_clearance"] = 0.1
        assert ran == default and ran["env"]["observe_joint_motion"] is True
    for seed in (0, 1, 2, 3):
        default, ran = default_and_record("mappo_shield", "reach", f"shield_reach_ent005_seed{seed}")
        default["env"]["observe_joint_motion"] = False
        default["runner"]["algorithm"]["shield_margin_fast"] = None
        default["reset"]["close_start_clearance"] = 0.1
        assert ran == default
    assert default_config("mappo", "reach")["env"]["observe_joint_motion"] is False
    assert default_config("mappo", "reach")["reset"]["close_start_clearance"] == 0.1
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


def test_the_flat_keys_of_older_configs_load_into_their_sub_configs():
    nested = default_config("mappo_shield", "track")
    flat = {k: v for k, v in nested.items() if k not in ("reset", "safety_filter", "residual", "eval")}
    flat.update(close_start_share=0.0, close_start_clearance=0.1, train_safety_filter=True,
                safety_filter_margin=0.003, safety_filter_weight=-5.0, residual_base=None, residual_scale=0.5,
                residual_zero_init=False, eval_episodes=1000, eval_seed=10_000, eval_safety_filter=True)
    assert TrainConfig.from_dict(flat).to_dict() == TrainConfig.from_dict(nested).to_dict()
    tracked = TrainConfig.from_dict({**flat, "residual_base": "tracker", "residual_scale": 0.3})
    assert (tracked.residual.base, tracked.residual.scale, tracked.residual.zero_init) == ("tracker", 0.3, False)


def test_residual_settings_need_a_residual_and_a_null_residual_takes_a_set():
    with pytest.raises(ValueError, match="residual_scale=0.3 needs a residual base: set residual.base"):
        TrainConfig.from_dict({**default_config("mappo", "track"), "residual_scale": 0.3})
    values = apply_overrides(default_config("mappo", "track"), ["residual.base=tracker"])
    assert TrainConfig.from_dict(values).residual.scale == 0.5
    with pytest.raises(ValueError, match="unknown residual key"):
        TrainConfig.from_dict(apply_overrides(default_config("mappo", "track"), ["residual.base=tracker",
                                                                                 "residual.bogus=1"]))
    with pytest.raises(ValueError, match="reset must be a mapping"):
        TrainConfig.from_dict({**default_config(), "reset": 3})


def test_a_residual_sub_key_without_a_base_is_an_error_not_a_silent_tracker():
    for override in ("residual.scale=0.3", "residual.zero_init=true"):
        with pytest.raises(ValueError, match="residual needs its base"):
            TrainConfig.from_dict(apply_overrides(default_config("mappo", "track"), [override]))


def test_a_section_that_is_not_a_mapping_is_a_clear_error():
    with pytest.raises(ValueError, match="safety_filter must be a mapping"):
        TrainConfig.from_dict({**default_config(), "safety_filter": True, "safety_filter_margin": 0.003})


def test_obs_groups_are_the_trainers_own():
    with pytest.raises(ValueError, match="runner.obs_groups of trainer 'ippo' must be"):
        TrainConfig.from_dict({**default_config("ippo"), "runner": default_config("mappo")["runner"]})


def test_a_penalty_without_the_filter_in_the_loop_names_the_sub_config_keys():
    with pytest.raises(ValueError, match="safety_filter.weight=-5.0 needs the safety filter in the loop: set "
                                         "safety_filter.in_loop: true, or safety_filter.weight: 0"):
        TrainConfig.from_dict(apply_overrides(default_config(), ["safety_filter.in_loop=false"]))


def test_a_missing_config_file_is_a_clear_error(tmp_path: Path):
    with pytest.raises(ValueError, match="no such config file"):
        resolve_file(tmp_path / "absent.yaml")
    assert cli_main(["config", "show", "mappo", "--config", str(tmp_path / "absent.yaml")]) == 2


@pytest.mark.parametrize("trainer", ["mappo", "ippo", "joint"])
def test_the_torque_preset_resolves_for_the_trainers_without_a_shield(trainer: str):
    config = TrainConfig.from_dict(resolve_file(CONFIGS / "dynamics" / "torque.yaml", trainer=trainer))
    env = config.env_config()
    assert env.dynamics == "torque" and env.observe_joint_motion
    assert not config.safety_filter.in_loop and not config.eval.safety_filter
    with pytest.raises(ValueError, match="needs the safety filter in the training loop"):
        TrainConfig.from_dict(resolve_file(CONFIGS / "dynamics" / "torque.yaml", trainer="mappo_shield"))


def test_torque_dynamics_refuse_the_safety_filter_by_key():
    torque = ["env.dynamics=torque", "env.observe_joint_motion=true"]
    for extra, key in (([], "safety_filter.in_loop"),
                       (["safety_filter.in_loop=false", "safety_filter.weight=0"], "eval.safety_filter")):
        values = apply_overrides(default_config("mappo"), torque + extra)
        with pytest.raises(ValueError, match=f"env.dynamics='torque' has no safety filter.*set {key}: false"):
            TrainConfig.from_dict(values)
