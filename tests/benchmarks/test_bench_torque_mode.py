"""``benchmarks/bench_torque_mode.py``: both modes' rates are measured (figures are not checked, their meaning is)."""

from __future__ import annotations

import argparse

from benchmarks import bench_torque_mode


def test_both_modes_are_measured_and_the_ratio_is_theirs() -> None:
    args = argparse.Namespace(seconds=0.05, repeats=1, num_envs=8)
    figures = bench_torque_mode.measure(args)
    for mode in bench_torque_mode.MODES:
        assert figures[f"parallel_env_steps_per_s_{mode}"] > 0
        assert figures[f"batched_8_env_steps_per_s_{mode}"] > 0
    assert figures["parallel_env_ratio_torque"] == (figures["parallel_env_steps_per_s_torque"]
                                                   / figures["parallel_env_steps_per_s_kinematic"])
