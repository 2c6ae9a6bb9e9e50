"""The trade between final error, energy per episode and time of motion over runs: a plot and the Pareto front.

    python -m analysis.drive_front RUN... [--eval-file eval_referee_10000_episodes.json] [--out front.png]
        [--reference EVAL_JSON ...] [--markdown]

Each run folder is one point: its mean final error (mm) against the drives' energy per episode (J), coloured by the
steps until both arms rest (:mod:`marl_arms.evaluation.effort`; the colour scale starts at 0). A run is on the front
when no other run has both a smaller error and a smaller energy. ``--reference`` adds evaluation files of classical
controllers (e.g. the IK's, the planner's) as squares named after their folder, outside the front. ``--markdown``
prints the table (run, error, energy, effort, steps to rest, on the front) instead of only writing the plot.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def read_points(runs: list[Path], eval_file: str) -> list[dict]:
    """``name``, ``error_mm``, ``energy_j``, ``effort``, ``rest_steps`` of each run's evaluation."""
    return [read_point(run / eval_file, run.name) for run in runs]


def read_point(path: Path, name: str) -> dict:
    """One evaluation file's point (see :func:`read_points`), named ``name``.

    Raises:
        ValueError: naming ``path`` when it is missing or has no drive figures.
    """
    if not path.is_file():
        raise ValueError(f"{path}: no such evaluation file (evaluate the run first)")
    m = json.loads(path.read_text())
    if "energy_j_mean" not in m:
        raise ValueError(f"{path}: no drive figures (an evaluation older than issue 47)")
    return {"name": name, "error_mm": m["pos_error_mm_mean"], "energy_j": m["energy_j_mean"],
            "effort": m["effort_mean"], "rest_steps": m["time_to_rest_steps_mean"]}


def on_front(points: list[dict]) -> list[bool]:
    """Whether each point is Pareto-optimal in (error, energy): no other point is at most as large in both and
    smaller in one."""
    def dominated(p: dict) -> bool:
        return any(q is not p and q["error_mm"] <= p["error_mm"] and q["energy_j"] <= p["energy_j"]
                   and (q["error_mm"] < p["error_mm"] or q["energy_j"] < p["energy_j"]) for q in points)
    return [not dominated(p) for p in points]


def markdown(points: list[dict]) -> list[str]:
    """The table's lines."""
    lines = ["| run | mean mm | J / episode | effort N²m²s | steps to rest | on the front |",
             "|---|---|---|---|---|---|"]
    for p, front in zip(points, on_front(points)):
        lines.append(f"| {p['name']} | {p['error_mm']:.2f} | {p['energy_j']:.1f} | {p['effort']:.0f} | "
                     f"{p['rest_steps']:.1f} | {'yes' if front else ''} |")
    return lines


def plot(points: list[dict], out: Path, references: list[dict] | None = None) -> None:
    """Writes the scatter, the front and the ``references`` (squares) to ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    references = references or []
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    colour = {"cmap": "viridis", "vmin": 0.0, "vmax": max(1.0, *(p["rest_steps"] for p in points + references))}
    scatter = ax.scatter([p["energy_j"] for p in points], [p["error_mm"] for p in points],
                         c=[p["rest_steps"] for p in points], s=36, zorder=3, **colour)
    if references:
        ax.scatter([p["energy_j"] for p in references], [p["error_mm"] for p in references], marker="s",
                   c=[p["rest_steps"] for p in references], s=36, zorder=3, edgecolors="k", label="references",
                   **colour)
    for p in points + references:
        ax.annotate(p["name"], (p["energy_j"], p["error_mm"]), fontsize=6, xytext=(3, 3), textcoords="offset points")
    front = sorted((p for p, f in zip(points, on_front(points)) if f), key=lambda p: p["energy_j"])
    ax.plot([p["energy_j"] for p in front], [p["error_mm"] for p in front], "k--", lw=0.8, label="Pareto front")
    ax.set_xlabel("drive energy per episode (J)")
    ax.set_ylabel("mean final error (mm)")
    fig.colorbar(scatter, ax=ax, label="steps until both arms rest")
    ax.legend(loc="upper right", fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run folders")
    p.add_argument("--eval-file", default="eval.json", help="the evaluation file of each run folder")
    p.add_argument("--out", type=Path, help="write the plot here (PNG)")
    p.add_argument("--reference", action="append", type=Path, default=[],
                   help="an evaluation file of a classical controller, drawn as a square (repeatable)")
    p.add_argument("--markdown", action="store_true", help="print the table")
    args = p.parse_args(argv)
    try:
        points = read_points(args.runs, args.eval_file)
        references = [read_point(path, path.parent.name) for path in args.reference]
    except ValueError as exc:
        p.error(str(exc))
    if args.out:
        plot(points, args.out, references)
        print(f"wrote {args.out}")
    if args.markdown:
        print("\n".join(markdown(points)))


if __name__ == "__main__":
    main()
