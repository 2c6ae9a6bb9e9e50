"""Which of a controller's failed episodes a classical planner solves: within the horizon, a longer one, or not.

    python -m analysis.planner_labels results/policies/main_mappo_shield_reach [--episodes 1000] [--seed 10000]
        [--long-steps 300] [--planner-time 1.0] [--json out.json]

The controller (a run, a release, anything ``marl-arms eval`` loads) plays ``--episodes`` episodes on the coal
ParallelEnv; an episode fails when an arm ends more than ``success_threshold`` (10 mm) off or any contact (with the
other arm or itself) happens. Each failed episode is then given to the planner (:mod:`marl_arms.control.planner`,
the ``planner`` extra) on the same start and targets with a horizon of ``--long-steps``: it is *solved in the
horizon* when the planner's path needs at most ``max_steps`` steps and its executed episode succeeds, *solved in the
longer horizon* when it needs more but at most ``--long-steps``, and *not solved* otherwise (no path in the time
budget, or the executed episode fails).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import numpy as np

from marl_arms.control.planner import PlannerSettings, PlanningController
from marl_arms.evaluation.episodes import run_episodes
from trainers.loading import load_controller

LABELS = ("in_horizon", "longer_horizon", "not_solved")


def failed_seeds(path: str, episodes: int, seed: int) -> tuple[list[int], object]:
    """The seeds of the controller's failed episodes, and its env config."""
    loaded = load_controller(path)
    config = loaded.env_config
    rec = run_episodes(loaded.controller, config, episodes, seed)
    failed = (rec.final_error > config.success_threshold).any(1) | rec.collided | rec.self_collided.any(1)
    return [seed + int(k) for k in np.flatnonzero(failed)], config


def label(seed: int, config, long_steps: int, time_budget: float) -> dict:
    """The planner's answer to episode ``seed`` of ``config``'s task: its label, path steps and planning time."""
    long = dataclasses.replace(config, max_steps=long_steps, observe_joint_motion=False)
    planner = PlanningController(long, PlannerSettings(time_budget=time_budget))
    rec = run_episodes(planner, long, 1, seed)
    plan = planner.plans[0]
    success = bool((rec.final_error[0] <= config.success_threshold).all() and not rec.collided[0]
                   and not rec.self_collided[0].any())
    if plan.planned and success and plan.steps <= config.max_steps:
        name = "in_horizon"
    elif plan.planned and success:
        name = "longer_horizon"
    else:
        name = "not_solved"
    return {"seed": seed, "label": name, "planned": plan.planned, "steps": plan.steps,
            "planning_ms": plan.planning_ms}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("path", help="run folder, release folder, checkpoint or ONNX file")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--long-steps", type=int, default=300, help="the longer horizon (steps, default 300)")
    p.add_argument("--planner-time", type=float, default=1.0, help="RRT-Connect's time per episode (s)")
    p.add_argument("--json", metavar="FILE", help="write the labels as JSON")
    args = p.parse_args(argv)
    try:
        if args.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
        seeds, config = failed_seeds(args.path, args.episodes, args.seed)
        if args.long_steps < config.max_steps:
            raise ValueError(f"--long-steps must be >= the env's max_steps={config.max_steps}, got {args.long_steps}")
        rows = [label(s, config, args.long_steps, args.planner_time) for s in seeds]
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    counts = {name: sum(r["label"] == name for r in rows) for name in LABELS}
    print(f"{len(seeds)} of {args.episodes} episodes failed (seeds {args.seed}..{args.seed + args.episodes - 1}); "
          f"the planner solves {counts['in_horizon']} within {config.max_steps} steps, {counts['longer_horizon']} "
          f"within {args.long_steps}, and not {counts['not_solved']}")
    for r in rows:
        print(f"  seed {r['seed']}: {r['label']} (path {r['steps']} steps, planned in {r['planning_ms']:.0f} ms)")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump({"episodes": args.episodes, "seed": args.seed, "max_steps": config.max_steps,
                       "long_steps": args.long_steps, "failed": len(seeds), "counts": counts, "rows": rows},
                      handle, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
