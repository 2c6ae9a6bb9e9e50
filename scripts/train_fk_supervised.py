"""Trains the paper's differentiable-FK network (``trainers.fk_supervised``) and writes a run directory.

Example::

    PYTHONPATH=. python scripts/train_fk_supervised.py --config configs/fk_supervised.yaml --variant improved \\
        --run-dir runs/fk_improved --set epochs=5 --set train_size=50000

The run directory receives ``config.yaml`` (resolved), ``metrics.json`` and ``metrics.csv`` (rewritten after each
epoch), ``loss.png`` (like the paper's Fig. 6), ``accuracy.png`` (Fig. 7), ``errors.png`` (position error and fined
share) and ``model.pt`` (``torch.load(weights_only=True)``-safe; see ``trainers.fk_supervised.load_fk_policy``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

import matplotlib
import yaml

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from trainers.fk_supervised import FKSupervisedConfig, save_model, train  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--config", default="configs/fk_supervised.yaml", help="YAML config file")
    p.add_argument("--variant", choices=["faithful", "improved"], help="override the config's variant")
    p.add_argument("--run-dir", help="output directory (default runs/fk_supervised/<variant>-<time>)")
    p.add_argument("--device", help="override the config's device (cpu, cuda, ...)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key (value parsed as YAML); repeatable")
    return p.parse_args(argv)


def build_config(args: argparse.Namespace) -> FKSupervisedConfig:
    """Config file + ``--set`` + ``--variant`` / ``--device`` overrides, validated."""
    values = yaml.safe_load(Path(args.config).read_text()) or {}
    for item in args.set:
        key, sep, raw = item.partition("=")
        if not sep:
            raise SystemExit(f"--set expects KEY=VALUE, got {item!r}")
        values[key.strip()] = yaml.safe_load(raw)
    if args.variant:
        values["variant"] = args.variant
    if args.device:
        values["device"] = args.device
    return FKSupervisedConfig.from_dict(values)


def write_metrics(run_dir: Path, history: list[dict]) -> None:
    """Writes ``metrics.json`` and ``metrics.csv`` (atomically)."""
    tmp = run_dir / "metrics.json.tmp"
    tmp.write_text(json.dumps(history, indent=1))
    os.replace(tmp, run_dir / "metrics.json")
    tmp = run_dir / "metrics.csv.tmp"
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)
    os.replace(tmp, run_dir / "metrics.csv")


def plot(run_dir: Path, history: list[dict], variant: str) -> None:
    """Figures like the paper's Figs. 6 (loss) and 7 (accuracy), plus position errors and the fined share."""
    epochs = [h["epoch"] for h in history]
    panels = [("loss.png", [("loss", "loss (hundredths of a mm + fines)")], True),
              ("accuracy.png", [("accuracy", "accuracy (mean cosine of radius vectors)")], False),
              ("errors.png", [("pos_err_mean_mm", "mean position error (mm)"),
                              ("invalid_share", "share colliding or out of limits")], True)]
    for name, series, log in panels:
        fig, axes = plt.subplots(1, len(series), figsize=(5.5 * len(series), 4), squeeze=False)
        for ax, (key, label) in zip(axes[0], series):
            for split in ("train", "val"):
                ax.plot(epochs, [h[f"{split}_{key}"] for h in history], marker="o", ms=3, label=split)
            ax.set(xlabel="epoch", ylabel=label, title=f"{variant}: {label}")
            if log and all(h[f"train_{key}"] > 0 for h in history):
                ax.set_yscale("log")
            ax.grid(alpha=0.3)
            ax.legend()
        fig.tight_layout()
        fig.savefig(run_dir / name, dpi=110)
        plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """Entry point."""
    args = parse_args(argv)
    config = build_config(args)
    run_dir = Path(args.run_dir or f"runs/fk_supervised/{config.variant}-{time.strftime('%Y%m%d-%H%M%S')}")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))
    history: list[dict] = []

    def on_epoch(record: dict, model) -> None:
        history.append(record)
        write_metrics(run_dir, history)
        save_model(run_dir / "model.pt", model, config)
        print(f"epoch {record['epoch']:3d}  loss {record['train_loss']:.1f}/{record['val_loss']:.1f}  "
              f"acc {record['val_accuracy']:.4f}  err {record['val_pos_err_mean_mm']:.2f} mm "
              f"(exec {record['val_exec_pos_err_mean_mm']:.2f}, fined {record['val_exec_invalid_share']:.3f}) "
              f"(p95 {record['val_pos_err_p95_mm']:.2f})  fined {record['val_invalid_share']:.3f}  "
              f"{record['epoch_seconds']:.1f}s", flush=True)

    start = time.perf_counter()
    train(config, on_epoch)
    plot(run_dir, history, config.variant)
    print(f"done in {time.perf_counter() - start:.0f}s -> {run_dir}")


if __name__ == "__main__":
    main()
