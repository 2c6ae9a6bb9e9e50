"""The ``marl-arms`` command: ``eval`` (on the coal ParallelEnv, the referee), ``export`` (ONNX) and ``compare``.

    marl-arms eval RUN_DIR_OR_CHECKPOINT [--episodes 1000] [--task reach|track] [--seed S] [--json out.json]
        [--render out.gif --render-episodes 3] [--device cpu] [--onnx policy.onnx] [--kind ...]
        [--safety-filter [--safety-margin 0.003]] [--max-steps N] [--batched [--referee-episodes]]
    marl-arms eval RUN --batched --episodes 100000   # the batched env: ~14x faster, contact rates with bounds
    marl-arms eval RUN --batched --referee-episodes  # the coal evaluation's episodes, stepped on the batched env
    marl-arms eval --kind ik [--task ...]          # the IK reference (ik_plain: without the clearance repair)
    marl-arms eval --kind tracker --task track [--action-mode task]   # the classical tracker
    marl-arms eval --kind planner [--planner-time 1.0]   # IK goals + an OMPL path (pip install -e ".[planner]")
    marl-arms eval model.pt                        # an fk_supervised model file is detected by its format tag
    marl-arms export RUN_DIR [--out policy.onnx]
    marl-arms compare [--quick] ...                # = python scripts/compare.py
    marl-arms config show TRAINER [--task T] [--config FILE] [--set k=v ...] [--json]   # a resolved config
    marl-arms config reference                     # docs/configuration.md, from the code

Bad inputs (a missing path, a file holding pickled code, a truncated file, a checkpoint of another trainer) print
``error: <path>: <reason>`` and exit with status 2; nothing from such a file is executed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch
import yaml

from marl_arms.config import ACTION_MODES, TARGETS, TASKS, EnvConfig
from marl_arms.control.controllers import REFERENCES, LoadedController, reference_controller
from marl_arms.control.planner import PlanningController, format_planner, silence_exit_messages
from marl_arms.evaluation.episodes import format_table
from marl_arms.evaluation.gif import render_gif
from marl_arms.evaluation.metrics import jsonable
from marl_arms.evaluation.referee import evaluate_loaded
from trainers.compare import main as compare_main
from trainers.config import TrainConfig, apply_overrides
from trainers.export import env_dims, export_onnx, max_abs_difference
from trainers.loading import FACTORIES, load_controller
from trainers.policy import load_run
from trainers.presets import default_config, resolve_file
from trainers.registry import TRAINERS
from trainers.runner import atomic_write_text


def _eval_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate a run, checkpoint, ONNX file, fk_supervised model or the IK reference")
    p.add_argument("path", nargs="?", help="run folder (latest checkpoint), model_<it>.pt, .onnx or fk model file")
    p.add_argument("--episodes", type=int, default=1000, help="evaluation episodes (default 1000)")
    p.add_argument("--task", choices=TASKS, help="task (default: the one it was trained on)")
    p.add_argument("--seed", type=int, default=10_000, help="seed of the first episode (default 10000)")
    p.add_argument("--json", metavar="FILE", help="write the metrics as JSON")
    p.add_argument("--render", metavar="GIF", help="write an animated GIF of the first episodes")
    p.add_argument("--render-episodes", type=int, default=3, help="episodes in the GIF (default 3)")
    p.add_argument("--device", default="cpu", help="torch device of the policy (default cpu)")
    p.add_argument("--onnx", metavar="FILE", help="evaluate this exported policy with onnxruntime")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: small batches)")
    p.add_argument("--safety-filter", action="store_true",
                   help="put the safety filter (marl_arms.safety.filter) between the controller and the env")
    p.add_argument("--safety-margin", type=float, default=0.003,
                   help="clearance the safety filter keeps above D, m (default 0.003)")
    p.add_argument("--kind", choices=sorted([*FACTORIES, *REFERENCES]),
                   help="controller kind (default: detected from the path); ik, ik_plain, tracker, "
                        "tracker_no_feedforward, tracker_plain (no joint-limit weights) and planner (IK goals and an "
                        "OMPL RRT-Connect path, docs/planner.md) are classical references that need no path")
    p.add_argument("--planner-time", type=float, metavar="SECONDS",
                   help="with --kind planner: RRT-Connect's solve budget per episode (default 1.0); the planner "
                        "block gives the share planned within 1 s, 10 s (those up to the budget) and the budget")
    p.add_argument("--action-mode", choices=ACTION_MODES,
                   help="action mode of a classical reference's env (default delta); a trained run keeps its own")
    p.add_argument("--target", choices=TARGETS,
                   help="target of a classical reference's env (default position); a trained run keeps its own")
    p.add_argument("--batched", action="store_true",
                   help="run the episodes on the batched env (the same env stepped as tensors, ~14x faster; its own "
                        "draws from the reset distribution, not the coal episodes of --seed) and print the contact "
                        "counts with their 95%% upper bounds: for rare contacts, e.g. --episodes 100000")
    p.add_argument("--referee-episodes", action="store_true",
                   help="with --batched: play the coal evaluation's episodes of --seed.. (its figures, to float "
                        "rounding, in a fraction of its time) instead of the batched env's own draws")
    p.add_argument("--obstacles", metavar="FILE",
                   help="an obstacle scenario for a classical reference's env: a file of configs/obstacles/ (its "
                        "env.obstacles); a trained run keeps its own")
    p.add_argument("--dynamics", choices=("kinematic", "torque"),
                   help="a classical reference's arms: kinematic (default) or torque-driven (docs/dynamics.md); a "
                        "trained run keeps its own")
    p.add_argument("--max-steps", type=int,
                   help="episode horizon of the evaluation (default: the env's own); a policy that observes its time "
                        "left sees it over this horizon")


def _export_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export a run's actor to ONNX (policy.onnx + policy.onnx.data)")
    p.add_argument("path", help="run folder or model_<it>.pt")
    p.add_argument("--out", help="output .onnx file or folder (default: the run folder)")


def _config_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print a resolved train config, or the configuration reference")
    actions = p.add_subparsers(dest="action", required=True)
    show = actions.add_parser("show", help="the resolved config of a trainer's preset on a task (as a run gets it)")
    show.add_argument("trainer", choices=TRAINERS)
    show.add_argument("--task", choices=TASKS, default="reach", help="task (default reach)")
    show.add_argument("--config", metavar="FILE", help="a partial config file layered over the preset")
    show.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                      help="override a value, e.g. --set runner.algorithm.learning_rate=3e-4 (repeatable)")
    show.add_argument("--json", action="store_true", help="JSON instead of YAML")
    actions.add_parser("reference", help="every config key with its default and meaning (Markdown)")


def run_config(args: argparse.Namespace) -> int:
    """``marl-arms config show|reference``."""
    if args.action == "reference":
        from trainers.config_reference import markdown  # parses the config classes' source: only here

        print(markdown(), end="")
        return 0
    values = (resolve_file(args.config, args.trainer, args.task) if args.config
              else default_config(args.trainer, args.task))
    config = TrainConfig.from_dict(apply_overrides(values, args.overrides)).to_dict()
    print(json.dumps(config, indent=1) if args.json else yaml.safe_dump(config, sort_keys=False), end="")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``marl-arms`` argument parser (``compare`` passes its arguments through)."""
    parser = argparse.ArgumentParser(prog="marl-arms", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    _eval_parser(sub)
    _export_parser(sub)
    _config_parser(sub)
    sub.add_parser("compare", help="MAPPO vs IPPO vs joint over seeds (see scripts/compare.py --help)",
                   add_help=False)
    return parser


def resolve_controller(args: argparse.Namespace) -> LoadedController:
    """The controller named by ``eval``'s arguments.

    Raises:
        ValueError: for a missing or bad path, or contradicting arguments.
    """
    if args.planner_time is not None and args.kind != "planner":
        raise ValueError("--planner-time is for --kind planner")
    if args.kind in REFERENCES:
        options = {"time_budget": args.planner_time} if args.planner_time is not None else {}
        return reference_controller(args.kind, args.task, args.action_mode, args.target, options,
                                    scenario_file(args.obstacles), args.dynamics)
    if args.action_mode or args.target or args.obstacles or args.dynamics:
        raise ValueError(f"--action-mode, --target, --obstacles and --dynamics are for the classical references "
                         f"{list(REFERENCES)}; a trained controller runs in the env it was trained for")
    if args.onnx:
        loaded = load_controller(args.onnx, kind="onnx", task=args.task)
        _check_onnx_matches_run(args.path, loaded)
        return loaded
    if not args.path:
        raise ValueError("eval needs RUN_DIR_OR_CHECKPOINT (or --onnx FILE, or --kind ik)")
    return load_controller(args.path, kind=args.kind, task=args.task, device=args.device)


def scenario_file(path: str | None) -> dict | None:
    """The obstacle scenario of a file (its ``env.obstacles``, or a top-level ``obstacles``); None for no file.

    Raises:
        ValueError: naming a file without an obstacle scenario.
    """
    if path is None:
        return None
    values = yaml.safe_load(Path(path).read_text()) or {}
    scenario = (values.get("env") or {}).get("obstacles", values.get("obstacles"))
    if not isinstance(scenario, dict):
        raise ValueError(f"--obstacles {path}: no obstacle scenario (env.obstacles) in the file")
    return scenario


def _check_onnx_matches_run(path: str | None, loaded: LoadedController) -> None:
    if not path:
        return
    config_path = Path(path) / "config.yaml" if Path(path).is_dir() else Path(path).parent / "config.yaml"
    if not config_path.is_file():
        raise ValueError(f"{path}: no config.yaml to check --onnx {loaded.source} against")
    trainer = TrainConfig.from_yaml(str(config_path)).trainer
    if trainer != loaded.name:
        raise ValueError(f"--onnx {loaded.source} holds a {loaded.name!r} policy but {config_path} is {trainer!r}")


def with_horizon(loaded: LoadedController, max_steps: int | None) -> LoadedController:
    """``loaded`` evaluated over ``max_steps`` steps per episode (None: its env's own horizon).

    Raises:
        ValueError: for a horizon the env does not allow (it names the value).
    """
    if max_steps is None:
        return loaded
    config = EnvConfig.from_dict({**loaded.env_config.to_dict(), "max_steps": max_steps})
    return dataclasses.replace(loaded, env_config=config)


def run_eval(args: argparse.Namespace) -> int:
    """``marl-arms eval``."""
    torch.set_num_threads(max(1, args.threads))
    loaded = with_horizon(resolve_controller(args), args.max_steps)
    metrics = evaluate_loaded(loaded, args.episodes, args.seed, args.safety_margin if args.safety_filter else None,
                              args.batched, args.referee_episodes)
    if isinstance(loaded.controller, PlanningController):
        silence_exit_messages()
        metrics["planner"] = loaded.controller.summary(loaded.env_config.max_steps)
    behind = " behind the safety filter" if args.safety_filter else ""
    seeds = f"seeds {args.seed}..{args.seed + args.episodes - 1}"
    where = (f"the coal evaluation's episodes ({seeds}) on the batched env (float64, torch capsule distances)"
             if args.referee_episodes else
             f"{args.episodes:,} episodes of the batched env (float64, torch capsule distances), batch seeds from "
             f"{args.seed}" if args.batched else f"{seeds}, coal ParallelEnv")
    print(f"{loaded.name} ({loaded.source or 'reference'}){behind} on {metrics['task']}, {where}")
    print(format_table(metrics))
    if "planner" in metrics:
        print(format_planner(metrics["planner"]))
    if args.json:
        atomic_write_text(json.dumps(jsonable(metrics), indent=2, allow_nan=False), args.json)
        print(f"wrote {args.json}")
    if args.render:
        render_gif(loaded.controller, loaded.env_config, args.render, args.render_episodes, args.seed)
        print(f"wrote {args.render}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    """``marl-arms export``: writes the ONNX file and prints its largest difference from torch."""
    config, actor, checkpoint = load_run(args.path)
    out = Path(args.out) if args.out else checkpoint.parent / "policy.onnx"
    if out.suffix != ".onnx":
        out = out / "policy.onnx"
    export_onnx(actor, config, out)
    print(f"exported {checkpoint} ({config.trainer}) to {out}; "
          f"max |onnx - torch| = {max_abs_difference(actor, config.trainer, out, **env_dims(config.env_config())):.2e}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``marl-arms``; returns the exit status (2 for bad inputs)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["compare"]:
        return compare_main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        return {"eval": run_eval, "export": run_export, "config": run_config}[args.command](args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
