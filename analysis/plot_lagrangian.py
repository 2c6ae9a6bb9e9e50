"""λ and the episode cost of constrained runs against the iteration, as one PNG.

    python -m analysis.plot_lagrangian runs/lag_cross runs/lag_reach --out results/lagrangian.png

Reads ``Metrics/lambda`` and ``Metrics/episode_cost`` (written by ``trainers.train.ProgressPrinter`` for
``mappo_lagrangian``) from a run folder's TensorBoard logs, or from its ``lagrangian_curves.csv`` (what a committed
run record keeps instead of the logs; ``--write-csv`` writes it), and draws them on two panels, with the cost limit
of each run's ``config.yaml`` dashed.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import yaml  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

TAGS = ("Metrics/lambda", "Metrics/episode_cost")
CURVES = "lagrangian_curves.csv"


def read_scalars(run: Path) -> dict[str, tuple[list[int], list[float]]]:
    """``tag -> (iterations, values)`` for :data:`TAGS`: from ``run/lagrangian_curves.csv`` or the TensorBoard logs."""
    if (run / CURVES).exists():
        with open(run / CURVES, encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
        return {t: ([int(r["iteration"]) for r in rows if r["tag"] == t],
                    [float(r["value"]) for r in rows if r["tag"] == t]) for t in TAGS}
    return read_event_scalars(run)


def write_csv(run: Path) -> Path:
    """Writes the run's TensorBoard curves of :data:`TAGS` to ``run/lagrangian_curves.csv`` (tag, iteration, value)."""
    scalars = read_event_scalars(run)
    with open(run / CURVES, "w", encoding="utf-8", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(["tag", "iteration", "value"])
        for tag in TAGS:
            out.writerows([tag, step, repr(value)] for step, value in zip(*scalars[tag]))
    return run / CURVES


def read_event_scalars(run: Path) -> dict[str, tuple[list[int], list[float]]]:
    """``tag -> (iterations, values)`` of the run's TensorBoard events for :data:`TAGS`."""
    events = EventAccumulator(str(run), size_guidance={"scalars": 0})
    events.Reload()
    found = set(events.Tags()["scalars"])
    missing = [t for t in TAGS if t not in found]
    if missing:
        raise ValueError(f"{run}: no {missing} in its TensorBoard logs (is it a mappo_lagrangian run?)")
    return {t: ([e.step for e in events.Scalars(t)], [e.value for e in events.Scalars(t)]) for t in TAGS}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run folders of mappo_lagrangian runs")
    p.add_argument("--names", nargs="+", help="legend names (default: the folder names)")
    p.add_argument("--out", type=Path, default=Path("results/lagrangian.png"))
    p.add_argument("--write-csv", action="store_true", help=f"write each run's {CURVES} from its logs, no plot")
    args = p.parse_args(argv)
    if args.write_csv:
        for run in args.runs:
            print(f"wrote {write_csv(run)}")
        return
    names = args.names or [r.name for r in args.runs]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, run in zip(names, args.runs):
        scalars = read_scalars(run)
        line, = top.plot(*scalars["Metrics/lambda"], label=name)
        bottom.plot(*scalars["Metrics/episode_cost"], color=line.get_color(), lw=0.8, label=name)
        limit = yaml.safe_load((run / "config.yaml").read_text())["runner"]["algorithm"]["cost_limit"]
        bottom.axhline(limit, color=line.get_color(), ls="--", lw=0.8)
    top.set_ylabel("λ")
    bottom.set_ylabel("episode cost (near-contact steps)")
    bottom.set_yscale("symlog", linthresh=1.0)
    bottom.set_xlabel("iteration")
    top.legend()
    top.set_title("MAPPO-Lagrangian: λ and the episode cost (dashed: the cost limit)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
