"""Throughput of the whole learning loop (rollout + PPO update) for MAPPO's config, lever by lever.

Each variant is MAPPO's preset (``marl-arms config show mappo``, ``--trainer mappo``: the main job's before
shield distillation, which adds one safety-filter call per env-step to the rollout; ``--trainer`` and ``--task`` pick
another) with some ``--set``-style overrides. For each variant and thread count it builds the runner ``--repeats`` times
(seeds 0, 1, ...), runs ``--warmup`` iterations (``torch.compile`` happens there), then times ``--iterations``
iterations and reports the median over the repeats:

* ``learn_env_steps_per_s``: env-steps (one env-step = both arms stepped once) per second of wall time of the
  timed iterations (rollout, GAE, update and rsl-rl's book-keeping);
* ``collect_s`` / ``learn_s``: rsl-rl's own split of an iteration (rollout; GAE + update);
* ``iterations_13_min``: 780 s divided by the seconds per iteration (the main job's time limit, startup excluded);
* ``speedup``: against the first variant at the same thread count and number of processes.

Each measurement runs in a new process (``torch.compile``'s caches of one runner would slow the next). With
``--processes N`` (N > 1) it runs N copies of each measurement side by side, each in its own process with the
given thread count (the repeat's seed and the next N-1), and times their iterations from a common start: the figures are
then per process (``seconds_per_iteration``, the split, ``iterations_13_min``: the median over the processes) and in
all (``learn_env_steps_per_s``: the processes' env-steps per second added up). That is the question of how to use a
small CPU for a grid of runs: one run on all cores, or several runs on one core each.

The default variants add the levers one at a time, from rsl-rl's plain ``PPO`` in fp32 (the config before the
levers) to today's default, and then take each lever out of the default again.

Each variant runs its update in the precision the main job would run it in: on a device without native bf16 (a CPU
without oneDNN's bf16 kernels) ``bf16_fallback`` turns ``use_mixed_precision`` off, as ``trainers.train`` does
(:func:`trainers.train.resolve_precision`), so a bf16 variant there measures the fp32 update; ``--set
bf16_fallback=false`` measures the emulated bf16 update instead. Each row names the precision that ran (``precision``:
``bf16`` or ``fp32``).

    python -m benchmarks.bench_train [--iterations 4] [--warmup 2] [--repeats 3] [--threads 2 1] [--processes 1 2]
        [--trainer mappo] [--task reach]
        [--variant NAME=KEY=VALUE,KEY=VALUE ...] [--set KEY=VALUE ...] [--json]
    python -m benchmarks.bench_train --markdown results/bench_train.json    # the table of a saved --json output
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import multiprocessing
import queue
import statistics
import time
from pathlib import Path
from typing import Any

import torch

from marl_arms.config import TASKS
from marl_arms.envs.batched_env import reuse_freed_memory
from trainers.config import TrainConfig, apply_overrides
from trainers.presets import default_config
from trainers.registry import TRAINERS
from trainers.train import build_runner, resolve_precision, seed_everything

TIME_LIMIT_S = 780.0
BEFORE = ["runner.algorithm.class_name=PPO", "runner.algorithm.use_mixed_precision=false",
          "runner.torch_compile_mode=null", "compile_env=false"]
"""The levers all off: the main job's config before this benchmark existed (commit 42a96c3)."""
VARIANTS: dict[str, list[str]] = {
    "before: rsl-rl PPO, fp32": BEFORE,
    "+ index_select mini-batches": BEFORE[1:],
    "+ bf16 update": BEFORE[2:],
    "+ torch.compile models": BEFORE[3:],
    "+ torch.compile env = the default": [],
    "default, fp32 update": ["runner.algorithm.use_mixed_precision=false"],
    "default, models not compiled": ["runner.torch_compile_mode=null"],
    "default, rsl-rl PPO": ["runner.algorithm.class_name=PPO"],
}


def parse_variant(text: str) -> tuple[str, list[str]]:
    """``NAME=KEY=VALUE,KEY=VALUE`` -> ``(NAME, ["KEY=VALUE", ...])``."""
    name, _, sets = text.partition("=")
    if not name or not sets:
        raise argparse.ArgumentTypeError(f"--variant expects NAME=KEY=VALUE[,KEY=VALUE...], got {text!r}")
    return name, sets.split(",")


def time_iterations(config: TrainConfig, seed: int, warmup: int, iterations: int,
                    barrier: Any = None) -> dict[str, float]:
    """Builds a runner, runs ``warmup`` iterations, then times ``iterations`` more.

    Args:
        barrier: A ``multiprocessing.Barrier`` waited on between the warm-up and the timed iterations (side-by-side
            processes start their timed iterations together), or None.

    Returns:
        ``{"seconds_per_iteration", "collect_s", "learn_s"}`` of the timed iterations (medians for the split).
    """
    seed_everything(seed)
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the models and each iteration
        runner = build_runner(config, None, config.device, seed)
        split: list[tuple[float, float]] = []
        runner.logger.log = lambda **kw: split.append((kw["collect_time"], kw["learn_time"]))
        runner.learn(warmup, init_at_random_ep_len=True)
        split.clear()
        if barrier is not None:
            barrier.wait()
        start = time.perf_counter()
        runner.learn(iterations)
        seconds = (time.perf_counter() - start) / iterations
    return {"seconds_per_iteration": seconds, "collect_s": statistics.median(c for c, _ in split),
            "learn_s": statistics.median(u for _, u in split)}


def _side_by_side_worker(config: TrainConfig, threads: int, seed: int, warmup: int, iterations: int,
                         barrier: Any, results: Any) -> None:
    """One of the side-by-side processes of :func:`time_side_by_side`: its figures go into the ``results`` queue."""
    torch.set_num_threads(threads)
    reuse_freed_memory()
    results.put(time_iterations(config, seed, warmup, iterations, barrier))


def time_side_by_side(config: TrainConfig, threads: int, processes: int, warmup: int, iterations: int,
                      first_seed: int = 0) -> list[dict[str, float]]:
    """:func:`time_iterations` in ``processes`` new processes at once (seeds ``first_seed``, ``first_seed + 1``, ...),
    timed from a common start. Every measurement runs in new processes, also with one: ``torch.compile``'s state from an
    earlier runner in the same process (dynamo's recompile limit) would otherwise slow the later measurements.

    Returns:
        One dict of figures per process.
    """
    context = multiprocessing.get_context("spawn")
    barrier, results = context.Barrier(processes), context.Queue()
    workers = [context.Process(target=_side_by_side_worker,
                               args=(config, threads, seed, warmup, iterations, barrier, results))
               for seed in range(first_seed, first_seed + processes)]
    for worker in workers:
        worker.start()
    figures: list[dict[str, float]] = []
    while len(figures) < processes:
        try:
            figures.append(results.get(timeout=1.0))
        except queue.Empty:
            failed = [w.exitcode for w in workers if w.exitcode not in (None, 0)]
            if failed:  # the others would wait at the barrier for good
                for worker in workers:
                    worker.terminate()
                raise RuntimeError(f"a side-by-side benchmark process failed (exit code {failed[0]})") from None
    for worker in workers:
        worker.join()
    return figures


def combine(figures: list[dict[str, float]], per_iteration: int) -> dict[str, float]:
    """One repeat's figures from those of its side-by-side processes.

    Args:
        figures: :func:`time_iterations`' dict of each process.
        per_iteration: Env-steps of one iteration of one process.

    Returns:
        ``total``: the processes' env-steps per second added up; ``seconds_per_iteration``, ``collect_s``,
        ``learn_s``: the medians over the processes.
    """
    return {"total": sum(per_iteration / f["seconds_per_iteration"] for f in figures),
            **{key: statistics.median(f[key] for f in figures) for key in ("seconds_per_iteration", "collect_s",
                                                                            "learn_s")}}


def precision(config: TrainConfig) -> str:
    """``"bf16"`` where ``config``'s PPO update runs in bf16 (rsl-rl's ``use_mixed_precision``), else ``"fp32"``."""
    return "bf16" if config.runner["algorithm"].get("use_mixed_precision", False) else "fp32"


def resolved_config(overrides: list[str], args: argparse.Namespace) -> TrainConfig:
    """The config of a variant as the main job runs it on ``config.device``: the preset of ``--trainer`` and
    ``--task``, the ``--set`` and the variant's overrides, then the trainer's bf16 fallback
    (:func:`trainers.train.resolve_precision`; its note is not printed, :func:`precision` names the result)."""
    defaults = default_config(args.trainer, args.task)
    config = TrainConfig.from_dict(apply_overrides(defaults, [*args.overrides, *overrides]))
    with contextlib.redirect_stdout(io.StringIO()):  # the fallback's note (once per variant) would garble --json
        return resolve_precision(config, config.device)


def measure(overrides: list[str], threads: int, args: argparse.Namespace, processes: int = 1) -> dict[str, Any]:
    """The median figures of one variant at ``threads`` torch threads, in ``processes`` processes side by side.

    ``learn_env_steps_per_s`` is the processes' throughput added up; the other figures are per process (medians);
    ``precision``: the update's precision that ran (:func:`resolved_config`).
    """
    config = resolved_config(overrides, args)
    per_iteration = config.num_envs * config.runner["num_steps_per_env"]
    repeats = []
    for seed in range(args.repeats):
        figures = time_side_by_side(config, threads, processes, args.warmup, args.iterations, first_seed=seed)
        repeats.append(combine(figures, per_iteration))
    seconds = statistics.median(r["seconds_per_iteration"] for r in repeats)
    return {"learn_env_steps_per_s": statistics.median(r["total"] for r in repeats), "seconds_per_iteration": seconds,
            "collect_s": statistics.median(r["collect_s"] for r in repeats),
            "learn_s": statistics.median(r["learn_s"] for r in repeats),
            "iterations_13_min": TIME_LIMIT_S / seconds, "precision": precision(config)}


def markdown(rows: list[dict]) -> str:
    """The results as a markdown table (with a column of processes where any row ran side by side, and one of the
    update's precision where the rows name it: saved outputs from before it was recorded have none)."""
    side_by_side = any(r.get("processes", 1) > 1 for r in rows)
    named = any("precision" in r for r in rows)
    lines = ["| variant | threads |" + (" processes |" if side_by_side else "") + (" update |" if named else "")
             + " env-steps/s | s / iteration (collect + learn) | iterations in 13 min | speedup |",
             "|---|---|" + ("---|" if side_by_side else "") + ("---|" if named else "") + "---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['variant']} | {r['threads']} | " + (f"{r.get('processes', 1)} | " if side_by_side else "")
                     + (f"{r.get('precision', '?')} | " if named else "")
                     + f"{r['learn_env_steps_per_s']:,.0f} | "
                     f"{r['seconds_per_iteration']:.3f} ({r['collect_s']:.3f} + {r['learn_s']:.3f}) | "
                     f"{r['iterations_13_min']:.0f} | {r['speedup']:.2f}x |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, default=4, help="timed iterations per run")
    p.add_argument("--warmup", type=int, default=2, help="untimed iterations first (compilation happens here)")
    p.add_argument("--repeats", type=int, default=3, help="runs per variant (the median is reported)")
    p.add_argument("--threads", type=int, nargs="+", default=[2, 1], help="torch thread counts to measure")
    p.add_argument("--trainer", choices=TRAINERS, default="mappo", help="whose embedded default config (default mappo)")
    p.add_argument("--task", choices=TASKS, default="reach", help="task of the config (default reach)")
    p.add_argument("--processes", type=int, nargs="+", default=[1],
                   help="copies of each measurement run side by side, one process each (env-steps/s added up)")
    p.add_argument("--variant", type=parse_variant, action="append", default=None,
                   help="NAME=KEY=VALUE,... instead of the default variants (repeatable)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override applied to every variant")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--markdown", metavar="JSON_FILE", help="print the table of a saved --json output and exit")
    args = p.parse_args(argv)
    if args.markdown:
        print(markdown(json.loads(Path(args.markdown).read_text())["variants"]))
        return
    for key in ("iterations", "warmup", "repeats"):
        if getattr(args, key) < (0 if key == "warmup" else 1):
            p.error(f"--{key} must be >= {0 if key == 'warmup' else 1}, got {getattr(args, key)}")
    bad = [n for n in args.processes + args.threads if n < 1]
    if bad:
        p.error(f"--processes and --threads must be >= 1, got {bad[0]}")
    reuse_freed_memory()
    variants = dict(args.variant) if args.variant else VARIANTS
    rows = []
    for threads in args.threads:
        for processes in args.processes:
            first = None
            for name, overrides in variants.items():
                row = {"variant": name, "threads": threads, "processes": processes, "overrides": overrides,
                       **measure(overrides, threads, args, processes)}
                first = first or row["learn_env_steps_per_s"]
                row["speedup"] = row["learn_env_steps_per_s"] / first
                rows.append(row)
                if not args.json:
                    print(f"{name} ({threads} threads, {processes} processes, {row['precision']} update): "
                          f"{row['learn_env_steps_per_s']:,.0f} env-steps/s", flush=True)
    default = next((r for r in rows if not r["overrides"]), rows[0])
    if args.json:
        print(json.dumps({"learn_env_steps_per_s": default["learn_env_steps_per_s"], "threads": default["threads"],
                          "variants": rows}, indent=2))
    else:
        print(markdown(rows))


if __name__ == "__main__":
    main()
