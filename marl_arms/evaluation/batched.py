"""Evaluation of a controller on the batched env: the coal evaluation's metrics on many more episodes per minute.

The coal ParallelEnv (:mod:`marl_arms.evaluation.episodes`) is the referee: every result table is its. But a contact
rate of 1e-4 per episode is a count of about one in 10,000 episodes, mostly noise, and the referee steps one
ParallelEnv per episode through coal. :class:`~marl_arms.envs.batched_env.BatchedDualArmEnv` is the same environment
(transitions proved equal to the ParallelEnv's, float64 to 1e-9) stepped as tensors, so the same controller can be
run on 100,000 or 1,000,000 episodes, and a rare event's rate measured with an interval that says something
(:func:`marl_arms.evaluation.metrics.binomial_upper_bound`). The timings of both are in docs/evaluation.md.

The episodes are the batched env's own draws from ρ0 (the distribution of the ParallelEnv's, not its episodes: batch
``k`` of ``batch_size`` envs is drawn from the env's generator seeded ``seed + k``), so the figures agree with the
referee's in distribution, not episode by episode. With ``referee_episodes`` the batched env plays the referee's own
episodes instead (the ParallelEnv's draws at seeds ``seed, seed + 1, ...``, started with
:meth:`~marl_arms.envs.batched_env.BatchedDualArmEnv.reset_to`) and gives its records, to float rounding
(``tests/evaluation/test_batched_evaluation.py``), in a fraction of its time. Every metric is
:func:`marl_arms.evaluation.episodes.summarise`'s, from the same :class:`~marl_arms.evaluation.episodes.EpisodeRecord`,
plus the contact counts and their upper bounds. The drive torques behind the energy and effort figures come from the
torch twin of the referee's Pinocchio model (:class:`marl_arms.robot.torch_dynamics.TorchDualArmDynamics`, float64
on the CPU whatever the env's dtype, equal to Pinocchio to 1e-9).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.envs.simulator import Episode
from marl_arms.evaluation.episodes import (
    Controller,
    EpisodeRecord,
    Torques,
    concat_records,
    new_record,
    record_effort,
    record_obstacles,
    summarise,
)
from marl_arms.evaluation.metrics import binomial_upper_bound, paper_accuracy
from marl_arms.robot.dynamics import DynamicsConfig
from marl_arms.robot.torch_dynamics import TorchDualArmDynamics


def _numpy(x: torch.Tensor) -> np.ndarray:
    return x.detach().to("cpu", torch.float64).numpy()


def _record_distances(rec: EpisodeRecord, clearance: torch.Tensor, self_distance: torch.Tensor, d: float) -> None:
    """Folds one step's inter-arm clearance (N,) and self distances (N, 2) into the record."""
    clearance = _numpy(clearance)
    rec.min_clearance = np.minimum(rec.min_clearance, clearance)
    rec.collided |= clearance < d
    rec.self_collided |= _numpy(self_distance) < d


def _record_step(rec: EpisodeRecord, info: dict, q: torch.Tensor, ee: torch.Tensor, target: torch.Tensor,
                 origins: np.ndarray, t: int, d: float) -> None:
    """Folds step ``t``'s ``info`` and the joints (N, 2, 7), hands and targets (N, 2, 3) after it into the record,
    as :mod:`marl_arms.evaluation.episodes` does for the ParallelEnv."""
    err = _numpy(info["pos_error"])
    rec.final_error = err
    rec.squared_error_sum += err**2
    rec.max_error = np.maximum(rec.max_error, err)
    rec.cost += _numpy(info["cost"])
    if "orient_error" in info:
        rec.final_orient = _numpy(info["orient_error"])
        rec.squared_orient_sum += rec.final_orient**2
    reached = np.isnan(rec.steps_to_5mm) & (err < 0.005)
    rec.steps_to_5mm[reached] = t
    rec.accuracy = paper_accuracy(_numpy(ee), _numpy(target), origins)
    rec.clips += _numpy(info["joints_clipped"])
    rec.motion += np.abs(_numpy(q) - rec.last_q).sum(-1)
    _record_distances(rec, info["clearance"], info["self_distance"], d)
    if "obstacle_clearance" in info:
        record_obstacles(rec, _numpy(info["obstacle_clearance"]), d)


def twin_torques(base_poses: np.ndarray, dynamics: DynamicsConfig | None = None) -> Torques:
    """:data:`~marl_arms.evaluation.episodes.Torques` from the torch twin (float64, CPU), numpy in and out."""
    twin = TorchDualArmDynamics(base_poses, dynamics, torch.float64)
    return lambda *arrays: _numpy(twin.joint_torques(*(torch.from_numpy(np.ascontiguousarray(a)) for a in arrays)))


def play(controller: Controller, env: BatchedDualArmEnv) -> Iterator[tuple[int, dict, torch.Tensor, torch.Tensor,
                                                                         torch.Tensor]]:
    """Steps the episodes ``env`` has just started (all envs at step 0) to their end under ``controller``.

    Args:
        controller: ``controller(obs (N, 2, 38), state (N, 37)) -> actions (N, 2, 7)`` (numpy).
        env: A batched env without the safety filter in the loop, freshly reset (or started with ``reset_to``).

    Yields:
        ``(t, info, q, ee, target)`` after each step ``t = 1 .. max_steps``: the step's ``info``, the joints (N, 2, 7),
        hands and targets (N, 2, 3) after it (at the last step from before the env resets its episodes).
    """
    if env.safety_filter_margin is not None:
        raise ValueError("the batched evaluation needs an env without the in-loop safety filter (safety_filter_margin "
                         "None): put the filter in the controller instead (marl_arms.safety.filter.FilteredController)")
    if bool((env.t != 0).any()):
        raise ValueError("the batched evaluation needs every env at step 0: reset the env (or reset_to episodes) first")
    rows = torch.arange(env.num_envs, device=env.device)
    for t in range(1, env.max_steps + 1):
        target = env.target_pos[rows, min(t, env.target_pos.shape[1] - 1)].clone()  # before a reset replaces it
        obs, state = env.observe()
        actions = np.asarray(controller(_numpy(obs), _numpy(state)), dtype=np.float64)
        info = env.step(torch.as_tensor(actions, dtype=env.dtype, device=env.device)).info
        last = t == env.max_steps
        yield t, info, info["final_q"] if last else env.q, info["final_ee_pos"] if last else env.ee_pos, target


def record_episodes(controller: Controller, env: BatchedDualArmEnv, dynamics: DynamicsConfig | None = None
                    ) -> EpisodeRecord:
    """The per-episode records of the N episodes ``env`` has just started, run to their end under ``controller``
    (:func:`play`; the env has reset them all again at the end; ``dynamics``: the arms' inertia, friction and torque
    limits, the defaults when None)."""
    d, dt = env.config.collision_threshold, env.config.dt
    origins = env.base_poses[None, :, :3, 3]
    torques = twin_torques(env.base_poses, dynamics)
    limits = (dynamics or DynamicsConfig()).array("torque_limits")
    rec = new_record(env.num_envs)
    rec.last_q = _numpy(env.q)
    _record_distances(rec, env.clearance, env.self_distance, d)
    record_obstacles(rec, _numpy(env.obstacle_clearance), d)
    for t, info, q, ee, target in play(controller, env):
        _record_step(rec, info, q, ee, target, origins, t, d)
        record_effort(rec, _numpy(q), torques, t, dt, limits)
    return rec


def referee_episodes_at(config: EnvConfig, seeds: range) -> list[Episode]:
    """The episodes the coal evaluation plays at ``seeds`` (its ParallelEnv's draw after ``reset(seed=s)``)."""
    sim = DualArmParallelEnv(config).sim
    return [sim.sample_episode(np.random.default_rng(s)) for s in seeds]


def evaluate_batched(controller: Controller, config: EnvConfig, episodes: int = 100_000, seed: int = 10_000,
                     batch_size: int = 10_000, dtype: torch.dtype = torch.float64, level: float = 0.95,
                     referee_episodes: bool = False, dynamics: DynamicsConfig | None = None) -> dict:
    """Evaluates ``controller`` on ``episodes`` ρ0 episodes of the batched env (torch backend, CPU).

    Args:
        controller: As for :func:`marl_arms.evaluation.episodes.evaluate`; behind the safety filter, wrap it in a
            :class:`marl_arms.safety.filter.FilteredController`.
        config: The env config.
        episodes: Number of episodes (>= 1).
        seed: Seed of the first batch's draw (batch ``k`` draws from ``seed + k``).
        batch_size: Episodes run at once (>= 1; memory grows with it).
        dtype: ``torch.float64`` (default: the referee's precision) or ``torch.float32``.
        level: Confidence of the contact rates' upper bounds.
        referee_episodes: Play the coal evaluation's episodes of seeds ``seed .. seed + episodes - 1`` (the same
            figures as :func:`marl_arms.evaluation.episodes.evaluate`, to float rounding) instead of the batched env's
            draws.
        dynamics: The arms' inertia, friction and torque limits (the defaults when None).

    Returns:
        :func:`marl_arms.evaluation.episodes.summarise`'s metrics plus the episode counts ``collision_episodes`` (with
        the other arm), ``self_collision_episodes`` and ``contact_episodes`` (either: issue 13's figure), each with its
        rate's one-sided Clopper-Pearson upper bound at ``level`` (``collision_rate_upper``, ...), ``bound_level``
        and ``backend: "batched"``.

    Raises:
        ValueError: naming a bad ``episodes``, ``batch_size`` or ``level``.
    """
    for name, value in (("episodes", episodes), ("batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    records = []
    for k, start in enumerate(range(0, episodes, batch_size)):
        n = min(batch_size, episodes - start)
        env = BatchedDualArmEnv(config, n, dtype=dtype, seed=seed + k)
        if referee_episodes:
            env.reset_to(referee_episodes_at(config, range(seed + start, seed + start + n)))
        records.append(record_episodes(controller, env, dynamics))
    rec = concat_records(records)
    metrics = summarise(rec, config)
    counts = {"collision": rec.collided, "self_collision": rec.self_collided.any(-1),
              "contact": rec.collided | rec.self_collided.any(-1)}
    if config.obstacles is not None:  # "contact" then counts contacts of any kind
        counts["obstacle_collision"] = rec.obstacle_collided.any(-1)
        counts["contact"] = counts["contact"] | counts["obstacle_collision"]
    for what, happened in counts.items():
        events = int(happened.sum())
        metrics[f"{what}_episodes"] = events
        metrics[f"{what}_rate_upper"] = binomial_upper_bound(events, episodes, level)
    metrics.update(bound_level=level, backend="batched")
    return metrics
