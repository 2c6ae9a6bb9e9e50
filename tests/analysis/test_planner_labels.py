"""``analysis.planner_labels``: the planner's label of a controller's failed episodes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from analysis import planner_labels
from marl_arms.config import EnvConfig

pytest.importorskip("ompl")
RELEASE = Path(__file__).resolve().parents[2] / "results" / "policies" / "main_mappo_shield_reach"


def test_an_easy_episode_is_solved_in_the_horizon() -> None:
    row = planner_labels.label(10_001, EnvConfig(), long_steps=150, time_budget=1.0)
    assert row["label"] == "in_horizon" and row["planned"] and 0 < row["steps"] <= 100


def test_the_command_labels_every_failed_episode(tmp_path: Path, capsys) -> None:
    out = tmp_path / "labels.json"
    assert planner_labels.main([str(RELEASE), "--episodes", "3", "--json", str(out)]) == 0
    written = json.loads(out.read_text())
    assert written["failed"] == len(written["rows"]) == sum(written["counts"].values())
    assert "episodes failed" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [(["--episodes", "0"], "--episodes must be >= 1"),
                                           (["--long-steps", "50"], "--long-steps must be >= the env's max_steps")])
def test_bad_arguments_are_clear_errors(args: list[str], message: str, capsys) -> None:
    assert planner_labels.main([str(RELEASE), "--episodes", "1", *args] if "--episodes" not in args
                               else [str(RELEASE), *args]) == 2
    assert message in capsys.readouterr().err
