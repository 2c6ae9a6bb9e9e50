"""The batched evaluation gives the coal evaluation's records on the same episodes, and its contact bounds."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.controllers import reference_controller
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.envs.simulator import Episode
from marl_arms.evaluation.batched import evaluate_batched, record_episodes, referee_episodes_at
from marl_arms.evaluation.episodes import evaluate, run_episodes, summarise
from marl_arms.evaluation.metrics import binomial_upper_bound
from marl_arms.safety.filter import FilteredController, evaluate_with_filter


@pytest.mark.parametrize(("task", "target"), [("reach", "position"), ("track", "position"), ("reach", "pose")])
def test_records_equal_the_coal_evaluations_on_the_same_episodes(task: str, target: str) -> None:
    # the plain IK, not the tracker: the tracker's joint-limit step can flip on a 1e-16 difference of its input
    config = EnvConfig(task=task, target=target, max_steps=12 if task == "track" else 30)  # track: IK every step
    make = lambda: reference_controller("ik_plain", task=task, target=target).controller  # noqa: E731
    n = 8 if task == "track" else 24
    reference = run_episodes(make(), config, n, seed=500)
    env = BatchedDualArmEnv(config, n, dtype=torch.float64)
    env.reset_to(referee_episodes_at(config, range(500, 500 + n)))
    record = record_episodes(make(), env)
    for field in dataclasses.fields(record):
        np.testing.assert_allclose(getattr(record, field.name), getattr(reference, field.name), rtol=1e-9,
                                   atol=1e-9, err_msg=field.name)
    assert summarise(record, config).keys() == summarise(reference, config).keys()
    if task == "reach":
        assert reference.collided.any()  # the plain IK ignores the other arm: the contact fields are exercised


def test_evaluate_batched_counts_contacts_and_bounds_them() -> None:
    config = EnvConfig(max_steps=30)
    controller = reference_controller("ik_plain").controller
    metrics = evaluate_batched(controller, config, episodes=30, seed=3, batch_size=12)
    assert metrics["episodes"] == 30 and metrics["backend"] == "batched"
    assert metrics["collision_episodes"] == round(metrics["collision_rate"] * 30) > 0
    assert metrics["collision_rate_upper"] == binomial_upper_bound(metrics["collision_episodes"], 30)
    assert metrics["collision_rate_upper"] > metrics["collision_rate"]
    assert metrics["self_collision_rate_upper"] >= metrics["self_collision_episodes"] / 30
    assert max(metrics["collision_episodes"], metrics["self_collision_episodes"]) <= metrics["contact_episodes"] \
        <= metrics["collision_episodes"] + metrics["self_collision_episodes"]
    again = evaluate_batched(reference_controller("ik_plain").controller, config, episodes=30, seed=3, batch_size=12)
    assert again == metrics  # seeded: batch k draws from seed + k
    other = evaluate_batched(reference_controller("ik_plain").controller, config, episodes=30, seed=4, batch_size=12)
    assert other["pos_error_mm_mean"] != metrics["pos_error_mm_mean"]


def test_referee_episodes_are_the_coal_evaluations() -> None:
    config = EnvConfig(max_steps=25)
    episodes = referee_episodes_at(config, range(40, 43))
    for k, episode in enumerate(episodes):
        env = DualArmParallelEnv(config)
        env.reset(seed=40 + k)
        assert isinstance(episode, Episode) and np.array_equal(env.sim.q, episode.q0)
    # per row and stateless (the IK's random restarts depend on how the episodes are batched): each arm's joints
    # driven towards the other arm's, which brings the arms together
    def controller(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        q = state[:, :14].reshape(-1, 2, 7)
        return np.clip(3.0 * (q[:, ::-1] - q), -1.0, 1.0)

    coal = evaluate(controller, config, 20, seed=40)
    batched = evaluate_batched(controller, config, 20, seed=40, batch_size=8, referee_episodes=True)
    assert coal["collision_rate"] > 0.0 and batched["collision_episodes"] == round(20 * coal["collision_rate"])
    for key, value in coal.items():
        if isinstance(value, float):
            assert batched[key] == pytest.approx(value, rel=1e-9, abs=1e-12, nan_ok=True), key
    for arm in ("arm_0", "arm_1"):
        for key, value in coal["per_arm"][arm].items():
            assert batched["per_arm"][arm][key] == pytest.approx(value, rel=1e-9, abs=1e-12, nan_ok=True), (arm, key)


def test_evaluate_batched_behind_the_filter_removes_the_contacts() -> None:
    config = EnvConfig(max_steps=30)
    metrics = evaluate_with_filter(reference_controller("ik_plain").controller, config, 30, 3,
                                   evaluator=evaluate_batched)
    assert metrics["collision_episodes"] == 0 and metrics["safety_filter_interventions"] > 0.0
    assert metrics["collision_rate_upper"] == binomial_upper_bound(0, 30)


@pytest.mark.parametrize(("kwargs", "message"), [({"episodes": 0}, "episodes must be an integer >= 1, got 0"),
                                                 ({"batch_size": 2.5}, "batch_size must be an integer >= 1, got 2.5"),
                                                 ({"level": 1.0}, "level must be in (0, 1), got 1.0")])
def test_evaluate_batched_refuses_bad_settings(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        evaluate_batched(reference_controller("ik").controller, EnvConfig(max_steps=5), **kwargs)


def test_record_episodes_needs_fresh_envs_without_the_filter() -> None:
    controller = reference_controller("ik").controller
    env = BatchedDualArmEnv(EnvConfig(max_steps=5), 3)
    env.step(torch.zeros(3, 2, 7))
    with pytest.raises(ValueError, match="every env at step 0"):
        record_episodes(controller, env)
    filtered = BatchedDualArmEnv(EnvConfig(max_steps=5), 3, safety_filter_margin=0.003)
    with pytest.raises(ValueError, match="without the in-loop safety filter"):
        record_episodes(FilteredController(controller, EnvConfig(max_steps=5)), filtered)


def test_binomial_upper_bound_is_clopper_pearsons() -> None:
    stats = pytest.importorskip("scipy.stats")
    for events, trials in ((0, 10_000), (1, 10_000), (3, 10_000), (23, 100_000), (7, 20), (0, 1)):
        expected = stats.beta.ppf(0.95, events + 1, trials - events)
        assert binomial_upper_bound(events, trials) == pytest.approx(expected, rel=1e-9)
    assert binomial_upper_bound(0, 10_000) == pytest.approx(1.0 - 0.05 ** (1 / 10_000), rel=1e-12)
    assert binomial_upper_bound(5, 5) == 1.0
    assert binomial_upper_bound(2, 1_000, level=0.99) > binomial_upper_bound(2, 1_000)


@pytest.mark.parametrize(("args", "message"), [((-1, 10), "need 0 <= events <= trials"), ((11, 10), "events=11"),
                                               ((1, 0), "trials >= 1"), ((1.0, 10), "events must be an integer"),
                                               ((1, 10, 0.0), "level must be in")])
def test_binomial_upper_bound_refuses_bad_input(args: tuple, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        binomial_upper_bound(*args)


@pytest.mark.notebook
def test_the_committed_referee_episode_evaluations_equal_the_coal_ones() -> None:
    """Records holding both: every figure of ``marl-arms eval RUN --batched --referee-episodes --episodes 10000`` is
    that of the coal evaluation of the same 10,000 episodes (``eval_10000_episodes.json``)."""
    root = Path(__file__).resolve().parents[2] / "results" / "run_records"
    pairs = [(r / "eval_10000_episodes.json", r / "eval_referee_10000_episodes.json") for r in sorted(root.iterdir())
             if (r / "eval_referee_10000_episodes.json").is_file() and (r / "eval_10000_episodes.json").is_file()]
    assert len(pairs) >= 2

    def figures(metrics: dict, prefix: str = "") -> dict[str, float]:
        flat = {}
        for key, value in metrics.items():
            if isinstance(value, dict):
                flat.update(figures(value, f"{prefix}{key}."))
            elif isinstance(value, (int, float)) and not isinstance(value, bool) and key not in ("eval_seconds",):
                flat[prefix + key] = value
        return flat

    for coal_file, batched_file in pairs:
        coal, batched = figures(json.loads(coal_file.read_text())), figures(json.loads(batched_file.read_text()))
        assert set(coal) <= set(batched), coal_file.parent.name
        for key, value in coal.items():
            assert batched[key] == pytest.approx(value, rel=1e-9, abs=1e-12), (coal_file.parent.name, key)
