"""Cost of drawing new reach episodes with close starts: the batched env's reset of all envs, clearance by clearance.

The main job's curriculum draws ``close_start_share`` of its starts with the inter-arm clearance at most
``close_start_clearance`` (rejection sampling of collision-free configurations); the closer that bound to D, the
more candidates a close start needs. For each clearance this builds ``BatchedDualArmEnv(close_start_share=...,
close_start_clearance=...)`` with the default reach env of ``mappo_shield``, times ``--repeats`` resets of all envs
(``reset_envs``, after one untimed) and prints the median milliseconds per reset and the geometry calls of the last
one (each rejection-sampling round is one call of the env's geometry kernels):

    python -m benchmarks.bench_reset [--envs 1024] [--share 0.3] [--clearance 0.1 0.05 0.04 0.03] [--repeats 10]
        [--threads 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from unittest import mock

import torch

from marl_arms.envs.batched_env import BatchedDualArmEnv
from trainers.config import TrainConfig
from trainers.presets import default_config


def time_resets(envs: int, share: float, clearance: float, repeats: int) -> dict:
    """Median reset time of ``envs`` reach envs with the given close starts, and the last reset's geometry calls."""
    config = TrainConfig.from_dict(default_config("mappo_shield", "reach")).env_config()
    env = BatchedDualArmEnv(config, envs, close_start_share=share, close_start_clearance=clearance, seed=0)
    ids = torch.arange(envs)
    env.reset_envs(ids)
    times = []
    for _ in range(repeats):
        with mock.patch.object(env, "_geometry", wraps=env._geometry) as geometry:
            start = time.perf_counter()
            env.reset_envs(ids)
            times.append(time.perf_counter() - start)
    return {"clearance_m": clearance, "reset_ms": 1e3 * statistics.median(times), "geometry_calls": geometry.call_count}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--share", type=float, default=0.3, help="close_start_share")
    parser.add_argument("--clearance", type=float, nargs="+", default=[0.1, 0.05, 0.04, 0.03],
                        help="close_start_clearance values (m)")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", action="store_true", help="print the rows as one JSON list")
    args = parser.parse_args()
    if args.envs < 1 or args.repeats < 1 or args.threads < 1:
        parser.error(f"--envs, --repeats and --threads must be at least 1, got {args.envs}, {args.repeats}, "
                     f"{args.threads}")
    torch.set_num_threads(args.threads)
    rows = [time_resets(args.envs, args.share, c, args.repeats) for c in args.clearance]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for row in rows:
        print(f"close_start_clearance {row['clearance_m']:.3f} m: reset of {args.envs} envs {row['reset_ms']:.1f} ms "
              f"(median of {args.repeats}), {row['geometry_calls']} geometry calls")


if __name__ == "__main__":
    main()
