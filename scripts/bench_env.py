"""Throughput of the dual-arm environments and the measured work-area overlap.

Prints env-steps/s of the ParallelEnv with random actions (no rendering; one env-step = both arms stepped once,
resets included) as the median of ``--repeats`` timed runs, and the naive-motion collision share of the default
layout. ``--json`` prints the same figures as one flat JSON object.

    python scripts/bench_env.py [--seconds 2] [--repeats 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from marl_arms import parallel_env
from marl_arms.layout_stats import naive_motion_collision_share


def parallel_env_rate(seconds: float, seed: int = 0) -> float:
    """env-steps/s of the ParallelEnv under uniform random actions, auto-reset included."""
    env = parallel_env()
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = [{a: rng.uniform(-1, 1, 7).astype(np.float32) for a in env.possible_agents} for _ in range(256)]
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(actions[steps % 256])
        steps += 1
        if not env.agents:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=2.0, help="length of one timed run")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs; the median is reported")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes for the naive-motion collision share")
    parser.add_argument("--json", action="store_true", help="print one flat JSON object")
    args = parser.parse_args()
    rates = [parallel_env_rate(args.seconds, seed=k) for k in range(args.repeats)]
    figures = {
        "parallel_env_steps_per_s": statistics.median(rates),
        "naive_motion_collision_share": naive_motion_collision_share(episodes=args.episodes),
    }
    if args.json:
        print(json.dumps(figures))
        return
    print(f"ParallelEnv, random actions: {figures['parallel_env_steps_per_s']:,.0f} env-steps/s "
          f"(median of {args.repeats} x {args.seconds:g} s)")
    print(f"naive joint-space motion through a collision: {100 * figures['naive_motion_collision_share']:.1f} % "
          f"of {args.episodes} episodes")


if __name__ == "__main__":
    main()
