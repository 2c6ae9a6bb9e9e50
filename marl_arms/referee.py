"""The referee's entry point for a :class:`~marl_arms.controllers.LoadedController`: the coal ParallelEnv
evaluation (:mod:`marl_arms.evaluation`) or, for many more episodes, the batched env's
(:mod:`marl_arms.batched_evaluation`), optionally behind the safety filter (:mod:`marl_arms.safety`)."""

from __future__ import annotations

import time

from marl_arms.batched_evaluation import evaluate_batched
from marl_arms.controllers import LoadedController
from marl_arms.evaluation import evaluate
from marl_arms.safety import evaluate_with_filter


def evaluate_loaded(loaded: LoadedController, episodes: int, seed: int, safety_margin: float | None = None,
                    batched: bool = False) -> dict:
    """Evaluates ``loaded`` on ``episodes`` seeded episodes from ``seed`` (behind the safety filter with
    ``safety_margin``, m, unless None; on the batched env with ``batched``) and adds ``controller``, ``source``,
    ``seed`` and ``eval_seconds``.

    Raises:
        ValueError: for ``episodes`` < 1.
    """
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    start = time.perf_counter()
    evaluator = evaluate_batched if batched else evaluate
    if safety_margin is None:
        metrics = evaluator(loaded.controller, loaded.env_config, episodes, seed)
    else:
        metrics = evaluate_with_filter(loaded.controller, loaded.env_config, episodes, seed, safety_margin,
                                       evaluator)
    metrics.update(controller=loaded.name, source=loaded.source, seed=seed, eval_seconds=time.perf_counter() - start)
    return metrics
