"""Benchmarks the OMPL planner's searches against each other, and the learned policy's time per step beside them.

``--planners`` runs each search on the same coal evaluation episodes (seeds ``--seed`` ...) with the same solve
budget, through :func:`marl_arms.evaluation.referee.evaluate_loaded` (the eval's metrics) and prints, per search:
success (both arms within 10 mm, no collision), planned share, path length (rad) and executed steps (medians), and
the planning time (median, p95, ms; split into solve and simplification). The straight-segment shortcut of
:class:`~marl_arms.control.planner.PlanningController` is off here (``--direct`` keeps it), so that every episode is
searched:

- ``rrtconnect``: RRT-Connect (stops at its first path) plus the path simplifier (the planner's search);
- ``rrtconnect_fullround``: the same with OMPL's ``simplifySolution(simplify_time)``, which finishes a first full
  round of the simplifier whatever its time (the planner's simplification before it was capped);
- ``rrtstar``, ``bitstar``: OMPL's asymptotically optimal RRT* and BIT* with a path-length objective, which use the
  whole budget and are not simplified.

``--policy RUN_DIR`` times the policy's controller call on one env's observation (what the evaluation calls once per
step: numpy in, actions out, torch on one thread): median and p95 over ``--calls`` calls after 50 warm-up calls.

Example::

    python -m benchmarks.bench_planner --episodes 20 --planners rrtconnect rrtstar
    python -m benchmarks.bench_planner --planners --policy results/policies/main_mappo_shield_reach
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.controllers import LoadedController
from marl_arms.control.planner import PlannerSettings, PlanningController, silence_exit_messages
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.evaluation.referee import evaluate_loaded

OPTIMIZING = {"rrtstar": "RRTstar", "bitstar": "BITstar"}
"""Asymptotically optimal searches by name: their OMPL ``geometric`` class."""
SEARCHES = ("rrtconnect", "rrtconnect_fullround", *OPTIMIZING)


class FullRoundController(PlanningController):
    """:class:`PlanningController` simplifying with ``simplifySolution`` (a first full round whatever its time)."""

    def simplify_path(self, setup, path) -> None:
        """``setup.simplifySolution(simplify_time)`` (it shortens the solution path in place)."""
        setup.simplifySolution(self.settings.simplify_time)


class OptimizingController(PlanningController):
    """:class:`PlanningController` with an asymptotically optimal OMPL planner minimising the path length (its path
    is not simplified).

    Args:
        config: The env.
        settings: The planner's settings (``time_budget``: the planner's whole time).
        search: A key of :data:`OPTIMIZING`.
    """

    simplify = False

    def __init__(self, config: EnvConfig, settings: PlannerSettings, search: str) -> None:
        super().__init__(config, settings)
        self.search = OPTIMIZING[search]

    def configure(self, setup) -> None:
        """The optimal planner and a path-length objective (no cost threshold: it uses the whole budget)."""
        info = setup.getSpaceInformation()
        setup.setOptimizationObjective(self.ob.PathLengthOptimizationObjective(info))
        setup.setPlanner(getattr(self.og, self.search)(info))


def run_search(search: str, episodes: int, seed: int, budget: float, direct: bool, simplify_time: float) -> dict:
    """One search on ``episodes`` episodes: the eval's success and the planner block's figures."""
    config, settings = EnvConfig(), PlannerSettings(time_budget=budget, simplify_time=simplify_time)
    if search == "rrtconnect":
        controller = PlanningController(config, settings)
    elif search == "rrtconnect_fullround":
        controller = FullRoundController(config, settings)
    else:
        controller = OptimizingController(config, settings, search)
    controller.direct_first = direct
    metrics = evaluate_loaded(LoadedController(search, controller, config), episodes, seed)
    block = controller.summary()
    keys = ("planned_share", "fits_horizon_share", "path_length_rad_median", "path_steps_median", "planning_ms_median",
            "planning_ms_p95", "solve_ms_median", "solve_ms_p95", "simplify_ms_median", "simplify_ms_p95",
            "validity_calls_median", "direct_share")
    calls = sum(p.validity_calls for p in controller.plans)
    return {"search": search, "success_10mm_no_collision": metrics["success_10mm_no_collision_rate"],
            **{k: block[k] for k in keys}, "searched": searched_figures(controller),
            "ms_per_validity_call": sum(p.planning_ms for p in controller.plans) / max(calls, 1),
            "path_length_rad": [p.path_length for p in controller.plans]}


def searched_figures(controller: PlanningController) -> dict:
    """The figures of the episodes that were searched (no valid straight segment): how many, planned share, path
    length and steps (medians over the planned ones), planning time median (ms)."""
    plans = [p for p in controller.plans if not p.direct]
    planned = [p for p in plans if p.planned]
    median = (lambda v: float(np.median(v))) if planned else (lambda v: float("nan"))
    return {"episodes": len(plans), "planned_share": len(planned) / len(plans) if plans else float("nan"),
            "path_length_rad_median": median([p.path_length for p in planned]),
            "path_steps_median": median([p.steps for p in planned]),
            "planning_ms_median": float(np.median([p.planning_ms for p in plans])) if plans else float("nan")}


def time_policy(path: str, calls: int, seed: int) -> dict:
    """Median and p95 (ms) of the policy's controller call on one env's observation (torch on one thread)."""
    from trainers.loading import load_controller

    torch.set_num_threads(1)
    loaded = load_controller(path)
    env = DualArmParallelEnv(loaded.env_config)
    env.reset(seed=seed)
    obs, state = env.sim.observations()[None], env.state()[None]
    for _ in range(50):
        loaded.controller(obs, state)
    times = []
    for _ in range(calls):
        tick = time.perf_counter()
        loaded.controller(obs, state)
        times.append((time.perf_counter() - tick) * 1e3)
    return {"policy": path, "calls": calls, "step_ms_median": float(np.median(times)),
            "step_ms_p95": float(np.percentile(times, 95))}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--planners", nargs="*", default=["rrtconnect", "rrtstar"], choices=SEARCHES,
                   help="searches to compare (default rrtconnect rrtstar; none: only --policy)")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=10_000, help="first episode seed (default 10000, the eval's)")
    p.add_argument("--budget", type=float, default=1.0, help="solve budget per episode (s, default 1.0)")
    p.add_argument("--simplify-time", type=float, default=PlannerSettings.simplify_time,
                   help=f"the path simplifier's time per episode (s, default {PlannerSettings.simplify_time})")
    p.add_argument("--direct", action="store_true", help="keep the straight-segment shortcut")
    p.add_argument("--policy", help="also time this run folder's policy per step")
    p.add_argument("--calls", type=int, default=2000, help="policy calls to time (default 2000)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.calls < 1:
        raise SystemExit(f"--episodes and --calls must be >= 1, got {args.episodes}, {args.calls}")
    return args


def main(argv: list[str] | None = None) -> None:
    """Runs the benchmark and prints its figures."""
    args = parse_args(argv)
    silence_exit_messages()
    out: dict = {"episodes": args.episodes, "seed": args.seed, "budget_s": args.budget,
                 "simplify_time_s": args.simplify_time, "direct": args.direct,
                 "searches": [run_search(s, args.episodes, args.seed, args.budget, args.direct, args.simplify_time)
                              for s in args.planners]}
    if args.policy:
        out["policy"] = time_policy(args.policy, args.calls, args.seed)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for row in out["searches"]:
        print(f"{row['search']:<11} success {row['success_10mm_no_collision']:6.1%}  planned "
              f"{row['planned_share']:6.1%}  fits {row['fits_horizon_share']:6.1%}  path "
              f"{row['path_length_rad_median']:.2f} rad  steps "
              f"{row['path_steps_median']:.0f}  planning "
              f"{row['planning_ms_median']:.0f} / {row['planning_ms_p95']:.0f} ms (median / p95; solve "
              f"{row['solve_ms_median']:.0f} / {row['solve_ms_p95']:.0f}, simplify {row['simplify_ms_median']:.0f} / "
              f"{row['simplify_ms_p95']:.0f}; {row['ms_per_validity_call']:.2f} ms per validity call)")
        part = row["searched"]
        print(f"{'':<11} searched episodes {part['episodes']}: planned {part['planned_share']:6.1%}  path "
              f"{part['path_length_rad_median']:.2f} rad  steps {part['path_steps_median']:.0f}  planning "
              f"{part['planning_ms_median']:.0f} ms (medians)")
    if "policy" in out:
        p = out["policy"]
        print(f"policy {p['policy']}: {p['step_ms_median']:.3f} ms per step (median; p95 {p['step_ms_p95']:.3f}) "
              f"over {p['calls']} calls")


if __name__ == "__main__":
    main()
