"""Retired options (:mod:`marl_arms.retired`): old files load at the off-values, any other value is a clear error."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from marl_arms.config import EnvConfig
from marl_arms.retired import RETIRED_ALGORITHM, RETIRED_ENV, RETIRED_TRAIN, drop_retired
from trainers.config import TrainConfig
from trainers.export import read_metadata
from trainers.presets import default_config

ROOT = Path(__file__).resolve().parents[1]
RELEASES = sorted((ROOT / "results" / "policies").glob("*/config.yaml"))


def test_off_values_are_dropped_and_the_input_is_left_unchanged() -> None:
    values = {"a": 1, **RETIRED_TRAIN}
    assert drop_retired(values, RETIRED_TRAIN, "") == {"a": 1}
    assert set(values) == {"a", *RETIRED_TRAIN}


@pytest.mark.parametrize("key, value", [("replay_share", 0.5), ("cross_share", True), ("unfiltered_share", 0.25)])
def test_another_value_is_refused_naming_key_value_and_the_finding(key: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"{key}={value!r}: this option was retired .*docs/not-adopted.md"):
        drop_retired({key: value}, RETIRED_TRAIN, "")


def test_a_config_written_with_every_retired_key_at_its_off_value_builds_the_same_config() -> None:
    values = default_config("mappo_shield", "reach")
    old = {**values, **RETIRED_TRAIN, "env": {**values["env"], **RETIRED_ENV,
                                              "rewards": {**values["env"]["rewards"],
                                                          "partner_position_error_l2": {"weight": 0.0}}},
           "runner": {**values["runner"], "algorithm": {**values["runner"]["algorithm"], **RETIRED_ALGORITHM}}}
    assert TrainConfig.from_dict(old).to_dict() == TrainConfig.from_dict(values).to_dict()
    assert EnvConfig.from_dict(old["env"]) == EnvConfig.from_dict(values["env"])


@pytest.mark.parametrize("config", RELEASES, ids=[p.parent.name for p in RELEASES])
def test_every_release_config_and_onnx_metadata_loads(config: Path) -> None:
    TrainConfig.from_yaml(str(config))
    trainer, _ = read_metadata(config.parent / "policy.onnx")
    assert trainer == yaml.safe_load(config.read_text())["trainer"]


@pytest.mark.notebook
def test_every_run_record_loads_or_names_the_retired_option_it_ran_with() -> None:
    """A record that ran a retired option at another value cannot be rebuilt (its code is gone): it must say so."""
    refused = 0
    for path in sorted((ROOT / "results").rglob("config.yaml")):
        values = yaml.safe_load(path.read_text())
        if "trainer" not in values:
            continue  # the paper's supervised method has a config of its own
        try:
            TrainConfig.from_dict(values)
        except ValueError as exc:
            assert "this option was retired" in str(exc) or "this reward term was retired" in str(exc), path
            refused += 1
    assert 0 < refused < 40  # the stall-guidance, replay, close-target, ... records


def test_the_joint_goal_options_are_retired() -> None:
    assert EnvConfig.from_dict({"observe_joint_goal": False, "rewards": {**EnvConfig().rewards,
                                "joint_goal_progress": {"weight": 0.0}}}) == EnvConfig()
    with pytest.raises(ValueError, match=r"env.observe_joint_goal=True: this option was retired .*not-adopted"):
        EnvConfig.from_dict({"observe_joint_goal": True})
    with pytest.raises(ValueError, match=r"joint_goal_progress=.*this reward term was retired"):
        EnvConfig.from_dict({"rewards": {**EnvConfig().rewards, "joint_goal_progress": {"weight": 1.0}}})
    values = {**default_config("mappo_shield", "reach"), "residual": {"base": "joint_goal", "scale": 1.0}}
    with pytest.raises(ValueError, match=r"residual.base='joint_goal': this option was retired"):
        TrainConfig.from_dict(values)


def test_a_setting_of_a_retired_switch_that_is_off_is_inert_at_any_value() -> None:
    assert drop_retired({"replay_share": 0.0, "replay_capacity": 64}, RETIRED_TRAIN, "") == {}
    with pytest.raises(ValueError, match="replay_share=0.5"):
        drop_retired({"replay_share": 0.5, "replay_capacity": 64}, RETIRED_TRAIN, "")
