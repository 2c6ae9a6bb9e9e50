"""The comparison's runs as independent, resumable jobs, and the launchers that run them.

A :class:`Job` is one (trainer, task, seed): a resolved train config and its own run folder. :func:`run_job` makes a
job idempotent:

* ``row.json`` in the run folder, written atomically after the evaluation, holds the job's result (the policy alone,
  behind the safety filter, and its training curves) and the config it came from; a copy goes to ``row_copy`` (the
  comparison keeps them under ``<out>/rows/``, which is committed, while run folders are not). A job whose row
  (either copy) matches its config is **skipped** (its row is read back);
* a run folder with checkpoints of the same ``config.yaml`` (or that config with the update in fp32, as
  :func:`trainers.train.resolve_precision` runs it on a CPU without native bf16) but no row was interrupted: it is
  **resumed** from its latest checkpoint (optimizer, normalisers and iteration restored by
  :func:`trainers.train.train`), and its ``train_seconds`` counts the earlier sittings too (:func:`sittings_seconds`);
* anything else starts fresh (a run folder of another config is refused rather than overwritten).

Launchers run a list of jobs and return their rows in order: :class:`LocalLauncher` (``--jobs N`` local processes;
1 runs them in this process) and :class:`RayLauncher` (``--launcher ray [--address HOST:PORT]``: Ray tasks on an
existing cluster, or a local Ray instance, each pinned to ``cpus_per_job`` CPUs and ``gpus_per_job`` GPUs; an
optional extra, ``pip install -e ".[ray]"``). Each job's training runs on the devices of the process it lands in
(a job's ``device: cuda`` trains on the GPU Ray gave it); multi-GPU training of one run stays rsl-rl's torchrun path.
"""

from __future__ import annotations

import json
import multiprocessing
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from marl_arms.control.controllers import LoadedController
from marl_arms.evaluation.metrics import jsonable
from marl_arms.evaluation.referee import evaluate_loaded
from marl_arms.safety.filter import DEFAULT_MARGIN
from trainers.config import TrainConfig
from trainers.loading import load_controller
from trainers.runner import atomic_write_text, latest_checkpoint
from trainers.train import fp32_fallback, train

ROW_FILE = "row.json"
"""A finished job's result in its run folder."""

FILTERED = "filtered_"
"""Prefix of a row's metrics behind the safety filter (``filtered_pos_error_mm_mean``, ...)."""

CURVES = {"final_pos_error_mm": "Metrics/final_pos_error_mm", "collision_rate": "Metrics/collision_rate"}
"""Training curves kept in a row: name -> TensorBoard tag (the error at the last step of the episodes that ended in
an iteration's rollout, the figure the evaluation reports, and the share of them with a collision)."""


@dataclass(frozen=True)
class Job:
    """One run of the comparison.

    Attributes:
        trainer: The trainer's name (``mappo``, ``ippo``, ``joint``, ``mappo_lagrangian``, ...).
        seed: The run's seed.
        config: The resolved train config as a plain dict (``TrainConfig.to_dict()``).
        run_dir: The run folder.
        eval_episodes: Evaluation episodes on the coal ParallelEnv.
        eval_seed: First evaluation seed (every job meets the same episodes).
        row_copy: Where a second copy of ``row.json`` goes (None: none).
        safety_margin: Clearance (m) the safety filter keeps above D in the evaluation behind it (``--safety-margin``).
    """

    trainer: str
    seed: int
    config: dict
    run_dir: str
    eval_episodes: int
    eval_seed: int
    row_copy: str | None = None
    safety_margin: float = DEFAULT_MARGIN


def _normal(values: dict | None) -> dict | None:
    """A stored config as the current code resolves it (the flat keys of older rows included); as stored when it no
    longer loads (a retired option), so that it matches nothing."""
    if not isinstance(values, dict):
        return values
    try:
        return jsonable(TrainConfig.from_dict(values).to_dict())
    except ValueError:
        return values


def _finished_row(job: Job) -> Path | None:
    """The first of the run folder's ``row.json`` and ``job.row_copy`` that holds a row of ``job.config``."""
    for path in (Path(job.run_dir) / ROW_FILE, Path(job.row_copy) if job.row_copy else None):
        if path is not None and path.is_file() and (
                _normal(json.loads(path.read_text()).get("config")) == _normal(jsonable(job.config))):
            return path
    return None


def finished_row(job: Job) -> dict | None:
    """The row of a finished ``job`` (None when it has not finished)."""
    path = _finished_row(job)
    return None if path is None else json.loads(path.read_text())["row"]


def job_state(job: Job) -> str:
    """``done`` (a matching row), ``resume`` (checkpoints of the same config) or ``new``.

    Raises:
        ValueError: when the run folder holds a run of another config.
    """
    run_dir = Path(job.run_dir)
    config_path = run_dir / "config.yaml"
    if _finished_row(job) is not None:
        return "done"
    if config_path.is_file() and latest_checkpoint(run_dir) is not None:
        stored = _normal(yaml.safe_load(config_path.read_text()))
        if stored not in (_normal(job.config), _normal(fp32_fallback(job.config))):
            raise ValueError(f"{run_dir}: holds a run of another config; use another --out or remove it")
        return "resume"
    return "new"


def run_job(job: Job) -> dict:
    """Trains (or resumes, or skips) ``job``, evaluates it like ``marl-arms eval`` (alone, then behind the safety
    filter, on the same episodes) and returns its row: the metrics alone, the filtered ones with the
    :data:`FILTERED` prefix, and ``curves`` (:func:`read_curves`)."""
    run_dir = Path(job.run_dir)
    state = job_state(job)
    print(f"[compare] {job.trainer} seed {job.seed}: {state} ({run_dir})", flush=True)
    if state == "done":
        return finished_row(job)
    config = TrainConfig.from_dict(job.config)
    earlier = sittings_seconds(run_dir) if state == "resume" else 0.0
    start = time.perf_counter()
    train(config, run_dir, resume=state == "resume", evaluate_after=False)
    seconds = earlier + time.perf_counter() - start
    metrics = evaluate_both(load_controller(run_dir, task=config.env["task"]), job.eval_episodes, job.eval_seed,
                            job.safety_margin)
    per_iteration = config.num_envs * config.runner["num_steps_per_env"]
    metrics.update(trainer=job.trainer, seed=job.seed, run_dir=str(run_dir), train_seconds=seconds,
                   env_steps=config.iterations * per_iteration, seconds_per_iteration=seconds / config.iterations,
                   iterations_done=config.iterations, resumed=state == "resume", train_seconds_earlier=earlier,
                   curves=read_curves(run_dir, per_iteration))
    row = jsonable(metrics)
    _write_row(job, {"config": jsonable(job.config), "row": row})
    return row


def evaluate_both(loaded: LoadedController, episodes: int, seed: int, safety_margin: float) -> dict:
    """``loaded`` on the same episodes alone and behind the safety filter: the metrics alone, and the numeric ones
    behind the filter with the :data:`FILTERED` prefix."""
    metrics = evaluate_loaded(loaded, episodes, seed)
    filtered = evaluate_loaded(loaded, episodes, seed, safety_margin)
    metrics.update({FILTERED + k: v for k, v in filtered.items() if isinstance(v, (int, float))})
    return metrics


def _event_files(run_dir: str | Path) -> list[Path]:
    """The run's TensorBoard event files, one per sitting, in the order they were written (their names start with the
    creation time in seconds)."""
    return sorted(Path(run_dir).glob("events.out.tfevents.*"))


def _span(path: Path) -> tuple[float, float]:
    """First and last wall time of one event file (s); ``(0, 0)`` when it holds no event."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader  # heavy; only here

    times = [event.wall_time for event in EventFileLoader(str(path)).Load()]
    return (min(times), max(times)) if times else (0.0, 0.0)


def sittings_seconds(run_dir: str | Path) -> float:
    """Training time already spent in ``run_dir``: the sum over its TensorBoard event files (one per sitting) of the
    span from the first to the last event. An interrupted job's ``train_seconds`` adds this to the time of the
    sitting that finishes it (the earlier sittings' start-up before their first event is not counted: seconds)."""
    return sum(last - first for first, last in map(_span, _event_files(run_dir)))


def read_curves(run_dir: str | Path, per_iteration: int) -> dict[str, dict[str, list[float]]]:
    """Training curves of one run from its TensorBoard events: for each :data:`CURVES` name, ``env_steps``,
    ``wall_seconds`` (training time: from the first event, the idle time between the sittings of a resumed run left
    out, as in :func:`sittings_seconds`) and ``value``, one entry per iteration that logged it. A step logged twice
    (the iterations redone after a resume) keeps its last value."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # heavy; only here

    points: dict[str, dict[int, tuple[float, float]]] = {name: {} for name in CURVES}
    earlier = 0.0  # training seconds of the sittings before this file's
    for path in _event_files(run_dir):
        first, last = _span(path)
        acc = EventAccumulator(str(path), size_guidance={"scalars": 0})
        acc.Reload()
        tags = set(acc.Tags().get("scalars", []))
        for name, tag in CURVES.items():
            for e in acc.Scalars(tag) if tag in tags else ():
                points[name][e.step] = (earlier + e.wall_time - first, e.value)  # the last write of a step wins
        earlier += last - first
    return {name: {"env_steps": [float((s + 1) * per_iteration) for s in sorted(p)],
                   "wall_seconds": [float(p[s][0]) for s in sorted(p)],
                   "value": [float(p[s][1]) for s in sorted(p)]}
            for name, p in points.items() if p}


def refresh_curves(job: Job) -> dict | None:
    """The row of a finished ``job`` with its curves read again from the run folder's events when the folder is
    still here (both row files rewritten); the stored row when it is not; None when the job has not finished."""
    path = _finished_row(job)
    if path is None:
        return None
    data = json.loads(path.read_text())
    config = TrainConfig.from_dict(job.config)
    if not any(Path(job.run_dir).glob("events.out.tfevents.*")):
        return data["row"]
    data["row"]["curves"] = read_curves(job.run_dir, config.num_envs * config.runner["num_steps_per_env"])
    _write_row(job, data)
    return data["row"]


def _write_row(job: Job, data: dict) -> None:
    """Writes ``data`` (config and row) atomically to the run folder's ``row.json`` and to ``job.row_copy``."""
    text = json.dumps(data, indent=2)
    for path in (Path(job.run_dir) / ROW_FILE, Path(job.row_copy) if job.row_copy else None):
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(text, path)


class LocalLauncher:
    """Runs jobs in ``jobs`` local processes (1: one after the other in this process).

    Args:
        jobs: Number of processes (>= 1). 1 is fastest where one training already uses every core.
    """

    def __init__(self, jobs: int = 1) -> None:
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ValueError(f"--jobs must be an integer >= 1, got {jobs!r}")
        self.jobs = jobs

    def map(self, fn: Callable[[Job], dict], jobs: Sequence[Job]) -> list[dict]:
        """``[fn(job) for job in jobs]``, in order."""
        if self.jobs == 1:
            return [fn(job) for job in jobs]
        with ProcessPoolExecutor(self.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            return list(pool.map(fn, jobs))


class RayLauncher:
    """Runs jobs as Ray tasks (an existing cluster at ``address``, or a local instance when None).

    Args:
        address: ``HOST:PORT`` of a running Ray cluster; None starts (or joins) a local one.
        cpus_per_job: CPUs each task reserves (and its training uses).
        gpus_per_job: GPUs each task reserves (0 on CPU-only clusters).
        init_kwargs: Extra arguments of ``ray.init`` (e.g. ``num_cpus`` for a local instance).
    """

    def __init__(self, address: str | None = None, cpus_per_job: int = 1, gpus_per_job: float = 0.0,
                 init_kwargs: dict[str, Any] | None = None) -> None:
        try:
            import ray  # optional extra: pip install -e ".[ray]"
        except ImportError as exc:
            raise ValueError('--launcher ray needs Ray: pip install -e ".[ray]"') from exc
        if cpus_per_job < 1 or gpus_per_job < 0:
            raise ValueError(f"cpus_per_job must be >= 1 and gpus_per_job >= 0, got {cpus_per_job}, {gpus_per_job}")
        self.ray, self.cpus_per_job, self.gpus_per_job = ray, cpus_per_job, gpus_per_job
        if not ray.is_initialized():
            ray.init(address=address, **(init_kwargs or {}))

    def map(self, fn: Callable[[Job], dict], jobs: Sequence[Job]) -> list[dict]:
        """``[fn(job) for job in jobs]`` as Ray tasks, in order (Ray sets each worker's thread count to its CPUs)."""
        remote = self.ray.remote(num_cpus=self.cpus_per_job, num_gpus=self.gpus_per_job)(fn)
        return self.ray.get([remote.remote(job) for job in jobs])
