"""The referee's entry point for a :class:`~marl_arms.control.controllers.LoadedController`: the coal ParallelEnv
evaluation (:mod:`marl_arms.evaluation.episodes`) or, for many more episodes, the batched env's
(:mod:`marl_arms.evaluation.batched`), optionally behind the safety filter (:mod:`marl_arms.safety.filter`)."""

from __future__ import annotations

import time
from functools import partial

from marl_arms.control.controllers import LoadedController
from marl_arms.evaluation.batched import evaluate_batched
from marl_arms.evaluation.episodes import evaluate
from marl_arms.safety.filter import evaluate_with_filter


def evaluate_loaded(loaded: LoadedController, episodes: int, seed: int, safety_margin: float | None = None,
                    batched: bool = False, referee_episodes: bool = False) -> dict:
    """Evaluates ``loaded`` on ``episodes`` seeded episodes from ``seed`` (behind the safety filter with
    ``safety_margin``, m, unless None; on the batched env with ``batched``, there on the coal evaluation's own
    episodes with ``referee_episodes``) and adds ``controller``, ``source``, ``seed`` and ``eval_seconds``.

    Raises:
        ValueError: for ``episodes`` < 1.
    """
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    if referee_episodes and not batched:
        raise ValueError("--referee-episodes plays the coal evaluation's episodes on the batched env: add --batched")
    start = time.perf_counter()
    evaluator = partial(evaluate_batched, referee_episodes=referee_episodes) if batched else evaluate
    if safety_margin is None:
        metrics = evaluator(loaded.controller, loaded.env_config, episodes, seed)
    else:
        metrics = evaluate_with_filter(loaded.controller, loaded.env_config, episodes, seed, safety_margin,
                                       evaluator)
    metrics.update(controller=loaded.name, source=loaded.source, seed=seed, eval_seconds=time.perf_counter() - start)
    return metrics
