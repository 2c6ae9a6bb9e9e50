"""One markdown row per run folder from its ``eval.json`` (what the README's run tables show).

    python -m analysis.summarize_runs results/run_records/*        # every committed run
    python -m analysis.summarize_runs runs/a runs/b --names "today" "new"
    python -m analysis.summarize_runs --track results/run_records/mappo_track_seed0   # tracking columns
    python -m analysis.summarize_runs --cross results/run_records/shield_cross_seed0  # with episode success
    python -m analysis.summarize_runs --accuracy --eval-file eval_10000_episodes.json results/run_records/new_seed0
    python -m analysis.summarize_runs --success --eval-file eval_referee_10000_episodes.json RUN...  # reach targets
    python -m analysis.summarize_runs --arms results/policies/main_mappo_shield_reach     # one run, per arm
    python -m analysis.summarize_runs --contacts --eval-file eval_batched_100000_episodes.json RUN...  # contact rates
    python -m analysis.summarize_runs --drive RUN...       # what the motion costs the drives (docs/dynamics.md)
    python -m analysis.summarize_runs --obstacles RUN...   # runs with obstacles (docs/obstacles.md)

Columns: iterations and env-steps; the policy alone (mean error of both arms and per arm, share within 10 mm, the
share of episodes with an inter-arm collision and with a self-collision); the same behind the safety filter, and the
share of steps the filter changed. A run folder without ``with_safety_filter`` gets empty filter columns. With
``--track``: tracking RMS per arm, the largest error of any step, the orientation RMS (pose targets), collisions,
and the same behind the filter. With ``--cross``: the reach columns plus the episode success (both arms within 10 mm
and no collision in the episode, the crossing task's target figure), alone and behind the filter. With
``--accuracy``: the policy alone only, with the episode count, the median and the share within 1 mm beside the mean,
and the collisions as episode counts (for large evaluations, where a share of 0.0 % hides one episode in 10,000).
With ``--success``: the reach targets of the policy alone: the episode success (both arms within 10 mm and no contact
in the episode), the share of arms within 5 mm, the mean error per arm, the median and the contact episodes. With
``--arms`` (one run): the main job's table, one row per figure, both arms and each arm, alone and behind the
filter. With ``--contacts`` (a batched evaluation, ``marl-arms eval RUN --batched``): the contact counts, the rate of
episodes with any contact per 10,000 and its 95 % upper bound, and the chance that 10,000 episodes at that rate show
none (issue 13's zero-contact target). With ``--drive``: the mean error, the episode success, and per episode the
drives' energy, effort, peak torque share and the steps until both arms are at rest. With ``--obstacles``: the episode
success (no contact of any kind), the mean error, the episodes touching an obstacle and with any contact, the
smallest obstacle clearance, and the success and contacts behind the filter. ``--eval-file`` reads another file of
the run folder than ``eval.json`` (e.g. a 10,000-episode evaluation).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HEADER = ("| run | iterations | env-steps | alone: mean (arm_0 / arm_1) mm | ≤ 10 mm | collisions | self-collisions "
          "| filter: mean (arm_0 / arm_1) mm | ≤ 10 mm | collisions | steps changed |")


def _block(m: dict) -> list[str]:
    arms = m["per_arm"]
    return [f"{m['pos_error_mm_mean']:.2f} ({arms['arm_0']['pos_error_mm_mean']:.2f} / "
            f"{arms['arm_1']['pos_error_mm_mean']:.2f})", f"{100 * m['success_rate_10mm']:.1f} %",
            f"{100 * m['collision_rate']:.1f} %"]


TRACK_HEADER = ("| run | iterations | env-steps | alone: tracking RMS (arm_0 / arm_1) mm | max mm | orientation RMS "
                "deg | collisions | self-collisions | filter: tracking RMS (arm_0 / arm_1) mm | max mm | collisions "
                "| steps changed |")


def _track_block(m: dict) -> list[str]:
    arms = m["per_arm"]
    return [f"{m['tracking_rms_mm']:.2f} ({arms['arm_0']['tracking_rms_mm']:.2f} / "
            f"{arms['arm_1']['tracking_rms_mm']:.2f})", f"{m['tracking_max_mm']:.1f}"]


def track_row(name: str, metrics: dict) -> str:
    """The markdown row of one tracking run's ``eval.json``."""
    orient = metrics.get("tracking_orient_rms_deg")
    cells = [name, str(metrics.get("iterations", "")), f"{metrics.get('env_steps', 0):,}", *_track_block(metrics),
             "" if orient is None else f"{orient:.2f}", f"{100 * metrics['collision_rate']:.1f} %",
             f"{100 * metrics['self_collision_rate']:.1f} %"]
    filtered = metrics.get("with_safety_filter")
    cells += ([*_track_block(filtered), f"{100 * filtered['collision_rate']:.1f} %",
               f"{100 * filtered['safety_filter_interventions']:.2f} %"] if filtered else [""] * 4)
    return "| " + " | ".join(cells) + " |"


CROSS_HEADER = ("| run | iterations | env-steps | alone: mean (arm_0 / arm_1) mm | ≤ 10 mm | collisions | "
                "self-collisions | episode success | filter: mean (arm_0 / arm_1) mm | ≤ 10 mm | collisions | "
                "episode success | steps changed |")


def cross_row(name: str, metrics: dict) -> str:
    """The markdown row of one run's ``eval.json`` with the episode success (both arms ≤ 10 mm, no collision)."""
    def success(m: dict) -> str:  # empty for evaluations older than the figure
        rate = m.get("success_10mm_no_collision_rate")
        return "" if rate is None else f"{100 * rate:.1f} %"

    cells = [name, str(metrics.get("iterations", "")), f"{metrics.get('env_steps', 0):,}", *_block(metrics),
             f"{100 * metrics['self_collision_rate']:.1f} %", success(metrics)]
    filtered = metrics.get("with_safety_filter")
    cells += ([*_block(filtered), success(filtered), f"{100 * filtered['safety_filter_interventions']:.2f} %"]
              if filtered else [""] * 5)
    return "| " + " | ".join(cells) + " |"


ACCURACY_HEADER = ("| run | episodes | alone: mean (arm_0 / arm_1) mm | median mm | ≤ 1 mm | ≤ 10 mm | "
                   "episodes with a collision | with a self-collision |")


def accuracy_row(name: str, metrics: dict) -> str:
    """The markdown row of the policy alone in one evaluation: accuracy figures and collision counts."""
    episodes = metrics["episodes"]
    cells = [name, f"{episodes:,}", _block(metrics)[0], f"{metrics['pos_error_mm_median']:.2f}",
             f"{100 * metrics['success_rate_1mm']:.1f} %", f"{100 * metrics['success_rate_10mm']:.1f} %",
             str(round(metrics["collision_rate"] * episodes)), str(round(metrics["self_collision_rate"] * episodes))]
    return "| " + " | ".join(cells) + " |"


SUCCESS_HEADER = ("| run | episodes | episode success | arms ≤ 5 mm | alone: mean (arm_0 / arm_1) mm | median mm | "
                  "contact episodes |")


def success_row(name: str, metrics: dict) -> str:
    """The markdown row of the reach targets of the policy alone: the episode success (both arms within 10 mm, no
    contact), the share of arms within 5 mm, the mean error per arm and the episodes with any contact (inter-arm or
    self; where the evaluation has no union count, the sum of both counts, an upper bound)."""
    episodes = metrics["episodes"]
    contacts = metrics.get("contact_episodes")
    if contacts is None:
        contacts = round(metrics["collision_rate"] * episodes) + round(metrics["self_collision_rate"] * episodes)
    cells = [name, f"{episodes:,}", f"{100 * metrics['success_10mm_no_collision_rate']:.2f} %",
             f"{100 * metrics['success_rate_5mm']:.2f} %", _block(metrics)[0], f"{metrics['pos_error_mm_median']:.2f}",
             str(contacts)]
    return "| " + " | ".join(cells) + " |"


CONTACTS_HEADER = ("| run | episodes | mean (arm_0 / arm_1) mm | with the other arm | with itself | any contact | "
                   "per 10,000 | 95 % upper bound per 10,000 | none in 10,000 at that rate |")


def contacts_row(name: str, metrics: dict) -> str:
    """The markdown row of one batched evaluation's contact figures (needs its ``*_episodes`` counts)."""
    if "contact_episodes" not in metrics:
        raise ValueError(f"{name}: no contact counts in this evaluation (make it with marl-arms eval RUN --batched)")
    episodes, contacts = metrics["episodes"], metrics["contact_episodes"]
    rate = contacts / episodes
    cells = [name, f"{episodes:,}", _block(metrics)[0], str(metrics["collision_episodes"]),
             str(metrics["self_collision_episodes"]), str(contacts), f"{10_000 * rate:.1f}",
             f"{10_000 * metrics['contact_rate_upper']:.1f}", f"{100 * (1.0 - rate) ** 10_000:.1f} %"]
    return "| " + " | ".join(cells) + " |"


DRIVE_HEADER = ("| run | episodes | alone: mean (arm_0 / arm_1) mm | episode success | J / episode | effort N²m²s | "
                "peak torque / limit | steps to rest |")


def drive_row(name: str, metrics: dict) -> str:
    """The markdown row of what one evaluation's motion costs the drives (needs the dynamics keys)."""
    if "energy_j_mean" not in metrics:
        raise ValueError(f"{name}: no drive figures in this evaluation (evaluate it again: every evaluation since "
                         "issue 47 has them)")
    cells = [name, f"{metrics['episodes']:,}", _block(metrics)[0],
             f"{100 * metrics['success_10mm_no_collision_rate']:.1f} %", f"{metrics['energy_j_mean']:.1f}",
             f"{metrics['effort_mean']:.0f}", f"{100 * metrics['peak_torque_share_mean']:.1f} %",
             f"{metrics['time_to_rest_steps_mean']:.1f}"]
    return "| " + " | ".join(cells) + " |"


OBSTACLES_HEADER = ("| run | episodes | episode success | alone: mean (arm_0 / arm_1) mm | obstacle contacts | "
                    "any contact | min obstacle clearance mm | filter: episode success | any contact |")


def obstacles_row(name: str, metrics: dict) -> str:
    """The markdown row of one evaluation with obstacles, alone and (where measured) behind the filter."""
    if "obstacle_collision_rate" not in metrics:
        raise ValueError(f"{name}: no obstacle figures in this evaluation (an env without obstacles)")
    cells = [name, f"{metrics['episodes']:,}", f"{100 * metrics['success_10mm_no_collision_rate']:.1f} %",
             _block(metrics)[0], f"{100 * metrics['obstacle_collision_rate']:.1f} %",
             f"{100 * metrics['any_contact_rate']:.1f} %", f"{1000 * metrics['min_obstacle_clearance_m']:.1f}"]
    filtered = metrics.get("with_safety_filter")
    cells += [f"{100 * filtered['success_10mm_no_collision_rate']:.1f} %",
              f"{100 * filtered['any_contact_rate']:.1f} %"] if filtered else ["", ""]
    return "| " + " | ".join(cells) + " |"


ARMS_ROWS = (("final error mean (mm)", "pos_error_mm_mean", "{:.2f}"),
             ("final error median (mm)", "pos_error_mm_median", "{:.2f}"),
             ("final error p95 (mm)", "pos_error_mm_p95", "{:.2f}"),
             ("success within 1 mm", "success_rate_1mm", "{:.1%}"),
             ("success within 5 mm", "success_rate_5mm", "{:.1%}"),
             ("success within 10 mm", "success_rate_10mm", "{:.1%}"),
             ("self-collision rate (episodes)", "self_collision_rate", "{:.1%}"),
             ("paper accuracy (cosine)", "paper_accuracy", "{:.4f}"))


def arms_table(metrics: dict) -> list[str]:
    """The lines of one evaluation's per-arm table: a row per figure, the policy alone and behind the filter."""
    lines = ["| metric | the policy alone: both arms | arm_0 | arm_1 | behind the filter: both | arm_0 | arm_1 |",
             "|---|---|---|---|---|---|---|"]
    evaluations = [metrics, metrics.get("with_safety_filter")]
    for label, key, fmt in ARMS_ROWS:
        cells = [label]
        for m in evaluations:
            cells += [fmt.format(m[key]), *(fmt.format(m["per_arm"][a][key]) for a in ("arm_0", "arm_1"))] if m \
                else ["", "", ""]
        lines.append("| " + " | ".join(cells) + " |")
    alone, filtered = evaluations
    for label, figure in (("collision rate (episodes with any step below D)", lambda m: f"{m['collision_rate']:.1%}"),
                          ("minimum clearance (mm)", lambda m: f"{1000 * m['min_clearance_m']:.1f}")):
        lines.append(f"| {label} | {figure(alone)} |  |  | {figure(filtered) if filtered else ''} |  |  |")
    if filtered:
        lines.append(f"| steps the filter changed |  |  |  | {filtered['safety_filter_interventions']:.2%} |  |  |")
    return lines


def row(name: str, metrics: dict) -> str:
    """The markdown row of one run's ``eval.json``."""
    cells = [name, str(metrics.get("iterations", "")), f"{metrics.get('env_steps', 0):,}", *_block(metrics),
             f"{100 * metrics['self_collision_rate']:.1f} %"]
    filtered = metrics.get("with_safety_filter")
    cells += [*_block(filtered), f"{100 * filtered['safety_filter_interventions']:.2f} %"] if filtered else [""] * 4
    return "| " + " | ".join(cells) + " |"


def read_eval(parser: argparse.ArgumentParser, run: Path, eval_file: str) -> dict:
    """The evaluation ``eval_file`` of ``run``; a clear error (exit 2) where it is missing."""
    path = run / eval_file
    if not path.is_file():
        parser.error(f"{path}: no {eval_file} (run the evaluation first: marl-arms eval {run} --json {path})")
    return json.loads(path.read_text())


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run folders holding eval.json")
    p.add_argument("--names", nargs="+", help="row names (default: the folder names)")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--track", action="store_true", help="tracking columns (task track)")
    kind.add_argument("--cross", action="store_true", help="with the episode success (task cross)")
    kind.add_argument("--accuracy", action="store_true",
                      help="the policy alone: median, within 1 mm, collisions as episode counts")
    kind.add_argument("--success", action="store_true",
                      help="the policy alone: episode success, arms within 5 mm, contact episodes (the reach targets)")
    kind.add_argument("--arms", action="store_true", help="one run's per-arm table (the main job's)")
    kind.add_argument("--contacts", action="store_true",
                      help="contact counts, rates and their upper bounds (a batched evaluation's file)")
    kind.add_argument("--drive", action="store_true",
                      help="energy, effort, peak torque and steps to rest per episode (docs/dynamics.md)")
    kind.add_argument("--obstacles", action="store_true",
                      help="episode success, obstacle and any contacts, alone and behind the filter")
    p.add_argument("--eval-file", default="eval.json", help="the file of each run folder to read (default eval.json)")
    args = p.parse_args(argv)
    if args.arms:
        if len(args.runs) != 1:
            p.error(f"--arms makes the table of one run, got {len(args.runs)}")
        print("\n".join(arms_table(read_eval(p, args.runs[0], args.eval_file))))
        return
    names = args.names or [r.name for r in args.runs]
    if len(names) != len(args.runs):
        p.error(f"--names needs one name per run: {len(names)} names for {len(args.runs)} runs")
    header, make_row = ((TRACK_HEADER, track_row) if args.track else (CROSS_HEADER, cross_row) if args.cross
                        else (ACCURACY_HEADER, accuracy_row) if args.accuracy
                        else (SUCCESS_HEADER, success_row) if args.success
                        else (CONTACTS_HEADER, contacts_row) if args.contacts
                        else (DRIVE_HEADER, drive_row) if args.drive
                        else (OBSTACLES_HEADER, obstacles_row) if args.obstacles else (HEADER, row))
    rows = []
    for name, run in zip(names, args.runs):
        try:
            rows.append(make_row(name, read_eval(p, run, args.eval_file)))
        except ValueError as exc:
            p.error(f"{run / args.eval_file}: {exc}")
    print(header)
    print("|" + "---|" * header.count(" | ") + "---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
