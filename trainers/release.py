"""Released policies: a trained run packed for use without training (``results/policies/<name>/``).

A release holds what ``marl-arms eval`` and the ONNX runtime need and nothing else: the final checkpoint without
optimizer state (actor, critic(s) and their normalisers, the iteration, λ for a constrained run), the run's
``config.yaml`` and ``eval.json`` (the figures docs/results/index.md quotes), the ONNX export of the actor, and
``smoke.json``: the metrics of the first :data:`SMOKE_EPISODES` evaluation episodes, which a test recomputes from the
release to the last digit (same episodes, same deterministic policy).

    python scripts/release_policy.py RUN_DIR NAME        # -> results/policies/NAME/

The comparison (``scripts/compare.py --release-dir results/policies``) releases one policy per trainer: the run of
its median seed (:func:`median_row`), with an ``eval.json`` written from the job's row (:func:`eval_of_row`) when the
run folder has none.
"""

from __future__ import annotations

import json
import platform
import shutil
from pathlib import Path

import torch

from marl_arms.evaluation.metrics import jsonable
from marl_arms.evaluation.referee import evaluate_loaded
from trainers.export import export_onnx
from trainers.loading import load_controller
from trainers.policy import load_run, resolve_checkpoint
from trainers.runner import atomic_torch_save, atomic_write_text, safe_load_checkpoint

SMOKE_EPISODES = 5
"""Evaluation episodes recorded in ``smoke.json`` (and re-run by the test)."""
DROPPED = ("optimizer_state_dict", "cost_optimizer_state_dict")
"""Checkpoint entries a release leaves out (only training needs them)."""


def cpu_vendor() -> str:
    """This CPU's vendor as Linux names it (``GenuineIntel``, ``AuthenticAMD``; ``/proc/cpuinfo``), else
    :func:`platform.processor`'s answer (may be empty)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("vendor_id"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def float_kernel_kind(capability: str | None = None, vendor: str | None = None) -> str:
    """The kind of float kernels that decides a release's smoke figures: torch's ``get_cpu_capability()`` (``AVX2``,
    ``AVX512``), except that an AVX-512 CPU that is not Intel's counts as ``AVX2``: such a CPU reproduces an AVX2
    machine's figures to the last digit, not an Intel AVX-512 machine's, most likely because MKL takes its AVX2
    kernels on CPUs that are not Intel's (the machines: docs/notebook/machines.md).

    Args:
        capability: torch's CPU capability; None: this machine's.
        vendor: the CPU vendor (:func:`cpu_vendor`); None: this machine's.
    """
    capability = capability or torch.backends.cpu.get_cpu_capability()
    vendor = cpu_vendor() if vendor is None else vendor
    return "AVX2" if capability.startswith("AVX512") and vendor != "GenuineIntel" else capability


def smoke_file(folder: str | Path, kind: str | None = None) -> Path:
    """Where a release keeps the smoke figures of one CPU kind: ``smoke_<kind>.json`` (``kind``:
    :func:`float_kernel_kind`, ``AVX2`` or ``AVX512``; None: this machine's). The last digits of the figures depend on
    the CPU's float kernels (AVX2 and Intel's AVX-512 round differently, and a closed-loop episode can amplify
    that), so each kind has its own file; ``smoke.json`` holds the figures of the machine that made the release."""
    return Path(folder) / f"smoke_{kind or float_kernel_kind()}.json"


def smoke_metrics(path: str | Path, eval_seed: int) -> dict:
    """Metrics of the first :data:`SMOKE_EPISODES` episodes from ``eval_seed`` of the policy at ``path``."""
    metrics = evaluate_loaded(load_controller(path), SMOKE_EPISODES, eval_seed)
    return {k: v for k, v in jsonable(metrics).items() if k not in ("source", "eval_seconds")}


def median_row(rows: list[dict], key: str = "pos_error_mm_mean") -> dict:
    """The row whose ``key`` is the median of ``rows`` (the lower middle one for an even count).

    Raises:
        ValueError: for no rows.
    """
    if not rows:
        raise ValueError("no rows to pick a median from")
    ordered = sorted(rows, key=lambda r: r[key])
    return ordered[(len(ordered) - 1) // 2]


def eval_of_row(row: dict, filtered_prefix: str) -> dict:
    """``eval.json`` in :func:`trainers.train.train`'s layout from a comparison row: the metrics alone, and
    those behind the filter (keys with ``filtered_prefix``) under ``with_safety_filter``; the curves are left out."""
    alone = {k: v for k, v in row.items() if not k.startswith(filtered_prefix) and k != "curves"}
    alone["with_safety_filter"] = {k[len(filtered_prefix):]: v for k, v in row.items() if k.startswith(filtered_prefix)}
    return jsonable(alone)


def release_row(row: dict, out_dir: str | Path, filtered_prefix: str) -> Path:
    """Releases the run of a comparison ``row`` into ``out_dir`` (its ``eval.json`` written from the row first when
    the run folder has none). Returns ``out_dir``."""
    run_dir = Path(row["run_dir"])
    if not (run_dir / "eval.json").is_file():
        atomic_write_text(json.dumps(eval_of_row(row, filtered_prefix), indent=2, allow_nan=False),
                          run_dir / "eval.json")
    return release(run_dir, out_dir)


def release(run_dir: str | Path, out_dir: str | Path) -> Path:
    """Packs the latest checkpoint of ``run_dir`` into ``out_dir`` (see the module docstring). Returns ``out_dir``.

    Raises:
        ValueError: for a folder without a checkpoint, ``config.yaml`` or ``eval.json``.
    """
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    checkpoint, _ = resolve_checkpoint(run_dir)
    for needed in ("config.yaml", "eval.json"):
        if not (run_dir / needed).is_file():
            raise ValueError(f"{run_dir}: no {needed} to release")
    out_dir.mkdir(parents=True, exist_ok=True)
    for old in out_dir.glob("model_*.pt"):
        old.unlink()
    data = {k: v for k, v in safe_load_checkpoint(checkpoint).items() if k not in DROPPED}
    atomic_torch_save(data, out_dir / checkpoint.name)
    for name in ("config.yaml", "eval.json"):
        shutil.copyfile(run_dir / name, out_dir / name)
    config, actor, _ = load_run(out_dir)
    export_onnx(actor, config, out_dir / "policy.onnx")
    smoke = smoke_metrics(out_dir, config.eval.seed)
    for path in (out_dir / "smoke.json", smoke_file(out_dir)):
        atomic_write_text(json.dumps(smoke, indent=2, allow_nan=False), path)
    return out_dir
