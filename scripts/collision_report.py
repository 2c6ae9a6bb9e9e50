"""Where a controller touches the other arm: one line per colliding evaluation episode.

    python scripts/collision_report.py RUN_DIR [--episodes 1000] [--seed 10000] [--safety-filter]

Runs the same seeded coal ParallelEnv episodes as ``marl-arms eval`` and prints, for each episode with a step below
D: the first and last such step, how many steps, the clearance at the start, its minimum and at the end, and both
arms' final errors; then a summary (collisions in the first 5 steps, median start clearance of colliding episodes
against all).
"""

from __future__ import annotations

import argparse

import numpy as np

from marl_arms.parallel_env import AGENTS, DualArmParallelEnv
from marl_arms.safety import FilteredController
from trainers.loading import load_controller


def clearance_traces(controller, config, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Clearance of every step (m; (E, T + 1), step 0 = the start) and final errors (m; (E, 2))."""
    envs = [DualArmParallelEnv(config) for _ in range(episodes)]
    for k, env in enumerate(envs):
        env.reset(seed=seed + k)
    clearance = np.zeros((episodes, config.max_steps + 1))
    clearance[:, 0] = [e.sim.clearance for e in envs]
    for t in range(config.max_steps):
        obs = np.stack([e.sim.observations() for e in envs])
        actions = np.asarray(controller(obs, np.stack([e.state() for e in envs])), dtype=np.float64)
        for k, env in enumerate(envs):
            env.step({a: actions[k, i] for i, a in enumerate(AGENTS)})
        clearance[:, t + 1] = [e.sim.clearance for e in envs]
    return clearance, np.stack([e.sim.pos_error for e in envs])


def report(clearance: np.ndarray, errors: np.ndarray, threshold: float, seed: int) -> str:
    """The per-episode lines and the summary as text."""
    below = clearance < threshold
    hit = np.flatnonzero(below.any(1))
    lines = [f"{'seed':>6} {'first':>5} {'last':>5} {'steps':>5} {'start mm':>9} {'min mm':>8} {'end mm':>8} "
             f"{'final error mm (arm_0, arm_1)':>30}"]
    for k in hit:
        steps = np.flatnonzero(below[k])
        c = clearance[k] * 1000
        lines.append(f"{seed + k:>6} {steps[0]:>5} {steps[-1]:>5} {len(steps):>5} {c[0]:>9.1f} {c.min():>8.1f} "
                     f"{c[-1]:>8.1f} {errors[k, 0] * 1000:>14.1f} {errors[k, 1] * 1000:>15.1f}")
    early = int((below[hit, :6].any(1)).sum()) if len(hit) else 0
    lines.append(f"{len(hit)} of {len(clearance)} episodes collided; {early} of them within the first 5 steps")
    if len(hit):
        lines.append(f"median start clearance: {np.median(clearance[hit, 0]) * 1000:.1f} mm (colliding), "
                     f"{np.median(clearance[:, 0]) * 1000:.1f} mm (all)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", help="run folder, checkpoint, ONNX file or fk_supervised model")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--safety-filter", action="store_true", help="behind the safety filter (marl_arms.safety)")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    loaded = load_controller(args.run)
    controller = loaded.controller
    if args.safety_filter:
        controller = FilteredController(controller, loaded.env_config)
    clearance, errors = clearance_traces(controller, loaded.env_config, args.episodes, args.seed)
    print(report(clearance, errors, loaded.env_config.collision_threshold, args.seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
