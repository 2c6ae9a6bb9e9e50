"""Why a controller fails episodes: one line per failed evaluation episode, and whether its lagging arm stalled.

    python scripts/failure_report.py RUN_DIR [--episodes 1000] [--seed 10000] [--safety-filter]

Runs the same seeded coal ParallelEnv episodes as ``marl-arms eval``. An episode fails when an arm ends more than
``success_threshold`` (10 mm) off or any step is below D (the crossing task's episode success, negated). For each
failed episode it prints the lagging arm (the one farther off at the end), its error at 50, 70, 85 and 100 % of the
episode, the other arm's final error and whether the arms collided; then a summary: how many failed episodes end
with the other arm at its target, and how many lagging arms *stalled* (their error shrank by less than
``STALL_SHARE`` over the last 30 % of the episode: stuck, not slow) against those still closing in.
"""

from __future__ import annotations

import argparse

import numpy as np

from marl_arms.parallel_env import AGENTS, DualArmParallelEnv
from marl_arms.safety import FilteredController
from trainers.loading import load_controller

CHECKPOINTS = (0.5, 0.7, 0.85, 1.0)
"""Shares of the episode at which the lagging arm's error is printed."""
STALL_SHARE = 0.1
"""A lagging arm whose error shrank by less than this share over the last 30 % of the episode stalled."""


def error_traces(controller, config, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Both arms' errors at every step (m; (E, T + 1, 2), step 0 = the start) and whether each episode collided."""
    envs = [DualArmParallelEnv(config) for _ in range(episodes)]
    for k, env in enumerate(envs):
        env.reset(seed=seed + k)
    errors = np.zeros((episodes, config.max_steps + 1, 2))
    errors[:, 0] = [e.sim.pos_error for e in envs]
    collided = np.array([e.sim.clearance < config.collision_threshold for e in envs])
    for t in range(config.max_steps):
        obs = np.stack([e.sim.observations() for e in envs])
        actions = np.asarray(controller(obs, np.stack([e.state() for e in envs])), dtype=np.float64)
        for k, env in enumerate(envs):
            env.step({a: actions[k, i] for i, a in enumerate(AGENTS)})
        errors[:, t + 1] = [e.sim.pos_error for e in envs]
        collided |= [e.sim.clearance < config.collision_threshold for e in envs]
    return errors, collided


def report(errors: np.ndarray, collided: np.ndarray, success_threshold: float, seed: int) -> str:
    """The per-episode lines and the summary as text."""
    steps = errors.shape[1] - 1
    final = errors[:, -1]
    failed = np.flatnonzero((final > success_threshold).any(1) | collided)
    at = [round(share * steps) for share in CHECKPOINTS]
    late = round(0.7 * steps)
    lines = [f"{'seed':>6} {'arm':>4} " + " ".join(f"{f'@{round(100 * c)}%':>8}" for c in CHECKPOINTS)
             + f" {'other':>7} {'collided':>8}  (errors in mm)"]
    stalled = other_there = 0
    for k in failed:
        arm = int(final[k].argmax())
        trace = errors[k, :, arm] * 1000
        stall = trace[-1] > (1.0 - STALL_SHARE) * trace[late] and final[k, arm] > success_threshold
        stalled += int(stall)
        other_there += int(final[k, 1 - arm] <= success_threshold)
        lines.append(f"{seed + k:>6} {arm:>4} " + " ".join(f"{trace[t]:>8.1f}" for t in at)
                     + f" {final[k, 1 - arm] * 1000:>7.1f} {'yes' if collided[k] else 'no':>8}"
                     + ("  stalled" if stall else ""))
    lines.append(f"{len(failed)} of {len(errors)} episodes failed; in {other_there} of them the other arm ended within "
                 f"{success_threshold * 1000:g} mm; {stalled} lagging arms stalled over the last 30 % of the episode")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", help="run folder, checkpoint, ONNX file or fk_supervised model")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--safety-filter", action="store_true", help="evaluate behind the safety filter")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    loaded = load_controller(args.run)
    controller = loaded.controller
    if args.safety_filter:
        controller = FilteredController(controller, loaded.env_config)
    errors, collided = error_traces(controller, loaded.env_config, args.episodes, args.seed)
    print(report(errors, collided, loaded.env_config.success_threshold, args.seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
