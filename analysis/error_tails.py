"""Where a controller's mean final error comes from: its far-off tail, with bootstrap intervals.

    python -m analysis.error_tails RUN [RUN ...] [--episodes 1000] [--seed 10000] [--safety-filter]
        [--far-mm 50] [--figure final|tracking_rms] [--json]
    python -m analysis.error_tails --markdown ALONE.json FILTER.json     # the README's table from two --json files

Runs the same seeded coal ParallelEnv episodes as ``marl-arms eval`` (policy alone, or behind the safety filter) and
prints per controller: the mean final error (both arms) with its 95 % bootstrap interval over the episodes, the
median, the episodes whose worse arm ends more than ``--far-mm`` off, the share of the mean they hold, and their
signature (median of the smallest inter-arm clearance, share that collided, mean near-contact cost). A far episode
whose clearance stays at D plus the filter's margin with a high cost is a deadlock: the arms pressed together, each
in the other's way. With several controllers: each one's mean minus the first's, with a paired interval (the same
episodes, so the episodes' own spread cancels). The interval covers the evaluation episodes, not the training run:
two runs of one config at one seed differ by more. ``--figure tracking_rms`` splits the per-episode tracking RMS
(over the episode's steps, per arm) instead of the final error: the figure of the ``track`` task.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from marl_arms.evaluation.episodes import EpisodeRecord, run_episodes
from marl_arms.evaluation.metrics import bootstrap_mean_ci, jsonable
from marl_arms.safety.filter import FilteredController
from trainers.loading import load_controller

FIGURES = ("final", "tracking_rms")


def per_arm_error_mm(record: EpisodeRecord, figure: str = "final", max_steps: int = 100) -> np.ndarray:
    """Each episode's error per arm (mm): the final error, or the RMS over its ``max_steps`` steps. Shape: (E, 2)."""
    if figure not in FIGURES:
        raise ValueError(f"figure must be one of {list(FIGURES)}, got {figure!r}")
    if figure == "final":
        return record.final_error * 1e3
    return np.sqrt(record.squared_error_sum / max_steps) * 1e3


def tail_summary(record: EpisodeRecord, far_mm: float, figure: str = "final", max_steps: int = 100) -> dict:
    """The tail figures of one controller's episodes (see the module docstring)."""
    arms = per_arm_error_mm(record, figure, max_steps)
    error = arms.mean(1)
    far = arms.max(1) > far_mm
    low, high = bootstrap_mean_ci(error)
    return {
        "episodes": len(error), "far_mm": float(far_mm), "mean_mm": float(error.mean()), "mean_ci95_mm": [low, high],
        "median_mm": float(np.median(error)), "far_episodes": int(far.sum()),
        "far_share_of_mean": float(error[far].sum() / max(error.sum(), 1e-12)),
        "mean_without_far_mm": _over(np.mean, error, ~far),
        "far_min_clearance_median_m": _over(np.median, record.min_clearance, far),
        "far_collided_share": _over(np.mean, record.collided, far),
        "far_cost_mean": _over(np.mean, record.cost, far),
    }


def _over(statistic, values: np.ndarray, rows: np.ndarray) -> float:
    """``statistic`` of ``values[rows]``, NaN when no row is selected."""
    return float(statistic(values[rows])) if rows.any() else float("nan")


def paired_difference(record: EpisodeRecord, reference: EpisodeRecord, figure: str = "final", max_steps: int = 100
                      ) -> dict:
    """Mean error of ``record`` minus ``reference``'s on the same episodes, with a paired 95 % interval."""
    diff = per_arm_error_mm(record, figure, max_steps).mean(1) - per_arm_error_mm(reference, figure, max_steps).mean(1)
    low, high = bootstrap_mean_ci(diff)
    return {"difference_mm": float(diff.mean()), "difference_ci95_mm": [low, high]}


def format_line(name: str, s: dict, far_mm: float) -> str:
    low, high = s["mean_ci95_mm"]
    return (f"{name}: mean {s['mean_mm']:.2f} mm (95 % CI {low:.2f}-{high:.2f}), median {s['median_mm']:.2f}; "
            f"{s['far_episodes']} of {s['episodes']} episodes > {far_mm:g} mm hold {100 * s['far_share_of_mean']:.0f} "
            f"% of the mean (without them {s['mean_without_far_mm']:.2f} mm); their min clearance (median) "
            f"{1e3 * s['far_min_clearance_median_m']:.1f} mm, {100 * s['far_collided_share']:.0f} % collided, "
            f"cost {s['far_cost_mean']:.1f} steps")


MARKDOWN_HEADER = ("| controller | alone: mean (95 % CI) mm | median | episodes > {far} mm | their share "
                   "| mean without them | filter: mean (95 % CI) mm | episodes > {far} mm | their share "
                   "| their min clearance (median) mm | their near-contact steps |")
"""The table's header; ``{far}``: the ``--far-mm`` the JSON outputs were written with (50 for files without it)."""


def _cells(s: dict) -> list[str]:
    low, high = s["mean_ci95_mm"]
    return [f"{s['mean_mm']:.2f} ({low:.2f}–{high:.2f})", f"{s['far_episodes']}",
            f"{100 * s['far_share_of_mean']:.0f} %"]


def markdown(alone: dict, behind: dict) -> str:
    """The README's table from an ``--json`` output of the policy alone and one behind the filter.

    Raises:
        ValueError: when the two were written with different ``--far-mm``.
    """
    fars = {s.get("far_mm", 50.0) for s in (*alone.values(), *behind.values())}
    if len(fars) != 1:
        raise ValueError(f"the two JSON files use different --far-mm values: {sorted(fars)}")
    header = MARKDOWN_HEADER.format(far=f"{fars.pop():g}")
    lines = [header, "|" + "---|" * header.count(" | ") + "---|"]
    for name, a in alone.items():
        b = behind[name]
        first, *rest = _cells(a)
        lines.append("| " + " | ".join([name, first, f"{a['median_mm']:.2f}", *rest, f"{a['mean_without_far_mm']:.2f}",
                                        *_cells(b), f"{1e3 * b['far_min_clearance_median_m']:.1f}",
                                        f"{b['far_cost_mean']:.1f}"]) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="*", help="run folders, checkpoints, ONNX files or released policies")
    p.add_argument("--markdown", nargs=2, metavar=("ALONE_JSON", "FILTER_JSON"),
                   help="print the table of two saved --json outputs (alone, behind the filter) instead")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--safety-filter", action="store_true", help="behind the safety filter (marl_arms.safety.filter)")
    p.add_argument("--far-mm", type=float, default=50.0, help="an episode is far off when its worse arm is")
    p.add_argument("--figure", choices=FIGURES, default="final",
                   help="final error (default) or the per-episode tracking RMS (task track)")
    p.add_argument("--json", action="store_true", help="print JSON instead of lines")
    args = p.parse_args(argv)
    if args.markdown:
        alone, behind = (json.loads(open(f).read()) for f in args.markdown)
        print(markdown(alone, behind))
        return
    if not args.runs:
        p.error("give at least one run (or --markdown ALONE_JSON FILTER_JSON)")
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    records, steps = {}, {}
    for run in args.runs:
        loaded = load_controller(run)
        controller = FilteredController(loaded.controller, loaded.env_config) if args.safety_filter \
            else loaded.controller
        records[run] = run_episodes(controller, loaded.env_config, args.episodes, args.seed)
        steps[run] = loaded.env_config.max_steps
    out = {run: tail_summary(rec, args.far_mm, args.figure, steps[run]) for run, rec in records.items()}
    first = args.runs[0]
    for run in args.runs[1:]:
        out[run].update(paired_difference(records[run], records[first], args.figure, steps[run]))
    if args.json:
        print(json.dumps(jsonable(out), indent=2))
        return
    for run, s in out.items():
        print(format_line(run, s, args.far_mm))
        if "difference_mm" in s:
            low, high = s["difference_ci95_mm"]
            print(f"  minus {first}: {s['difference_mm']:+.2f} mm (paired 95 % CI {low:+.2f} to {high:+.2f})")


if __name__ == "__main__":
    main()
