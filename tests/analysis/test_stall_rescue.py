"""``analysis/stall_rescue.py``: the trap ratio and the restarts from failed end states."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis import stall_rescue
from marl_arms.config import EnvConfig
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER


def test_trap_ratio_is_one_off_the_limits_and_drops_with_the_blocked_joints() -> None:
    base = np.tile(EnvConfig().resolved_base_poses()[0], (2, 1, 1))
    q = np.tile(0.5 * (JOINT_LOWER + JOINT_UPPER), (2, 1))
    error = np.array([[0.05, 0.0, 0.0], [0.05, 0.0, 0.0]])
    assert np.allclose(stall_rescue.trap_ratio(q[:1], error[:1], base[:1]), 1.0)  # no joint at a limit
    q_hi, q_lo = q[0].copy(), q[0].copy()
    q_hi[:] = JOINT_UPPER - 0.001
    q_lo[:] = JOINT_LOWER + 0.001
    ratios = stall_rescue.trap_ratio(np.stack([q_hi, q_lo]), error, base)
    assert (ratios < 1.0).all()  # every joint at a limit: the components pushing past them go
    assert min(ratios) < 0.9


def test_a_still_policy_stays_stalled_and_the_tracker_gets_out() -> None:
    """Standing still fails every episode; restarted, it stays where it is, while the tracker reaches most targets."""
    config = EnvConfig(max_steps=40)
    still = lambda obs, state: np.zeros((len(obs), 2, 7))  # noqa: E731
    out = stall_rescue.rescue(still, config, episodes=6, seed=0, steps=40)
    assert out["failed"] == 6
    assert out["policy"]["reached"] == 0 and out["policy"]["worst_arm_error_mm_median"] > 10.0
    assert out["tracker"]["reached"] >= 3 and out["trapped_share"] == 0.0


def test_markdown_rows_come_from_the_json_files(tmp_path) -> None:
    figures = {"episodes": 10, "failed": 4, "trap_ratio_quantiles": {"p10": 0.5, "p25": 0.6, "p50": 0.75, "p75": 0.9,
                                                                    "p90": 1.0},
               "trapped_share": 0.25, "policy": {"reached": 1}, "tracker": {"reached": 3, "reached_without_contact": 2}}
    (tmp_path / "run_a").mkdir()
    (tmp_path / "run_a" / "stall_rescue.json").write_text(json.dumps(figures))
    rows = stall_rescue.markdown([str(tmp_path / "run_a" / "stall_rescue.json")]).splitlines()
    assert len(rows) == 3 and rows[2] == "| run_a | 4 | 0.50 / 0.75 / 1.00 | 25.0 % | 1 | 3 | 2 |"


def test_bad_arguments_are_clear_errors_that_name_the_value(capsys) -> None:
    for argv, message in (([], "give a run folder"), (["run", "--episodes", "0"], "--episodes must be >= 1, got 0"),
                          (["run", "--steps", "-3"], "--steps must be >= 1, got -3")):
        with pytest.raises(SystemExit) as exit_info:
            stall_rescue.main(argv)
        assert exit_info.value.code == 2 and message in capsys.readouterr().err
