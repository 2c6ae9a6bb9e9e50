"""``compare --with-ik``'s planner row: the same metrics as the IK row, skipped with a one-line message (naming the
install command) without OMPL, and on a task the planner does not plan."""

from __future__ import annotations

import sys
from importlib.util import find_spec

import pytest

from marl_arms.control.planner import INSTALL_HINT
from trainers.compare import CompareSettings, planner_row_controller, reference_rows, run_config

needs_ompl = pytest.mark.skipif(find_spec("ompl") is None, reason="needs OMPL (the planner extra)")


def quick_settings() -> CompareSettings:
    """One trainer, one 20-step evaluation episode, with the classical reference rows."""
    return CompareSettings.quick(trainers=("mappo",), eval_episodes=1, with_ik=True)


@needs_ompl
def test_with_ik_adds_a_planner_row_with_the_ik_rows_metrics() -> None:
    rows = {row["trainer"]: row for row in reference_rows(quick_settings())}
    assert list(rows) == ["ik", "planner"]
    assert set(rows["planner"]) == set(rows["ik"])
    assert rows["planner"]["env_steps"] == 0 and rows["planner"]["train_seconds"] == 0.0
    assert 0.0 <= rows["planner"]["success_10mm_no_collision_rate"] <= 1.0
    assert "filtered_pos_error_mm_mean" in rows["planner"]


def test_without_ompl_the_planner_row_is_skipped_with_the_install_command(monkeypatch: pytest.MonkeyPatch,
                                                                        capsys: pytest.CaptureFixture) -> None:
    for name in ("ompl", "ompl.base", "ompl.geometric", "ompl.util"):
        monkeypatch.setitem(sys.modules, name, None)
    rows = reference_rows(quick_settings())
    assert [row["trainer"] for row in rows] == ["ik"]
    lines = [line for line in capsys.readouterr().out.splitlines() if "planner row skipped" in line]
    assert len(lines) == 1 and INSTALL_HINT in lines[0]


@needs_ompl
def test_a_moving_target_task_skips_the_planner_row(capsys: pytest.CaptureFixture) -> None:
    env = run_config(quick_settings(), "mappo", 0).env_config()
    assert planner_row_controller(env, "track") is None
    out = capsys.readouterr().out
    assert "planner row skipped" in out and "'track'" in out
    assert planner_row_controller(env, "reach") is not None
