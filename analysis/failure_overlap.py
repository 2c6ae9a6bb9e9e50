"""Which evaluation episodes fail in every run: the overlap of several runs' ``--failures`` lists.

    python -m analysis.failure_overlap RUN_DIR/failures.txt [RUN_DIR/failures.txt ...] [--seed 10000] [--references]

Reads the failed episodes (their seeds) of each ``python -m analysis.collision_report RUN --failures`` output and
prints, for k = 0 .. N, how many of the evaluation episodes failed in exactly k of the N runs, with the p10 / median /
p90 of their *target clearance* (the inter-arm clearance with both arms at their targets, above D: how tight an end
the episode asks for; :func:`marl_arms.evaluation.layout_stats.episode_targets`) and the share within 10 mm of D.
Episodes that fail in every run are what no seed has learnt. The runs must share one set of evaluation episodes: the
count is read from the lists' summary lines, the env from the ``config.yaml`` beside each list; the runs' envs must draw
the same episodes (checked on the first two).

``--references`` then asks whether the episodes that fail in every run can be solved at all: it runs the classical
references (:data:`REFERENCE_KINDS`) behind the safety filter on each of them, over the env's horizon and over
``HORIZON_FACTOR`` times it, and lists those that end within the success threshold without a collision. A solve
proves the episode solvable; a failure proves nothing (straight IK paths deadlock behind the filter).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
import yaml

from marl_arms.config import STATIC_TASKS, EnvConfig
from marl_arms.control.controllers import ik_reference, tracker_reference
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.evaluation.episodes import evaluate
from marl_arms.evaluation.layout_stats import episode_targets
from marl_arms.safety.filter import FilteredController

SUMMARY = re.compile(r"^(\d+) of (\d+) episodes failed")
"""The summary line of a ``--failures`` list: failed and evaluated episodes."""
TIGHT_MM = 10.0
"""An end within this many mm of D is *tight*."""
REFERENCE_KINDS = {"ik": ik_reference, "tracker": tracker_reference}
"""The classical references ``--references`` tries behind the safety filter (``marl-arms eval --kind``), by name."""
HORIZON_FACTOR = 3
"""``--references`` also tries this many times the env's horizon."""


def read_failures(path: str | Path) -> tuple[set[int], int]:
    """The seeds of the failed episodes of one ``--failures`` list and the number of episodes it evaluated.

    Raises:
        ValueError: for a file without the summary line (not a ``--failures`` list), or whose count of listed
            episodes differs from its summary.
    """
    seeds, total, failed = set(), None, None
    for line in Path(path).read_text().splitlines():
        if match := SUMMARY.match(line):
            failed, total = int(match[1]), int(match[2])
            break
        fields = line.split()
        if fields and fields[0].isdigit():
            seeds.add(int(fields[0]))
    if total is None:
        raise ValueError(f"{path}: no '<n> of <m> episodes failed' line: not a collision_report.py --failures list")
    if len(seeds) != failed:
        raise ValueError(f"{path}: lists {len(seeds)} failed episodes, its summary says {failed}")
    return seeds, total


def episode_env(path: str | Path) -> EnvConfig:
    """The env config of the run a ``--failures`` list belongs to, from the ``config.yaml`` beside it.

    Raises:
        ValueError: without a ``config.yaml`` beside the list, or for a task whose targets move.
    """
    config_path = Path(path).parent / "config.yaml"
    if not config_path.is_file():
        raise ValueError(f"{path}: no config.yaml beside it (the run's env draws the episodes)")
    config = EnvConfig.from_dict(yaml.safe_load(config_path.read_text())["env"])
    if config.task not in STATIC_TASKS:
        raise ValueError(f"{path}: task {config.task!r}; the target clearance needs one of {list(STATIC_TASKS)}")
    return config


def same_episodes(configs: list[EnvConfig], seed: int, count: int = 2) -> bool:
    """Whether every config draws the same start and targets as the first in episodes ``seed .. seed + count - 1``."""
    def draws(config: EnvConfig) -> list[np.ndarray]:
        env, out = DualArmParallelEnv(config), []
        for k in range(count):
            env.reset(seed=seed + k)
            out += [env.sim.q.copy(), env.sim.target_pos[0].copy()]
        return out

    first = draws(configs[0])
    return all(all(np.array_equal(a, b) for a, b in zip(first, draws(c))) for c in configs[1:])


def overlap(failures: list[set[int]], first_seed: int, episodes: int) -> np.ndarray:
    """In how many of the runs each episode ``first_seed + k`` failed. Shape: (episodes,) int."""
    counts = np.zeros(episodes, dtype=int)
    for seeds in failures:
        for seed in seeds:
            counts[seed - first_seed] += 1
    return counts


def report(counts: np.ndarray, target_clearance: np.ndarray, threshold: float, runs: int) -> str:
    """One line per k = 0 .. ``runs``: episodes failed in exactly k runs and their target clearance (m, shape (E,))."""
    above = (target_clearance - threshold) * 1000
    lines = []
    for k in range(runs + 1):
        group = above[counts == k]
        if not len(group):
            lines.append(f"failed in {k} of {runs} runs: 0 episodes")
            continue
        p10, p50, p90 = np.percentile(group, [10, 50, 90])
        lines.append(f"failed in {k} of {runs} runs: {len(group)} episodes; target clearance above D p10 / median / "
                     f"p90 {p10:.0f} / {p50:.0f} / {p90:.0f} mm, {100 * (group < TIGHT_MM).mean():.0f} % within "
                     f"{TIGHT_MM:g} mm")
    return "\n".join(lines)


def solved_by(kind: str, config: EnvConfig, seeds: list[int]) -> list[int]:
    """The episodes of ``seeds`` that the classical reference ``kind`` behind the safety filter ends within the success
    threshold and without a collision (a fresh controller per episode)."""
    solved = []
    for seed in seeds:
        reference = REFERENCE_KINDS[kind](config)
        controller = FilteredController(reference.controller, config)
        if evaluate(controller, config, episodes=1, seed=seed)["success_10mm_no_collision_rate"] > 0:
            solved.append(seed)
    return solved


def reference_report(config: EnvConfig, seeds: list[int]) -> str:
    """``--references``: which of the episodes ``seeds`` each reference solves, over the env's horizon and longer."""
    lines = []
    for steps in (config.max_steps, HORIZON_FACTOR * config.max_steps):
        longer = EnvConfig.from_dict({**config.to_dict(), "max_steps": steps})
        for kind in REFERENCE_KINDS:
            solved = solved_by(kind, longer, seeds)
            lines.append(f"{kind} behind the safety filter, {steps} steps: solves {len(solved)} of the {len(seeds)} "
                         f"episodes failed in every run {solved}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("failures", nargs="+", help="failures.txt files (collision_report.py RUN --failures)")
    p.add_argument("--seed", type=int, default=10_000, help="seed of the first evaluation episode (default 10000)")
    p.add_argument("--references", action="store_true",
                   help="try the classical references behind the safety filter on the episodes failed in every run")
    args = p.parse_args(argv)
    read = [read_failures(path) for path in args.failures]
    totals = {total for _, total in read}
    if len(totals) != 1:
        p.error(f"the lists evaluated different numbers of episodes: {sorted(totals)}")
    episodes = totals.pop()
    seeds = [s for s, _ in read]
    outside = sorted(s for run in seeds for s in run if not args.seed <= s < args.seed + episodes)
    if outside:
        p.error(f"episode seeds {outside[:5]} lie outside {args.seed} .. {args.seed + episodes - 1}: pass --seed")
    configs = [episode_env(path) for path in args.failures]
    if not same_episodes(configs, args.seed):
        p.error("the runs' envs draw different episodes (task, layout or episode settings differ)")
    config = configs[0]
    _, target_clearance = episode_targets(config, episodes, args.seed)
    counts = overlap(seeds, args.seed, episodes)
    print(report(counts, target_clearance, config.collision_threshold, len(seeds)))
    always = [args.seed + int(k) for k in np.flatnonzero(counts == len(seeds))]
    print(f"failed in every run: {always}")
    if args.references:
        print(reference_report(config, always))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
