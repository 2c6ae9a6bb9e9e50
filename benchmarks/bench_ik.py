"""Benchmarks the damped-least-squares IK reference (``marl_arms.control.ik``) on the environment's targets.

Targets are drawn like the environment's reach targets (uniform joint angles within Table 1's ranges, FK in the
world; ``--free-targets`` keeps only collision-free source angles, as ``DualArmSim.sample_episode`` does). Prints the
position error in mm (mean, median, p95, max, share below 0.1 mm / 1 mm), the time per solve (one arm) and the
share of target pairs whose solutions collide (clearance or self distance below D), for the plain per-arm solver
and the collision-aware (null-space) variant.

Example::

    python -m benchmarks.bench_ik --targets 1000 --json
"""

from __future__ import annotations

import argparse
import json

import torch

from marl_arms.config import EnvConfig
from marl_arms.control.ik import collision_share, random_configs, solve_ik_pair
from marl_arms.robot.kinematics import end_effector_position


def parse_args() -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--targets", type=int, default=1000, help="target pairs (both arms)")
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--restarts", type=int, default=8)
    p.add_argument("--damping", type=float, default=0.01)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--free-targets", action="store_true", help="only collision-free source angles")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    return p.parse_args()


def make_targets(n: int, env: EnvConfig, bases: torch.Tensor, seed: int, free: bool) -> torch.Tensor:
    """World targets of both arms. Shape: (n, 2, 3)."""
    gen = torch.Generator().manual_seed(seed)
    q = random_configs((4 * n if free else n, 2), gen, bases)
    if free:
        from marl_arms.control.ik import pair_distances

        clearance, self_d = pair_distances(q, bases, env.link_radii)
        d = env.collision_threshold
        q = q[(clearance >= d) & (self_d >= d).all(-1)][:n]
    return end_effector_position(q, bases)


def summary(result, bases: torch.Tensor, env: EnvConfig) -> dict[str, float]:
    """Error statistics (mm), time per solve (ms) and collision share of one solver's result."""
    err = result.error.flatten() * 1e3
    return {
        "err_mean_mm": float(err.mean()), "err_median_mm": float(err.median()),
        "err_p95_mm": float(torch.quantile(err, 0.95)), "err_max_mm": float(err.max()),
        "share_below_0.1mm": float((err < 0.1).double().mean()), "share_below_1mm": float((err < 1.0).double().mean()),
        "ms_per_solve": 1e3 * result.seconds_per_solve,
        "collision_share": collision_share(result.q, bases, env.link_radii, env.collision_threshold),
    }


def main() -> None:
    """Entry point."""
    args = parse_args()
    env = EnvConfig()
    bases = torch.as_tensor(env.resolved_base_poses())
    targets = make_targets(args.targets, env, bases, args.seed + 12345, args.free_targets)  # not the starts' seed
    kwargs = {"iterations": args.iterations, "restarts": args.restarts, "damping": args.damping, "seed": args.seed}
    report = {"targets": int(targets.shape[0]), "free_targets": args.free_targets, **kwargs,
              "torch_threads": torch.get_num_threads()}
    for name, aware in (("dls", False), ("dls_collision_aware", True)):
        result = solve_ik_pair(targets, bases, env.link_radii, env.collision_threshold, collision_aware=aware,
                               **kwargs)
        report[name] = summary(result, bases, env)
    if args.json:
        print(json.dumps(report, indent=1))
        return
    print({k: v for k, v in report.items() if not isinstance(v, dict)})
    for name in ("dls", "dls_collision_aware"):
        r = report[name]
        print(f"{name:20s} err mean {r['err_mean_mm']:.4f} mm  median {r['err_median_mm']:.2e}  p95 "
              f"{r['err_p95_mm']:.2e}  max {r['err_max_mm']:.3f}  <0.1mm {r['share_below_0.1mm']:.3f}  "
              f"{r['ms_per_solve']:.3f} ms/solve  colliding {r['collision_share']:.3f}")


if __name__ == "__main__":
    main()
