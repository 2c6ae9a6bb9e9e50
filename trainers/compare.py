"""MAPPO vs IPPO vs the joint policy (and the IK, planner and fk_supervised references) on one task and one env-step
budget.

Each trainer is trained over several seeds with :func:`trainers.train.train` (the same default config apart from
the trainer, so the networks, PPO settings and ``num_envs × num_steps_per_env × iterations`` env-steps are equal),
then every run is evaluated on the coal ParallelEnv with the ``marl-arms eval`` code (same episodes for all), the
policy alone and behind the safety filter. The output folder (``results/compare/<task>`` by default) gets:

- ``compare.md``: two tables (policy alone, behind the safety filter) of mean ± 95 % CI (Student t, n - 1 dof) of
  each headline metric, wall time and env-steps, and a reading: which differences from MAPPO are significant
  (Welch's t-test, p < 0.05) and which are not;
- ``rows/<trainer>_<task>_s<seed>.json``: each finished job's row (kept in git, so that a later sitting on a fresh
  machine skips it); the run folders under ``runs/`` are not kept;
- ``runs.csv`` / ``runs.json``: every run's metrics; ``summary.json``: the tables' numbers;
- ``<metric>_vs_<axis>.png``: the training curves kept in each row (``Metrics/final_pos_error_mm``, the error at
  the end of the episodes that ended in an iteration, and ``Metrics/collision_rate`` of the TensorBoard events)
  against env-steps and wall time, one line per trainer with its 95 % CI band (the analogues of the paper's Figs. 6
  and 7), the error on a log scale (geometric mean over seeds).

``quick`` mode (for tests) uses 2 seeds, 16 envs, 2 iterations, 20-step episodes and 4 evaluation episodes,
without ``torch.compile`` (compiling would take longer than the runs); the full mode is ≥ 5 seeds of the
default budget (its run time: docs/results/index.md, the headline comparison).
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats

from marl_arms.config import TASKS
from marl_arms.control.controllers import LoadedController, ik_reference, with_task
from marl_arms.control.planner import planner_reference
from marl_arms.evaluation.metrics import jsonable
from marl_arms.safety.filter import DEFAULT_MARGIN
from trainers.config import TrainConfig, apply_overrides
from trainers.jobs import CURVES, FILTERED, Job, LocalLauncher, RayLauncher, evaluate_both, refresh_curves, run_job
from trainers.loading import from_fk_model
from trainers.presets import default_config
from trainers.registry import TRAINERS
from trainers.release import median_row, release_row
from trainers.runner import atomic_write_text

HEADLINE = ("pos_error_mm_mean", "pos_error_mm_median", "pos_error_mm_p95", "success_rate_5mm", "success_rate_10mm",
            "collision_rate", "self_collision_rate", "success_10mm_no_collision_rate", "safety_filter_interventions",
            "paper_accuracy", "tracking_rms_mm", "train_seconds", "env_steps")
"""The tables' columns (those present in the rows). ``success_rate_*`` count arm-episodes (each arm's final error);
``success_10mm_no_collision_rate`` counts episodes: both arms within 10 mm and no inter-arm or self collision."""
SHARED = ("train_seconds", "env_steps")
"""Columns that are the run's, not the evaluation's (the same in both tables)."""
READING = ("pos_error_mm_mean", "pos_error_mm_p95", "success_rate_10mm", "collision_rate")
"""The figures the reading tests against the first trainer (MAPPO)."""
LOG_CURVES = ("final_pos_error_mm",)
"""Curves drawn on a log scale: the error falls from half a metre to millimetres."""
PERCENT = ("success_rate_5mm", "success_rate_10mm", "collision_rate", "self_collision_rate",
           "success_10mm_no_collision_rate", "safety_filter_interventions")


@dataclass
class CompareSettings:
    """What to compare and with which budget."""

    trainers: tuple[str, ...] = ("mappo", "ippo", "joint", "mappo_lagrangian")
    """Trainers to train (each over ``seeds`` seeds; any of ``TRAINERS``; the first is the reading's baseline)."""
    seeds: int = 5
    """Seeds per trainer (0, 1, ...)."""
    task: str = "reach"
    """``reach``, ``cross`` or ``track``."""
    num_envs: int | None = None
    """Parallel envs (None: the default config's)."""
    iterations: int | None = None
    """PPO iterations (None: enough for ``env_steps``)."""
    env_steps: int = 5_000_000
    """The env-step budget of every run when ``iterations`` is None: ``ceil(env_steps / (num_envs ×
    num_steps_per_env))`` iterations (5,013,504 env-steps at the default 1,024 envs × 24 steps)."""
    eval_episodes: int = 1000
    """Evaluation episodes per run on the coal ParallelEnv."""
    eval_seed: int = 10_000
    """First evaluation seed (all runs meet the same episodes)."""
    safety_margin: float = DEFAULT_MARGIN
    """Clearance (m) the safety filter keeps above D in the evaluation behind it (``--safety-margin``)."""
    device: str = "cpu"
    """Training device."""
    overrides: list[str] = field(default_factory=list)
    """``key=value`` config overrides applied to every run."""
    with_ik: bool = False
    """Add the reference rows of the classical controllers: the IK reference and the OMPL planner (skipped, with a
    message, without OMPL or on a moving-target task)."""
    fk_model: str | None = None
    """Add a row for this fk_supervised model file."""
    jobs: int = 1
    """Local processes running jobs side by side (``launcher: local``)."""
    launcher: str = "local"
    """``local`` or ``ray`` (:mod:`trainers.jobs`)."""
    address: str | None = None
    """``HOST:PORT`` of an existing Ray cluster (``launcher: ray``; None: a local Ray instance)."""
    cpus_per_job: int = 2
    """CPUs each Ray task reserves."""
    gpus_per_job: float = 0.0
    """GPUs each Ray task reserves (set ``--device cuda`` with it)."""
    report_only: bool = False
    """Train nothing: write the tables from the jobs that have finished (the header says how many)."""
    release_dir: str | None = None
    """Release each trainer's median-seed run (by the mean error alone) as ``<release_dir>/<trainer>_<task>``."""

    @classmethod
    def quick(cls, **kwargs) -> CompareSettings:
        """A tiny budget for tests: 2 seeds, 16 envs, 2 iterations, 20-step episodes, 4 evaluation episodes, nothing
        compiled."""
        base = dict(seeds=2, num_envs=16, iterations=2, eval_episodes=4, trainers=("mappo", "ippo", "joint"),
                    overrides=["env.max_steps=20", "compile_env=false", "runner.torch_compile_mode=null"])
        base.update({k: v for k, v in kwargs.items() if v is not None})
        return cls(**base)


def run_config(settings: CompareSettings, trainer: str, seed: int) -> TrainConfig:
    """The resolved config of one run (the default config of ``trainer`` with the shared budget)."""
    values = default_config(trainer, settings.task)
    values.update(seed=seed, device=settings.device)
    values["eval"]["episodes"] = 0
    if settings.num_envs is not None:
        values["num_envs"] = settings.num_envs
    values["time_limit_minutes"] = 0.0  # the same env-step budget for every run, however fast the machine is
    values = apply_overrides(values, settings.overrides)
    per_iteration = values["num_envs"] * values["runner"]["num_steps_per_env"]
    values["iterations"] = settings.iterations or -(-settings.env_steps // per_iteration)
    return TrainConfig.from_dict(values)


def jobs_of(settings: CompareSettings, out_dir: Path) -> list[Job]:
    """The comparison's jobs, seed-major (an interrupted sitting leaves every trainer at about the same number of
    seeds): one per (trainer, seed), each with its run folder under ``out_dir/runs`` and the copy of its row under
    ``out_dir/rows``."""
    names = [(trainer, seed, f"{trainer}_{settings.task}_s{seed}")
             for seed in range(settings.seeds) for trainer in settings.trainers]
    return [Job(trainer, seed, run_config(settings, trainer, seed).to_dict(), str(out_dir / "runs" / name),
                settings.eval_episodes, settings.eval_seed, str(out_dir / "rows" / f"{name}.json"),
                settings.safety_margin)
            for trainer, seed, name in names]


def make_launcher(settings: CompareSettings) -> LocalLauncher | RayLauncher:
    """The launcher of ``settings`` (``local`` with ``jobs`` processes, or ``ray`` at ``address``)."""
    if settings.launcher == "ray":
        return RayLauncher(settings.address, settings.cpus_per_job, settings.gpus_per_job)
    if settings.launcher != "local":
        raise ValueError(f"--launcher must be local or ray, got {settings.launcher!r}")
    return LocalLauncher(settings.jobs)


def planner_row_controller(env, task: str) -> LoadedController | None:
    """The planner reference for ``task``'s row, or None (after a one-line message saying why) without OMPL or on a
    task the planner does not plan (it plans once per episode: static targets only)."""
    try:
        return planner_reference(with_task(env, task))
    except ValueError as exc:  # OMPLMissingError is one: its message names pip install -e ".[planner]"
        print(f"[compare] planner row skipped: {exc}", flush=True)
        return None


def reference_rows(settings: CompareSettings) -> list[dict]:
    """Rows of the IK reference, the planner (with ``with_ik``) and the fk_supervised model (each evaluated once:
    the IK reference is deterministic, the planner's figures vary a little with OMPL's random search)."""
    env = run_config(settings, settings.trainers[0] if settings.trainers else "mappo", 0).env_config()
    loaded = []
    if settings.with_ik:
        loaded.append(ik_reference(with_task(env, settings.task)))
        planner = planner_row_controller(env, settings.task)
        loaded += [planner] if planner is not None else []
    if settings.fk_model:
        loaded.append(from_fk_model(settings.fk_model, task=settings.task))
    rows = []
    for item in loaded:  # the episode length of the RL runs, for the same episodes
        item.env_config = type(env).from_dict({**item.env_config.to_dict(), "max_steps": env.max_steps})
        metrics = evaluate_both(item, settings.eval_episodes, settings.eval_seed, settings.safety_margin)
        metrics.update(trainer=item.name, seed=0, run_dir=item.source, train_seconds=0.0, env_steps=0)
        rows.append(metrics)
    return rows


# ---------------------------------------------------------------------------------------------- statistics
def mean_ci(values: list[float], level: float = 0.95) -> tuple[float, float]:
    """Mean and the half-width of its Student-t confidence interval (NaN half-width for n < 2; NaNs dropped)."""
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size < 2:
        return float(x.mean()), float("nan")
    half = stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size)
    return float(x.mean()), float(half)


def summarise_runs(rows: list[dict], prefix: str = "") -> dict[str, dict]:
    """``{trainer: {"n": seeds, metric: [mean, ci half-width], ...}}`` over each trainer's rows, of the
    :data:`HEADLINE` metrics read as ``prefix + metric`` (``FILTERED``: behind the safety filter; the
    :data:`SHARED` columns are read unprefixed)."""
    out: dict[str, dict] = {}
    for trainer in dict.fromkeys(r["trainer"] for r in rows):
        group = [r for r in rows if r["trainer"] == trainer]
        out[trainer] = {"n": len(group)}
        for key in HEADLINE:
            source = key if key in SHARED else prefix + key
            if any(source in r for r in group):
                out[trainer][key] = list(mean_ci([r.get(source, float("nan")) for r in group]))
    return out


def reading(rows: list[dict], prefix: str = "", level: float = 0.05) -> str:
    """One line: for each trainer against the first one, which :data:`READING` figures differ significantly
    (Welch's t-test over seeds, p < ``level``) and which do not. Trainers with fewer than 2 seeds are left out."""
    trainers = [t for t in dict.fromkeys(r["trainer"] for r in rows)
                if sum(r["trainer"] == t for r in rows) >= 2]
    if len(trainers) < 2:
        return "Fewer than two trainers with ≥ 2 seeds: nothing to test."
    base, parts = trainers[0], []
    for other in trainers[1:]:
        same, differ = [], []
        for key in READING:
            a, b = ([r[prefix + key] for r in rows if r["trainer"] == t and prefix + key in r] for t in (base, other))
            if len(a) < 2 or len(b) < 2:
                continue
            p = _welch_p(a, b)
            (differ if p < level else same).append(f"{key} (p = {p:.2g})")
        parts.append(f"{other} vs {base}: differs in {', '.join(differ) or 'nothing'}; "
                     f"not in {', '.join(same) or 'anything else'}")
    return "Significant at p < " + f"{level:g} (Welch's t over seeds) — " + ". ".join(parts) + "."


def _welch_p(a: list[float], b: list[float]) -> float:
    """Two-sided p-value of Welch's t-test (1.0 when both samples are constant and equal)."""
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return 1.0 if a[0] == b[0] else 0.0
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def _fmt(key: str, mean: float, half: float) -> str:
    scale, fmt = (100.0, "{:.1f} %") if key in PERCENT else (1.0, "{:.2f}")
    if key == "min_clearance_m":
        scale, fmt = 1000.0, "{:.1f} mm"
    if key == "env_steps":
        return f"{mean:,.0f}"
    if key == "paper_accuracy":
        fmt = "{:.4f}"
    text = fmt.format(mean * scale)
    return text if not np.isfinite(half) else f"{text} ± {fmt.format(half * scale).split(' ')[0]}"


def markdown_table(summary: dict[str, dict], header: str) -> str:
    """The comparison table (mean ± 95 % CI over seeds)."""
    keys = [k for k in HEADLINE if any(k in s for s in summary.values())]
    lines = [header, "", "| trainer | seeds | " + " | ".join(keys) + " |", "|---" * (len(keys) + 2) + "|"]
    for trainer, s in summary.items():
        cells = [_fmt(k, *s[k]) if k in s else "–" for k in keys]
        lines.append(f"| {trainer} | {s['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------- curves
def plot_curves(rows: list[dict], out_dir: Path) -> list[Path]:
    """``<metric>_vs_env_steps.png`` and ``<metric>_vs_wall_time.png``: mean over seeds with a 95 % CI band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves: dict[str, list[dict[str, dict[str, np.ndarray]]]] = {}
    for r in rows:
        if r.get("curves"):
            run = {name: {k: np.asarray(v, dtype=float) for k, v in c.items()} for name, c in r["curves"].items()}
            curves.setdefault(r["trainer"], []).append(run)
    written = []
    for metric in CURVES:
        log = metric in LOG_CURVES
        for axis, label in (("env_steps", "env-steps"), ("wall_seconds", "wall time (s)")):
            fig, ax = plt.subplots(figsize=(6, 4))
            for trainer, runs in curves.items():
                _band(ax, [c[metric] for c in runs if metric in c], axis, trainer, log)
            ax.set_xlabel(label)
            ax.set_ylabel(metric.replace("_", " ") + (" (geometric mean, log scale)" if log else ""))
            if log:
                ax.set_yscale("log")
            ax.legend()
            ax.grid(alpha=0.3, which="both")
            path = out_dir / f"{metric}_vs_{'env_steps' if axis == 'env_steps' else 'wall_time'}.png"
            fig.tight_layout()
            fig.savefig(path, dpi=100)
            plt.close(fig)
            written.append(path)
    return written


def _band(ax, runs: list[dict[str, np.ndarray]], axis: str, label: str, log: bool) -> None:
    """One trainer's mean line and 95 % CI band over its runs (each ``{axis: x, "value": y}``), interpolated onto a
    common x grid; with ``log`` the mean and CI are those of log10(y) (a geometric mean, a band that stays > 0)."""
    if not runs:
        return
    hi = min(c[axis][-1] for c in runs)
    lo = max(c[axis][0] for c in runs)
    grid = np.linspace(lo, hi, 50) if hi > lo else np.array([lo])
    ys = np.stack([np.interp(grid, c[axis], c["value"]) for c in runs])
    if log:
        ys = np.log10(np.maximum(ys, 1e-3))
    stats_ = [mean_ci(list(col)) for col in ys.T]
    mean, half = np.array([m for m, _ in stats_]), np.nan_to_num(np.array([h for _, h in stats_]))
    low, high = mean - half, mean + half
    if log:
        mean, low, high = 10.0 ** mean, 10.0 ** low, 10.0 ** high
    (line,) = ax.plot(grid, mean, label=f"{label} (n={len(runs)})", marker="o" if grid.size < 3 else None)
    ax.fill_between(grid, low, high, color=line.get_color(), alpha=0.25)


# ---------------------------------------------------------------------------------------------- outputs
def write_results(rows: list[dict], settings: CompareSettings, out_dir: Path, command: str,
                  partial: str = "") -> dict[str, Path]:
    """Writes the table, CSV/JSON of all runs, the summary and the plots into ``out_dir`` (``partial``: a sentence
    for the header when some jobs have not finished)."""

    out_dir.mkdir(parents=True, exist_ok=True)
    summary = {"alone": summarise_runs(rows), "safety_filter": summarise_runs(rows, FILTERED)}
    header = (f"Task `{settings.task}`, {settings.eval_episodes} evaluation episodes per run on the coal ParallelEnv "
              f"(the same episodes for every run); mean ± 95 % CI (t) over seeds. `{command}`, "
              f"{time.strftime('%Y-%m-%d')}.{partial}")
    text = "\n".join([header, "", markdown_table(summary["alone"], "**Policy alone**"),
                       reading(rows), "", markdown_table(summary["safety_filter"], "**Behind the safety filter**"),
                       reading(rows, FILTERED), ""])
    paths = {"table": out_dir / "compare.md", "csv": out_dir / "runs.csv", "json": out_dir / "runs.json",
             "summary": out_dir / "summary.json"}
    atomic_write_text(text, paths["table"])
    flat = [{k: v for k, v in r.items() if k != "curves"} for r in rows]  # the curves stay in rows/
    atomic_write_text(json.dumps(jsonable({"settings": asdict(settings), "runs": flat}), indent=2), paths["json"])
    atomic_write_text(json.dumps(jsonable(summary), indent=2), paths["summary"])
    _write_csv(rows, paths["csv"])
    for k, p in enumerate(plot_curves(rows, out_dir)):
        paths[f"plot{k}"] = p
    return paths


def _write_csv(rows: list[dict], path: Path) -> None:
    keys = list(dict.fromkeys(k for r in rows for k, v in r.items() if not isinstance(v, dict)))
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def compare(settings: CompareSettings, out_dir: str | Path, command: str = "scripts/compare.py") -> dict[str, Path]:
    """Trains and evaluates every (trainer, seed) as a resumable job (finished ones are skipped, interrupted ones
    resumed: :mod:`trainers.jobs`), adds the reference rows and writes ``out_dir``."""
    out_dir = Path(out_dir)
    jobs, partial = jobs_of(settings, out_dir), ""
    if not settings.report_only:
        make_launcher(settings).map(run_job, jobs)
    found = [refresh_curves(job) for job in jobs]  # the curves as the run folders' events have them
    rows = [row for row in found if row is not None]
    if len(rows) < len(jobs):
        partial = f" Partial: {len(rows)} of {len(jobs)} jobs finished; the same command without `--report-only` "\
                  "trains the rest."
    rows += reference_rows(settings)
    paths = write_results(rows, settings, out_dir, command, partial)
    if settings.release_dir:
        release_medians(rows, settings)
    print(paths["table"].read_text(), flush=True)
    return paths


def release_medians(rows: list[dict], settings: CompareSettings) -> list[Path]:
    """Releases the median-seed run of each trained trainer (:func:`trainers.release.median_row`) whose run folder
    is still on this machine; says which it skips."""
    released = []
    for trainer in settings.trainers:
        group = [r for r in rows if r["trainer"] == trainer]
        if not group:
            continue
        row = median_row(group)
        if not Path(row["run_dir"]).is_dir():
            print(f"[compare] {trainer}: run folder {row['run_dir']} is gone; not released", flush=True)
            continue
        out = release_row(row, Path(settings.release_dir) / f"{trainer}_{settings.task}", FILTERED)
        print(f"[compare] released {trainer} seed {row['seed']} (median mean error) as {out}", flush=True)
        released.append(out)
    return released


def parse_args(argv: list[str] | None = None):
    """Arguments of ``scripts/compare.py`` / ``marl-arms compare``."""
    import argparse

    p = argparse.ArgumentParser(prog="compare", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="tiny budget for tests (2 seeds; not a result)")
    p.add_argument("--trainers", nargs="+", choices=TRAINERS, help="default: mappo ippo joint")
    p.add_argument("--seeds", type=int, help="seeds per trainer (default 5; quick 2)")
    p.add_argument("--task", choices=TASKS, default="reach")
    p.add_argument("--num-envs", type=int)
    p.add_argument("--iterations", type=int, help="PPO iterations per run (default: enough for --env-steps)")
    p.add_argument("--env-steps", type=int, help="env-step budget per run (default 5,000,000)")
    p.add_argument("--eval-episodes", type=int, help="default 1000; quick 4")
    p.add_argument("--device", default="cpu")
    p.add_argument("--set", dest="overrides", action="append", default=None, metavar="KEY=VALUE")
    p.add_argument("--with-ik", action="store_true",
                   help="add the classical reference rows: IK and the OMPL planner (pip install -e '.[planner]')")
    p.add_argument("--fk-model", help="add a row for this fk_supervised model file")
    p.add_argument("--out", help="results folder (default results/compare/<task>)")
    p.add_argument("--safety-margin", type=float, default=DEFAULT_MARGIN,
                   help=f"clearance the safety filter keeps above D in the filtered evaluation, m "
                        f"(default {DEFAULT_MARGIN})")
    p.add_argument("--jobs", type=int, default=1, help="local processes running jobs side by side (default 1)")
    p.add_argument("--launcher", choices=("local", "ray"), default="local",
                   help="run the jobs locally or as Ray tasks (pip install -e '.[ray]')")
    p.add_argument("--address", help="HOST:PORT of an existing Ray cluster (default: a local Ray instance)")
    p.add_argument("--cpus-per-job", type=int, default=2, help="CPUs each Ray task reserves (default 2)")
    p.add_argument("--gpus-per-job", type=float, default=0.0, help="GPUs each Ray task reserves (default 0)")
    p.add_argument("--report-only", action="store_true",
                   help="train nothing: write the tables from the jobs that have finished")
    p.add_argument("--release-dir", help="release each trainer's median-seed run under this folder "
                                         "(e.g. results/policies)")
    return p.parse_args(argv)


def settings_from_args(args) -> CompareSettings:
    """:class:`CompareSettings` from parsed arguments (``--quick`` fills in the tiny budget)."""
    given = dict(trainers=tuple(args.trainers) if args.trainers else None, seeds=args.seeds, task=args.task,
                 num_envs=args.num_envs, iterations=args.iterations, env_steps=args.env_steps,
                 eval_episodes=args.eval_episodes,
                 device=args.device, overrides=args.overrides, with_ik=args.with_ik, fk_model=args.fk_model,
                 jobs=args.jobs, launcher=args.launcher, address=args.address, cpus_per_job=args.cpus_per_job,
                 gpus_per_job=args.gpus_per_job, safety_margin=args.safety_margin, release_dir=args.release_dir,
                 report_only=args.report_only)
    if args.quick:
        settings = CompareSettings.quick(**given)
    else:
        settings = CompareSettings(**{k: v for k, v in given.items() if v is not None})
        if settings.seeds < 5:
            print(f"[compare] warning: {settings.seeds} seeds; the issue asks for >= 5 in a full comparison")
    if settings.seeds < 1 or settings.eval_episodes < 1:
        raise ValueError(f"--seeds and --eval-episodes must be >= 1, got {settings.seeds}, {settings.eval_episodes}")
    if settings.env_steps < 1 or (settings.iterations is not None and settings.iterations < 1):
        raise ValueError(f"--env-steps and --iterations must be >= 1, got {settings.env_steps}, {settings.iterations}")
    return settings


def main(argv: list[str] | None = None) -> int:
    """Runs the comparison; returns 2 for bad arguments."""
    import shlex
    import sys

    args = parse_args(argv)
    command = "python scripts/compare.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    try:
        settings = settings_from_args(args)
        compare(settings, args.out or f"results/compare/{settings.task}", command.strip())
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
