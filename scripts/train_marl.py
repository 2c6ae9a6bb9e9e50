"""The main job: train MAPPO with shield distillation (or another trainer) on the dual-arm task, then evaluate it.

With no arguments: ``mappo_shield`` (MAPPO with the safety filter in the loop and shield distillation) on ``reach``
with its preset (``configs/``, layered over the base config by ``trainers/presets.py``; ``marl-arms config show``
prints it) on CPU, then a 1,000-episode evaluation on the coal ParallelEnv, the policy alone and behind the filter.
``--config FILE`` takes a partial file, layered over the preset of its ``trainer`` and ``env.task``.

    python scripts/train_marl.py [--trainer mappo|ippo|joint|mappo_lagrangian|ippo_lagrangian|mappo_shield]
        [--task reach|cross|track] [--config FILE]
        [--seed S] [--device cpu|cuda] [--num-envs N] [--iterations I] [--run-dir DIR] [--resume RUN_DIR]
        [--set key.sub=value ...]

Multi-GPU: ``torchrun --nproc_per_node=N scripts/train_marl.py --device cuda``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from marl_arms.config import TASKS
from trainers.config import TrainConfig, apply_overrides
from trainers.presets import MAIN_JOB, default_config, resolve_file
from trainers.registry import TRAINERS
from trainers.train import train


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", help="YAML train config, whole or partial (layered over the preset of its trainer and "
                   "task; default: the preset of --trainer on --task)")
    p.add_argument("--trainer", choices=TRAINERS,
                   help="mappo_shield (default), mappo, ippo, joint, mappo_lagrangian, ippo_lagrangian")
    p.add_argument("--task", choices=TASKS, help="reach (default), cross or track")
    p.add_argument("--seed", type=int)
    p.add_argument("--device", help="cpu (default) or cuda[:k]")
    p.add_argument("--num-envs", type=int)
    p.add_argument("--iterations", type=int)
    p.add_argument("--run-dir", help="run folder (default: runs/<trainer>_<task>_<time>)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its latest checkpoint")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set runner.algorithm.learning_rate=3e-4 (repeatable)")
    p.add_argument("--no-eval", action="store_true", help="skip the final evaluation")
    return p.parse_args(argv)


def resolve_config(args: argparse.Namespace) -> TrainConfig:
    """Base config (resumed run, file over its preset, or the preset), then flags, then ``--set`` overrides."""
    if args.resume:
        values = TrainConfig.from_yaml(str(Path(args.resume) / "config.yaml")).to_dict()
    elif args.config:
        values = resolve_file(args.config, args.trainer, args.task)
    else:
        values = default_config(args.trainer or MAIN_JOB, args.task or "reach")
    if args.task:
        values["env"]["task"] = args.task
        if args.task != "reach":
            values["reset"]["close_start_share"] = 0.0  # a reach curriculum; track episodes start on their trajectory
    for flag, key in (("seed", "seed"), ("device", "device"), ("num_envs", "num_envs"), ("iterations", "iterations")):
        if getattr(args, flag) is not None:
            values[key] = getattr(args, flag)
    return TrainConfig.from_dict(apply_overrides(values, args.overrides))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        config = resolve_config(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    run_dir = Path(args.resume or args.run_dir or
                   f"runs/{config.trainer}_{config.env['task']}_{time.strftime('%Y%m%d-%H%M%S')}")
    print(f"[marl_arms] run folder: {run_dir}", flush=True)
    try:
        train(config, run_dir, resume=bool(args.resume), evaluate_after=not args.no_eval)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
