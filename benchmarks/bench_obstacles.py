"""What the obstacle scenarios ask of a controller, and what obstacles cost the envs.

Prints, for each scenario of ``configs/obstacles/`` (and none):

* the share of reach episodes whose straight joint-space motion at the speed limit touches the other arm, an obstacle
  or either (:func:`marl_arms.evaluation.layout_stats.straight_motion_contact_shares`, the referee's episodes of
  seeds 0..episodes-1);
* the ParallelEnv's env-steps/s under uniform random actions with and without the scenario's obstacles, the two
  alternated ``--repeats`` times in one run (medians), and their ratio;
* the batched env's env-steps/s at ``--num-envs`` (float32, eager, one torch thread) with and without them.

    python -m benchmarks.bench_obstacles [--episodes 1000] [--seconds 1] [--repeats 5] [--num-envs 4096] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch
import yaml

from benchmarks.bench_env import parallel_env_rate
from marl_arms.config import EnvConfig
from marl_arms.envs.batched_env import BatchedDualArmEnv, reuse_freed_memory
from marl_arms.evaluation.layout_stats import straight_motion_contact_shares

SCENARIOS = Path(__file__).resolve().parents[1] / "configs" / "obstacles"
"""The scenario presets."""


def scenario_config(name: str) -> EnvConfig:
    """The env config of scenario ``name`` (a file of :data:`SCENARIOS` without ``.yaml``, or ``none``)."""
    if name == "none":
        return EnvConfig()
    return EnvConfig.from_dict(yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())["env"])


def batched_rate(config: EnvConfig, num_envs: int, seconds: float, repeats: int) -> float:
    """Median env-steps/s of the batched env of ``config`` (float32, eager, CPU)."""
    env = BatchedDualArmEnv(config, num_envs)
    g = torch.Generator().manual_seed(0)
    pool = [torch.rand(num_envs, 2, 7, generator=g) * 2 - 1 for _ in range(8)]
    for k in range(3):
        env.step(pool[k])
    rates = []
    for _ in range(repeats):
        steps, start = 0, time.perf_counter()
        while steps < 3 or time.perf_counter() - start < seconds:
            env.step(pool[steps % 8])
            steps += 1
        rates.append(num_envs * steps / (time.perf_counter() - start))
    return statistics.median(rates)


def measure(args: argparse.Namespace) -> dict[str, float]:
    """All figures as one flat dict."""
    figures: dict[str, float] = {"torch_threads": torch.get_num_threads(), "episodes": args.episodes}
    for name in ("none", *args.scenarios):
        config = scenario_config(name)
        for key, share in straight_motion_contact_shares(config, args.episodes).items():
            figures[f"straight_motion_{key}_contact_share_{name}"] = share
    plain = scenario_config("none")
    for name in args.scenarios:
        config = scenario_config(name)
        without, with_obstacles = [], []
        for k in range(args.repeats):  # alternated, so that a slower moment of the machine hits both
            without.append(parallel_env_rate(args.seconds, seed=k, config=plain))
            with_obstacles.append(parallel_env_rate(args.seconds, seed=k, config=config))
        figures[f"parallel_env_steps_per_s_{name}"] = statistics.median(with_obstacles)
        figures[f"parallel_env_steps_per_s_none_beside_{name}"] = statistics.median(without)
        figures[f"parallel_env_ratio_{name}"] = statistics.median(with_obstacles) / statistics.median(without)
        figures[f"batched_{args.num_envs}_env_steps_per_s_{name}"] = batched_rate(config, args.num_envs,
                                                                                  args.seconds, args.repeats)
    figures[f"batched_{args.num_envs}_env_steps_per_s_none"] = batched_rate(plain, args.num_envs, args.seconds,
                                                                          args.repeats)
    return figures


def report(figures: dict[str, float], args: argparse.Namespace) -> None:
    """Human-readable lines."""
    print(f"straight joint-space motion at the speed limit, {args.episodes} reach episodes: share touching "
          "the other arm / an obstacle / either")
    for name in ("none", *args.scenarios):
        shares = [figures[f"straight_motion_{k}_contact_share_{name}"] for k in ("inter_arm", "obstacle", "any")]
        print(f"  {name:>18}: " + " / ".join(f"{100 * v:.1f} %" for v in shares))
    print(f"env-steps/s, medians of {args.repeats} x {args.seconds:g} s, torch threads {figures['torch_threads']}:")
    for name in args.scenarios:
        print(f"  ParallelEnv {name:>18}: {figures[f'parallel_env_steps_per_s_{name}']:>9,.0f} against "
              f"{figures[f'parallel_env_steps_per_s_none_beside_{name}']:>9,.0f} without "
              f"({figures[f'parallel_env_ratio_{name}']:.2f}x)")
    for name in ("none", *args.scenarios):
        rate = figures[f"batched_{args.num_envs}_env_steps_per_s_{name}"]
        print(f"  batched {args.num_envs} {name:>18}: {rate:>12,.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000, help="episodes of the straight-motion shares")
    parser.add_argument("--seconds", type=float, default=1.0, help="length of one timed run")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs; the median is reported")
    parser.add_argument("--num-envs", type=int, default=4096, help="batched env size")
    parser.add_argument("--scenarios", nargs="+", default=["static", "moving", "static_and_moving"],
                        help="scenario files of configs/obstacles/")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--json", action="store_true", help="print one flat JSON object")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    reuse_freed_memory()
    figures = measure(args)
    print(json.dumps(figures) if args.json else "", end="\n" if args.json else "")
    if not args.json:
        report(figures, args)


if __name__ == "__main__":
    main()
