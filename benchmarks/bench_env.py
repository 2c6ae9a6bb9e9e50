"""Throughput of the dual-arm environments and the measured work-area overlap.

Prints env-steps/s (one env-step = both arms stepped once, resets included) as the median of ``--repeats`` timed
runs under uniform random actions:

* the ParallelEnv (numpy + coal, one env), the naive-motion collision share of the default layout and, per arm, the
  share of reach targets past the mid-plane and in front of the shoulders
  (:func:`marl_arms.evaluation.layout_stats.target_sides`);
* the batched torch env at 1,024 / 4,096 / 16,384 envs with each collision backend (``torch``, ``coal``), eager, and
  with ``torch.compile`` (torch backend; compile time excluded, compiled results checked against eager first);
* the collision kernels alone at 4,096 envs (torch closed form vs the coal functor loop) and their ratio;
* the rsl-rl adapters (multi-agent and joint) at 4,096 envs.

It calls :func:`marl_arms.envs.batched_env.reuse_freed_memory` first (glibc keeps freed blocks: eager temporaries then
reuse warm pages) and uses one torch thread unless ``--threads`` says otherwise.

``--json`` prints the same figures as one flat JSON object (e.g. ``batched_torch_4096_env_steps_per_s``,
``batched_coal_4096_env_steps_per_s``). ``--quick`` measures 4,096 envs only, with shorter runs.

    python -m benchmarks.bench_env [--seconds 1] [--repeats 3] [--threads 1] [--quick] [--no-compile] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from marl_arms import parallel_env
from marl_arms.config import EnvConfig
from marl_arms.envs.batched_env import BatchedDualArmEnv, reuse_freed_memory
from marl_arms.evaluation.layout_stats import naive_motion_collision_share, target_sides
from trainers.rsl_rl_env import JointVecEnv, MultiAgentVecEnv

SIZES = (1024, 4096, 16384)
BACKENDS = ("torch", "coal")


def parallel_env_rate(seconds: float, seed: int = 0, config: EnvConfig | None = None) -> float:
    """env-steps/s of the ParallelEnv (of ``config``; the defaults when None) under uniform random actions, resets
    included."""
    env = parallel_env(config)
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


def timed_rate(step: Callable[[int], object], rows_per_step: int, seconds: float, repeats: int) -> float:
    """Median over ``repeats`` runs of ``rows_per_step * steps / s``; each run lasts ``seconds`` (3 steps minimum)."""
    for k in range(3):  # warm-up
        step(k)
    rates = []
    for _ in range(repeats):
        steps, start = 0, time.perf_counter()
        while steps < 3 or time.perf_counter() - start < seconds:
            step(steps)
            steps += 1
        rates.append(rows_per_step * steps / (time.perf_counter() - start))
    return statistics.median(rates)


def random_actions(shape: tuple[int, ...], count: int = 8, seed: int = 0) -> list[torch.Tensor]:
    """A pool of uniform random actions in [-1, 1] to cycle through."""
    g = torch.Generator().manual_seed(seed)
    return [torch.rand(shape, generator=g) * 2 - 1 for _ in range(count)]


def batched_rate(num_envs: int, backend: str, seconds: float, repeats: int, compile: bool = False,
                 task: str = "reach") -> float:
    """env-steps/s of :class:`BatchedDualArmEnv` (float32, CPU)."""
    env = BatchedDualArmEnv(EnvConfig(task=task), num_envs, collision_backend=backend, compile=compile)
    pool = random_actions((num_envs, 2, 7))
    if compile:
        check_compiled(env, pool[0])
    return timed_rate(lambda k: env.step(pool[k % len(pool)]), num_envs, seconds, repeats)


def check_compiled(env: BatchedDualArmEnv, actions: torch.Tensor) -> None:
    """Compiles (first call) and checks the compiled transition against eager on the same state."""
    compiled, eager = env._transition_fn(actions), env._transition(actions)
    for a, b in zip(compiled[:7], eager[:7]):
        if not torch.allclose(a.double(), b.double(), atol=1e-4):
            raise RuntimeError(f"compiled step differs from eager by {(a.double() - b.double()).abs().max():.3g}")


def kernel_times_ms(num_envs: int, repeats: int) -> dict[str, float]:
    """Median time of one collision evaluation of ``num_envs`` configurations per backend (FK included)."""
    out = {}
    for backend in BACKENDS:
        env = BatchedDualArmEnv(None, num_envs, collision_backend=backend)
        q = env._q.clone()
        times = []
        for _ in range(max(repeats, 5)):
            start = time.perf_counter()
            env._geometry(q)
            times.append(time.perf_counter() - start)
        out[backend] = 1e3 * statistics.median(times)
    return out


def adapter_rates(num_envs: int, seconds: float, repeats: int, compile: bool) -> dict[str, float]:
    """env-steps/s through the rsl-rl adapters (agent-rows are counted as env-steps / 2)."""
    out = {}
    for name, make, shape in (("multi_agent", MultiAgentVecEnv, (2 * num_envs, 7)),
                              ("joint", JointVecEnv, (num_envs, 14))):
        vec = make(BatchedDualArmEnv(None, num_envs, compile=compile))
        pool = random_actions(shape)
        out[name] = timed_rate(lambda k, vec=vec, pool=pool: vec.step(pool[k % len(pool)]), num_envs, seconds,
                               repeats)
    return out


def measure(args: argparse.Namespace) -> dict[str, float]:
    """All figures as one flat dict."""
    sizes = (4096,) if args.quick else SIZES
    figures: dict[str, float] = {"torch_threads": torch.get_num_threads()}
    figures["parallel_env_steps_per_s"] = statistics.median(
        [parallel_env_rate(args.seconds, seed=k) for k in range(args.repeats)])
    figures["naive_motion_collision_share"] = naive_motion_collision_share(episodes=args.episodes)
    figures["naive_motion_collision_share_cross"] = naive_motion_collision_share(episodes=args.episodes, task="cross")
    for arm, sides in target_sides(episodes=args.episodes).items():
        figures[f"reach_target_past_mid_plane_share_{arm}"] = sides["past_mid_plane"]
        figures[f"reach_target_front_share_{arm}"] = sides["front"]
    for n in sizes:
        for backend in BACKENDS:
            figures[f"batched_{backend}_{n}_env_steps_per_s"] = batched_rate(n, backend, args.seconds, args.repeats)
        if not args.no_compile:
            figures[f"batched_torch_compiled_{n}_env_steps_per_s"] = batched_rate(
                n, "torch", args.seconds, args.repeats, compile=True)
    figures["batched_torch_track_4096_env_steps_per_s"] = batched_rate(4096, "torch", args.seconds, args.repeats,
                                                                       task="track")
    kernels = kernel_times_ms(4096, args.repeats)
    figures["collision_torch_4096_ms"], figures["collision_coal_4096_ms"] = kernels["torch"], kernels["coal"]
    figures["collision_torch_vs_coal_speedup_4096"] = kernels["coal"] / kernels["torch"]
    for name, rate in adapter_rates(4096, args.seconds, args.repeats, not args.no_compile).items():
        figures[f"rsl_rl_{name}_4096_env_steps_per_s"] = rate
    return figures


def report(figures: dict[str, float], args: argparse.Namespace) -> None:
    """Human-readable lines."""
    print(f"torch threads: {figures['torch_threads']}; freed memory kept: {bool(figures['malloc_reuse'])}; "
          f"medians of {args.repeats} x {args.seconds:g} s")
    print(f"ParallelEnv, random actions: {figures['parallel_env_steps_per_s']:,.0f} env-steps/s")
    print(f"naive joint-space motion through a collision: {100 * figures['naive_motion_collision_share']:.1f} % "
          f"of {args.episodes} reach episodes, {100 * figures['naive_motion_collision_share_cross']:.1f} % of cross")
    print("reach targets past the mid-plane (on the other arm's side) / in front of the shoulders: " + ", ".join(
        f"{arm} {100 * figures[f'reach_target_past_mid_plane_share_{arm}']:.1f} / "
        f"{100 * figures[f'reach_target_front_share_{arm}']:.1f} %" for arm in ("arm_0", "arm_1")))
    for key, value in figures.items():
        if key.startswith(("batched_", "rsl_rl_")):
            print(f"{key.removesuffix('_env_steps_per_s'):>40}: {value:>12,.0f} env-steps/s")
    print(f"collision kernel at 4096 envs (FK included): torch {figures['collision_torch_4096_ms']:.2f} ms, "
          f"coal loop {figures['collision_coal_4096_ms']:.1f} ms, "
          f"ratio {figures['collision_torch_vs_coal_speedup_4096']:.0f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=1.0, help="length of one timed run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs; the median is reported")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes for the naive-motion collision share")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch intra-op threads (1: on a shared 2-core machine more threads spin and stall)")
    parser.add_argument("--quick", action="store_true", help="4,096 envs only, 0.5 s runs")
    parser.add_argument("--no-compile", action="store_true", help="skip the torch.compile figures")
    parser.add_argument("--json", action="store_true", help="print one flat JSON object")
    args = parser.parse_args()
    if args.quick:
        args.seconds, args.episodes = min(args.seconds, 0.5), min(args.episodes, 200)
    torch.set_num_threads(args.threads)
    tuned = reuse_freed_memory()
    figures = {"malloc_reuse": float(tuned), **measure(args)}
    if args.json:
        print(json.dumps(figures))
    else:
        report(figures, args)


if __name__ == "__main__":
    main()
