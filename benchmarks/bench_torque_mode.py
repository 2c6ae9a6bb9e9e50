"""What the torque mode (``env.dynamics: torque``, :mod:`marl_arms.robot.drives`) costs the envs.

Prints the ParallelEnv's env-steps/s under uniform random actions in the kinematic and the torque mode (both with
``observe_joint_motion``, the two alternated ``--repeats`` times in one run; medians) and their ratio, and the batched
env's env-steps/s at ``--num-envs`` (float32, eager, one torch thread) in both modes.

    python -m benchmarks.bench_torque_mode [--seconds 1] [--repeats 5] [--num-envs 1024] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics

import torch

from benchmarks.bench_env import parallel_env_rate
from benchmarks.bench_obstacles import batched_rate
from marl_arms.config import EnvConfig

MODES = ("kinematic", "torque")


def measure(args: argparse.Namespace) -> dict[str, float]:
    """All figures as one flat dict."""
    configs = {mode: EnvConfig(dynamics=mode, observe_joint_motion=True) for mode in MODES}
    rates: dict[str, list[float]] = {mode: [] for mode in MODES}
    for k in range(args.repeats):  # alternated, so that a slower moment of the machine hits both
        for mode in MODES:
            rates[mode].append(parallel_env_rate(args.seconds, seed=k, config=configs[mode]))
    figures: dict[str, float] = {"torch_threads": torch.get_num_threads()}
    for mode in MODES:
        figures[f"parallel_env_steps_per_s_{mode}"] = statistics.median(rates[mode])
        figures[f"batched_{args.num_envs}_env_steps_per_s_{mode}"] = batched_rate(configs[mode], args.num_envs,
                                                                                  args.seconds, args.repeats)
    figures["parallel_env_ratio_torque"] = figures["parallel_env_steps_per_s_torque"] / \
        figures["parallel_env_steps_per_s_kinematic"]
    return figures


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=1.0, help="length of each timed run (s)")
    p.add_argument("--repeats", type=int, default=5, help="timed runs per figure (medians)")
    p.add_argument("--num-envs", type=int, default=1024, help="batched env size")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    figures = measure(args)
    if args.json:
        print(json.dumps(figures, indent=2))
        return
    for key, value in figures.items():
        print(f"{key:48s} {value:12.2f}")


if __name__ == "__main__":
    main()
