"""Which of the cooperation targets (issue 13's table) an evaluation meets, one markdown row per run and file.

    python -m analysis.check_targets results/run_records/main_amd512_seed0            # its eval.json
    python -m analysis.check_targets --eval-file eval_10000_episodes.json \\
        --eval-file eval_batched_100000_episodes.json results/run_records/main_amd512_seed0 RUN...
    python -m analysis.check_targets --task cross results/run_records/shield_cross_ent01_seed0

Each cell is the evaluation's figure and ✓ or ✗ against its target; a figure the file does not hold (the filter's
share in a file without ``with_safety_filter``) is left empty. The task's targets are taken from the evaluation's own
``task`` (``--task`` checks that every file is of that task).

Reach (the policy alone unless said): the mean final error of each arm ≤ 3 mm; ≥ 97 % of the arms within 10 mm; the
episodes with any contact (with the other arm or with the arm itself below D) — the target is 0 in 10,000 episodes,
i.e. a rate whose one-sided 95 % upper bound is at most that of 0 in 10,000 (0.03 %), so the cell gives the count
and the bound per 10,000, and a larger evaluation meets the target with a few contacts when its bound is lower; behind
the filter, ≤ 0.1 % of the steps changed. A coal evaluation counts inter-arm and self contacts apart, so its contact
count is their sum (the union's upper end; exact where one of them is 0); a batched one (``marl-arms eval RUN
--batched``) counts the episodes with either.

Cross: the episode success (both arms within 10 mm, no collision) ≥ 90 %; the episodes with a collision ≤ 0.5 %
alone and none behind the filter; ≤ 0.1 % of the steps changed.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from analysis.summarize_runs import read_eval
from marl_arms.evaluation.metrics import binomial_upper_bound

ZERO_IN_10000 = binomial_upper_bound(0, 10_000)
"""The one-sided 95 % upper bound of the contact rate after 0 contacts in 10,000 episodes (≈ 0.0003)."""


@dataclass(frozen=True)
class Target:
    """One target: a column of the table.

    Attributes:
        label: The column header (the figure and its limit).
        figure: ``metrics -> the figure`` (None where the evaluation does not hold it).
        met: ``figure -> whether the target is met``.
        cell: ``(metrics, figure) -> the cell's text`` without the mark.
    """

    label: str
    figure: Callable[[dict], float | None]
    met: Callable[[float], bool]
    cell: Callable[[dict, float], str]


def _filtered(key: str) -> Callable[[dict], float | None]:
    """The figure ``key`` behind the safety filter, None without ``with_safety_filter``."""
    return lambda m: m["with_safety_filter"][key] if "with_safety_filter" in m else None


def contact_count(metrics: dict) -> int:
    """Episodes with a contact with the other arm or the arm itself: the batched evaluation's count, or a coal
    evaluation's inter-arm plus self counts (the union's upper end)."""
    if "contact_episodes" in metrics:
        return int(metrics["contact_episodes"])
    episodes = metrics["episodes"]
    return round(metrics["collision_rate"] * episodes) + round(metrics["self_collision_rate"] * episodes)


def contact_bound(metrics: dict) -> float:
    """The one-sided 95 % upper bound of the rate of episodes with a contact."""
    return binomial_upper_bound(contact_count(metrics), metrics["episodes"])


def _arm_mean(arm: str) -> Target:
    return Target(f"{arm} mean ≤ 3 mm", lambda m: m["per_arm"][arm]["pos_error_mm_mean"], lambda f: f <= 3.0,
                  lambda m, f: f"{f:.2f}")


def _percent(digits: int) -> Callable[[dict, float], str]:
    return lambda m, f: f"{100 * f:.{digits}f} %"


FILTER_STEPS = Target("filter: steps changed ≤ 0.1 %", _filtered("safety_filter_interventions"),
                      lambda f: f <= 0.001, _percent(2))

TARGETS: dict[str, tuple[Target, ...]] = {
    "reach": (
        _arm_mean("arm_0"),
        _arm_mean("arm_1"),
        Target("≤ 10 mm ≥ 97 %", lambda m: m["success_rate_10mm"], lambda f: f >= 0.97, _percent(1)),
        Target("contacts: 0 in 10,000 (bound ≤ 3.0 per 10,000)", contact_bound, lambda f: f <= ZERO_IN_10000,
               lambda m, f: f"{contact_count(m)} (bound {10_000 * f:.1f})"),
        FILTER_STEPS,
    ),
    "cross": (
        Target("episode success ≥ 90 %", lambda m: m["success_10mm_no_collision_rate"], lambda f: f >= 0.90,
               _percent(1)),
        Target("collisions ≤ 0.5 %", lambda m: m["collision_rate"], lambda f: f <= 0.005, _percent(1)),
        Target("filter: collisions 0", _filtered("collision_rate"), lambda f: f == 0.0, _percent(1)),
        FILTER_STEPS,
    ),
}
"""Each task's targets, in the order of issue 13's table."""


def header(task: str) -> str:
    """The table's header line for ``task``."""
    return "| " + " | ".join(["run", "file", "episodes", *(t.label for t in TARGETS[task]), "met"]) + " |"


def target_row(name: str, file: str, metrics: dict) -> str:
    """The markdown row of one evaluation: each target's figure marked ✓ or ✗, and how many of them it meets."""
    task = metrics.get("task", "reach")
    if task not in TARGETS:
        raise ValueError(f"task={task!r} has no targets; those with targets: {sorted(TARGETS)}")
    cells, met, counted = [name, file, f"{metrics['episodes']:,}"], 0, 0
    for target in TARGETS[task]:
        figure = target.figure(metrics)
        if figure is None:
            cells.append("")
            continue
        ok = target.met(figure)
        met, counted = met + ok, counted + 1
        cells.append(f"{target.cell(metrics, figure)} {'✓' if ok else '✗'}")
    cells.append(f"{met} of {counted}")
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run folders holding the evaluation files")
    p.add_argument("--eval-file", action="append", dest="eval_files",
                   help="a file of each run folder to check, a row each; repeat it for several (default eval.json)")
    p.add_argument("--task", choices=sorted(TARGETS), default="reach", help="the task of every file (default reach)")
    args = p.parse_args(argv)
    rows = []
    for run in args.runs:
        for file in args.eval_files or ["eval.json"]:
            metrics = read_eval(p, run, file)
            if metrics.get("task", "reach") != args.task:
                p.error(f"{run / file}: an evaluation of task {metrics.get('task')!r}, not --task {args.task}")
            rows.append(target_row(run.name, file, metrics))
    line = header(args.task)
    print(line)
    print("|" + "---|" * (line.count(" | ") + 1))
    print("\n".join(rows))


if __name__ == "__main__":
    main()
