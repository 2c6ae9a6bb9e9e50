"""Speed of the arms' inverse dynamics: Pinocchio's RNEA (the referee) against its batched torch twin.

Prints, as the median of ``--repeats`` timed runs of at least ``--seconds`` each, arm-states per second (one state =
one arm's q, q̇, q̈ → τ, friction included) of

* Pinocchio, one ``pin.rnea`` call per arm and state from Python (what the coal evaluation does every step);
* the torch twin (:class:`marl_arms.robot.torch_dynamics.TorchDualArmDynamics`) on (N, 2, 7) batches of N = 1,024 /
  4,096 / 16,384 env-states, float64 and float32, eager, on one torch thread unless ``--threads`` says otherwise.

``--json`` prints the same figures as one flat JSON object (e.g. ``torch_float64_4096_states_per_s``).

    python -m benchmarks.bench_dynamics [--seconds 1] [--repeats 3] [--threads 1] [--sizes 1024 4096 16384] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.robot.dynamics import DualArmDynamics
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER
from marl_arms.robot.torch_dynamics import TorchDualArmDynamics

SIZES = (1024, 4096, 16384)
PINOCCHIO_STATES = 256
"""Env-states per timed Pinocchio call (two arm-states each)."""


def random_states(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(q, q̇, q̈)`` of ``n`` env-states within Table 1's ranges, |q̇| <= 1 rad/s, |q̈| <= 20 rad/s². Each (n, 2, 7)."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(JOINT_LOWER, JOINT_UPPER, (n, 2, 7)), rng.uniform(-1, 1, (n, 2, 7)),
            rng.uniform(-20, 20, (n, 2, 7)))


def median_rate(call: Callable[[], object], states_per_call: int, seconds: float, repeats: int) -> float:
    """Median over ``repeats`` runs of arm-states/s; each run lasts ``seconds`` (3 calls minimum), after a warm-up."""
    call()
    rates = []
    for _ in range(repeats):
        calls, start = 0, time.perf_counter()
        while calls < 3 or time.perf_counter() - start < seconds:
            call()
            calls += 1
        rates.append(states_per_call * calls / (time.perf_counter() - start))
    return statistics.median(rates)


def pinocchio_rate(seconds: float, repeats: int) -> float:
    """Arm-states/s of :meth:`DualArmDynamics.joint_torques` (a Python loop of ``pin.rnea``)."""
    model = DualArmDynamics(EnvConfig().resolved_base_poses())
    q, qd, qdd = random_states(PINOCCHIO_STATES)
    return median_rate(lambda: model.joint_torques(q, qd, qdd), 2 * PINOCCHIO_STATES, seconds, repeats)


def torch_rate(n: int, dtype: torch.dtype, seconds: float, repeats: int) -> float:
    """Arm-states/s of :meth:`TorchDualArmDynamics.joint_torques` on (n, 2, 7) batches."""
    twin = TorchDualArmDynamics(EnvConfig().resolved_base_poses(), dtype=dtype)
    q, qd, qdd = (torch.as_tensor(x, dtype=dtype) for x in random_states(n))
    with torch.inference_mode():
        return median_rate(lambda: twin.joint_torques(q, qd, qdd), 2 * n, seconds, repeats)


def measure(sizes: tuple[int, ...], seconds: float, repeats: int) -> dict[str, float]:
    """Every figure of the benchmark, flat."""
    out = {"pinocchio_states_per_s": pinocchio_rate(seconds, repeats)}
    for dtype in (torch.float64, torch.float32):
        for n in sizes:
            out[f"torch_{str(dtype)[6:]}_{n}_states_per_s"] = torch_rate(n, dtype, seconds, repeats)
    return out


def report(figures: dict[str, float], sizes: tuple[int, ...]) -> str:
    """The figures as a table, with each torch row's speed-up over Pinocchio."""
    base = figures["pinocchio_states_per_s"]
    lines = [f"{'inverse dynamics (arm-states/s, median)':<46}{'rate':>14}{'vs pin':>10}",
             f"{'pinocchio, pin.rnea per state':<46}{base:>14,.0f}{1.0:>9.1f}x"]
    for dtype in ("float64", "float32"):
        for n in sizes:
            rate = figures[f"torch_{dtype}_{n}_states_per_s"]
            lines.append(f"{f'torch twin {dtype}, {n} envs x 2 arms':<46}{rate:>14,.0f}{rate / base:>9.1f}x")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Parses the arguments and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="length of one timed run (s)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per figure (the median is printed)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES), help="env-states per torch batch")
    parser.add_argument("--json", action="store_true", help="print one flat JSON object instead of the table")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.seconds <= 0 or args.threads < 1 or min(args.sizes) < 1:
        parser.error("--repeats, --threads and --sizes must be >= 1 and --seconds > 0")
    torch.set_num_threads(args.threads)
    figures = measure(tuple(args.sizes), args.seconds, args.repeats)
    print(json.dumps(figures) if args.json else report(figures, tuple(args.sizes)))


if __name__ == "__main__":
    main()
