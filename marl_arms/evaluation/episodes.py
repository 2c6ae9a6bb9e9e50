"""Deterministic evaluation of a controller on the coal ParallelEnv (the referee).

A *controller* maps a batch of observations to actions: ``controller(obs, state) -> actions`` with ``obs`` of shape
(E, 2, 38), ``state`` of shape (E, 37) and ``actions`` of shape (E, 2, 7) (numpy). ``E`` ParallelEnvs run in lockstep,
each episode seeded with ``seed + k``, so every controller meets the same targets.

Every step's motion is also priced by the arms' dynamics (:mod:`marl_arms.robot.dynamics`, Pinocchio here, its torch
twin in the batched evaluation): the drive torques of the executed joint trajectory and, from them, each arm's
energy, effort, peak torque share, torque-limit steps and time to rest (:mod:`marl_arms.evaluation.effort`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from marl_arms.config import EnvConfig
from marl_arms.envs.parallel_env import AGENTS, DualArmParallelEnv
from marl_arms.evaluation.effort import effort, mechanical_energy, moving, torque_share
from marl_arms.evaluation.metrics import paper_accuracy, summarise_errors
from marl_arms.robot.dynamics import DualArmDynamics, DynamicsConfig, finite_differences

Controller = Callable[[np.ndarray, np.ndarray], np.ndarray]
Torques = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``torques(q, q̇, q̈, q̇_friction) -> τ``, all of shape (E, 2, 7) (e.g. :meth:`DualArmDynamics.joint_torques`)."""


@dataclass
class EpisodeRecord:
    """Per-episode, per-arm quantities collected while evaluating (arrays of shape (E, 2) unless noted)."""

    final_error: np.ndarray
    squared_error_sum: np.ndarray
    max_error: np.ndarray
    steps_to_5mm: np.ndarray
    accuracy: np.ndarray
    collided: np.ndarray
    """Shape: (E,)."""
    min_clearance: np.ndarray
    """Shape: (E,)."""
    self_collided: np.ndarray
    clips: np.ndarray
    motion: np.ndarray
    last_q: np.ndarray
    """Shape: (E, 2, 7)."""
    cost: np.ndarray
    """Safety cost summed over the episode (near-contact steps). Shape: (E,)."""
    final_orient: np.ndarray
    """Geodesic angle to the target rotation at the last step (rad; zeros with position targets)."""
    squared_orient_sum: np.ndarray
    last_qd: np.ndarray
    """Joint velocities over the last step (rad/s). Shape: (E, 2, 7)."""
    energy: np.ndarray
    """Mechanical energy of the drives, ``Σ |τ q̇| dt`` (J)."""
    effort: np.ndarray
    """``Σ τ² dt`` (N² m² s)."""
    peak_torque_share: np.ndarray
    """Largest ``|τ_i| / τ_max,i`` of the episode."""
    torque_limit_steps: np.ndarray
    """Steps with some joint over its torque limit."""
    torque_limit_steps_any: np.ndarray
    """Steps with some joint of either arm over its torque limit. Shape: (E,)."""
    time_to_rest: np.ndarray
    """The last step in which the arm moved (0: it never did; :func:`marl_arms.evaluation.effort.time_to_rest`)."""
    obstacle_collided: np.ndarray
    """Whether the arm came closer than D to an obstacle (False without obstacles)."""
    min_obstacle_clearance: np.ndarray
    """The arm's smallest clearance to the obstacles (m; +inf without obstacles)."""


def new_record(n: int) -> EpisodeRecord:
    """An empty record of ``n`` episodes (zeros; no step reached 5 mm yet, no clearance seen yet)."""
    zeros = np.zeros((n, 2))
    per_arm = ("final_error", "squared_error_sum", "max_error", "accuracy", "clips", "motion", "final_orient",
               "squared_orient_sum", "energy", "effort", "peak_torque_share", "torque_limit_steps", "time_to_rest")
    return EpisodeRecord(**{f: zeros.copy() for f in per_arm}, steps_to_5mm=np.full((n, 2), np.nan),
                         collided=np.zeros(n, bool), min_clearance=np.full(n, np.inf),
                         self_collided=np.zeros((n, 2), bool), last_q=np.zeros((n, 2, 7)), cost=np.zeros(n),
                         last_qd=np.zeros((n, 2, 7)), torque_limit_steps_any=np.zeros(n),
                         obstacle_collided=np.zeros((n, 2), bool), min_obstacle_clearance=np.full((n, 2), np.inf))


def _observe(envs: list[DualArmParallelEnv]) -> tuple[np.ndarray, np.ndarray]:
    obs = np.stack([e.sim.observations() for e in envs])
    state = np.stack([e.state() for e in envs])
    return obs, state


def run_episodes(controller: Controller, config: EnvConfig, episodes: int, seed: int = 0,
                 batch: int = 250, on_frame: Callable | None = None, dynamics: DynamicsConfig | None = None
                 ) -> EpisodeRecord:
    """Runs ``episodes`` episodes and returns the raw per-episode records (``dynamics``: the arms' inertia, friction
    and torque limits, :class:`~marl_arms.robot.dynamics.DynamicsConfig`'s defaults when None)."""
    model = DualArmDynamics(config.resolved_base_poses(), dynamics)
    limits = model.config.array("torque_limits")
    records = []
    for start in range(0, episodes, batch):
        n = min(batch, episodes - start)
        envs = [DualArmParallelEnv(config) for _ in range(n)]
        for k, e in enumerate(envs):
            e.reset(seed=seed + start + k)
        rec = new_record(n)
        rec.last_q = np.stack([e.sim.q for e in envs])
        _record_distances(rec, envs)
        if on_frame is not None and start == 0:
            on_frame(envs, 0)
        for t in range(config.max_steps):
            obs, state = _observe(envs)
            actions = np.asarray(controller(obs, state), dtype=np.float64)
            infos = [e.step({a: actions[k, i] for i, a in enumerate(AGENTS)})[4] for k, e in enumerate(envs)]
            _record_step(rec, envs, infos, t + 1)
            record_effort(rec, np.stack([e.sim.q for e in envs]), model.joint_torques, t + 1, config.dt, limits)
            if on_frame is not None and start == 0:
                on_frame(envs, t + 1)
        records.append(rec)
    return concat_records(records)


def _record_distances(rec: EpisodeRecord, envs: list[DualArmParallelEnv]) -> None:
    d = envs[0].config.collision_threshold
    clearance = np.array([e.sim.clearance for e in envs])
    rec.min_clearance = np.minimum(rec.min_clearance, clearance)
    rec.collided |= clearance < d
    rec.self_collided |= np.stack([e.sim.self_distance for e in envs]) < d
    record_obstacles(rec, np.stack([e.sim.obstacle_clearance for e in envs]), d)


def record_obstacles(rec: EpisodeRecord, clearance: np.ndarray, d: float) -> None:
    """Folds one step's obstacle clearance of each arm (E, 2; +inf without obstacles) into the record."""
    rec.min_obstacle_clearance = np.minimum(rec.min_obstacle_clearance, clearance)
    rec.obstacle_collided |= clearance < d


def _record_step(rec: EpisodeRecord, envs: list[DualArmParallelEnv], infos: list[dict], t: int) -> None:
    err = np.array([[info[a]["pos_error"] for a in AGENTS] for info in infos])
    rec.final_error = err
    rec.squared_error_sum += err**2
    rec.max_error = np.maximum(rec.max_error, err)
    rec.cost += np.array([info[AGENTS[0]]["cost"] for info in infos])
    if "orient_error" in infos[0][AGENTS[0]]:
        rec.final_orient = np.array([[info[a]["orient_error"] for a in AGENTS] for info in infos])
        rec.squared_orient_sum += rec.final_orient**2
    reached = np.isnan(rec.steps_to_5mm) & (err < 0.005)
    rec.steps_to_5mm[reached] = t
    ee = np.stack([e.sim.ee_pos for e in envs])
    target = np.stack([e.sim.target_pos[e.sim.t] for e in envs])
    origins = np.stack([e.sim.base_poses[:, :3, 3] for e in envs])
    rec.accuracy = paper_accuracy(ee, target, origins)
    rec.clips += np.array([[info[a]["joints_clipped"] for a in AGENTS] for info in infos])
    q = np.stack([e.sim.q for e in envs])
    rec.motion += np.abs(q - rec.last_q).sum(-1)
    _record_distances(rec, envs)


def record_effort(rec: EpisodeRecord, q: np.ndarray, torques: Torques, t: int, dt: float, limits: np.ndarray
                  ) -> None:
    """Folds step ``t``'s drive torques into the record and moves ``rec.last_q``, ``rec.last_qd`` on to it.

    ``q̇_t = (q_t − q_{t−1}) / dt``, ``q̈_t = (q̇_t − q̇_{t−1}) / dt``, ``τ_t = torques(q_{t−1}, q̇_{t−1}, q̈_t, q̇_t)``
    (:meth:`marl_arms.robot.dynamics.DualArmDynamics.trajectory_torques`' scheme, one step at a time).

    Args:
        rec: The record, ``last_q`` and ``last_qd`` still those before the step.
        q: The joints after the step (rad). Shape: (E, 2, 7).
        torques: The drives' inverse dynamics (:data:`Torques`).
        t: The step (1..max_steps).
        dt: The env's step (s).
        limits: Torque limits (N m). Shape: (7,).
    """
    qd, qdd = finite_differences(np.stack([rec.last_q, q]), dt, rec.last_qd)  # (1, E, 2, 7) each
    tau = torques(rec.last_q, rec.last_qd, qdd[0], qd[0])[None]
    rec.energy += mechanical_energy(tau, qd, dt)
    rec.effort += effort(tau, dt)
    share = torque_share(tau[0], limits)  # = peak_torque_share and over_limit of this one step, computed once
    rec.peak_torque_share = np.maximum(rec.peak_torque_share, share.max(-1))
    over = (share > 1.0).any(-1)
    rec.torque_limit_steps += over
    rec.torque_limit_steps_any += over.any(-1)
    rec.time_to_rest[moving(qd[0])] = t
    rec.last_q, rec.last_qd = q, qd[0]


def concat_records(records: list[EpisodeRecord]) -> EpisodeRecord:
    """The records of several batches of episodes as one, in order."""
    names = list(EpisodeRecord.__dataclass_fields__)
    return EpisodeRecord(**{f: np.concatenate([getattr(r, f) for r in records]) for f in names})


POSE_SUCCESS = (0.005, 2.0)
"""A pose target counts as reached within 5 mm and 2 degrees (``success_rate_pose``)."""


def _arm_metrics(rec: EpisodeRecord, arm: slice | int, task: str, max_steps: int, pose: bool = False
                 ) -> dict[str, float]:
    errors = rec.final_error[:, arm].reshape(-1)
    out = summarise_errors(errors)
    out["paper_accuracy"] = float(rec.accuracy[:, arm].mean())
    steps = rec.steps_to_5mm[:, arm].reshape(-1)
    out["steps_to_5mm_mean"] = float(np.nanmean(steps)) if np.isfinite(steps).any() else float("nan")
    out["reached_5mm_rate"] = float(np.isfinite(steps).mean())
    out["joint_clips_per_episode"] = float(rec.clips[:, arm].mean())
    out["self_collision_rate"] = float(rec.self_collided[:, arm].reshape(rec.self_collided.shape[0], -1)
                                       .any(-1).mean())
    if pose:
        degrees = np.degrees(rec.final_orient[:, arm].reshape(-1))
        out["orient_error_deg_mean"] = float(degrees.mean())
        out["orient_error_deg_median"] = float(np.median(degrees))
        out["orient_error_deg_p95"] = float(np.percentile(degrees, 95))
        out["success_rate_pose"] = float(((errors <= POSE_SUCCESS[0]) & (degrees <= POSE_SUCCESS[1])).mean())
        if task == "track":
            out["tracking_orient_rms_deg"] = float(np.degrees(np.sqrt(rec.squared_orient_sum[:, arm].mean()
                                                                      / max_steps)))
    if task == "track":
        out["tracking_rms_mm"] = float(np.sqrt(rec.squared_error_sum[:, arm].mean() / max_steps) * 1000.0)
        out["tracking_max_mm"] = float(rec.max_error[:, arm].max() * 1000.0)
        out["tracking_max_mm_p95"] = float(np.percentile(rec.max_error[:, arm], 95) * 1000.0)
    return out


def _effort_metrics(rec: EpisodeRecord, arm: int | None) -> dict[str, float]:
    """Episode means of one arm's energy, effort, peak torque share, torque-limit steps and time to rest, or (``arm``
    None) of the episode's: both arms' energy and effort summed, the larger peak, the steps with either arm over a
    limit, the steps until both are at rest."""
    if arm is None:
        figures = (rec.energy.sum(-1), rec.effort.sum(-1), rec.peak_torque_share.max(-1), rec.torque_limit_steps_any,
                   rec.time_to_rest.max(-1))
    else:
        figures = tuple(getattr(rec, f)[:, arm] for f in ("energy", "effort", "peak_torque_share",
                                                          "torque_limit_steps", "time_to_rest"))
    keys = ("energy_j_mean", "effort_mean", "peak_torque_share_mean", "torque_limit_steps_mean",
            "time_to_rest_steps_mean")
    return {k: float(v.mean()) for k, v in zip(keys, figures)}


def summarise(rec: EpisodeRecord, config: EnvConfig) -> dict:
    """Turns raw records into the evaluation table (stable top-level keys plus ``per_arm``)."""
    both = slice(None)
    out = {"episodes": int(rec.final_error.shape[0]), "task": config.task}
    pose = config.target == "pose"
    out["target"] = config.target
    out.update(_arm_metrics(rec, both, config.task, config.max_steps, pose))
    out["collision_rate"] = float(rec.collided.mean())
    out["episode_cost_mean"] = float(rec.cost.mean())
    clean = ~rec.collided & ~rec.self_collided.any(-1) & ~rec.obstacle_collided.any(-1)  # no contact of any kind
    out["success_10mm_no_collision_rate"] = float((clean & (rec.final_error <= 0.01).all(-1)).mean())
    out["min_clearance_m"] = float(rec.min_clearance.min())
    out["motion_cost_rad_per_episode"] = float(rec.motion.sum(-1).mean())
    out.update(_effort_metrics(rec, None))
    obstacles = config.obstacles is not None
    if obstacles:
        out["obstacle_collision_rate"] = float(rec.obstacle_collided.any(-1).mean())
        out["min_obstacle_clearance_m"] = float(rec.min_obstacle_clearance.min())
        out["any_contact_rate"] = float((~clean).mean())
    out["per_arm"] = {a: _arm_metrics(rec, i, config.task, config.max_steps, pose) for i, a in enumerate(AGENTS)}
    for a, i in zip(AGENTS, range(2)):
        out["per_arm"][a]["motion_cost_rad_per_episode"] = float(rec.motion[:, i].mean())
        out["per_arm"][a].update(_effort_metrics(rec, i))
        if obstacles:
            out["per_arm"][a]["obstacle_collision_rate"] = float(rec.obstacle_collided[:, i].mean())
            out["per_arm"][a]["min_obstacle_clearance_m"] = float(rec.min_obstacle_clearance[:, i].min())
    return out


def evaluate(controller: Controller, config: EnvConfig, episodes: int = 1000, seed: int = 10_000,
             dynamics: DynamicsConfig | None = None) -> dict:
    """Evaluates ``controller`` on ``episodes`` seeded episodes of the coal ParallelEnv (``dynamics``: as for
    :func:`run_episodes`)."""
    return summarise(run_episodes(controller, config, episodes, seed, dynamics=dynamics), config)


def format_table(metrics: dict) -> str:
    """A plain-text table of the headline metrics, per arm and together."""
    rows = [
        ("final error mean (mm)", "pos_error_mm_mean", "{:.2f}"),
        ("final error median (mm)", "pos_error_mm_median", "{:.2f}"),
        ("final error p95 (mm)", "pos_error_mm_p95", "{:.2f}"),
        ("success < 1 mm", "success_rate_1mm", "{:.1%}"),
        ("success < 5 mm", "success_rate_5mm", "{:.1%}"),
        ("success < 10 mm", "success_rate_10mm", "{:.1%}"),
        ("steps to 5 mm (mean)", "steps_to_5mm_mean", "{:.1f}"),
        ("tracking RMS (mm)", "tracking_rms_mm", "{:.2f}"),
        ("tracking max (mm)", "tracking_max_mm", "{:.2f}"),
        ("orientation error mean (deg)", "orient_error_deg_mean", "{:.2f}"),
        ("orientation error median (deg)", "orient_error_deg_median", "{:.2f}"),
        ("orientation error p95 (deg)", "orient_error_deg_p95", "{:.2f}"),
        ("success < 5 mm and 2 deg", "success_rate_pose", "{:.1%}"),
        ("tracking orientation RMS (deg)", "tracking_orient_rms_deg", "{:.2f}"),
        ("self-collision rate", "self_collision_rate", "{:.2%}"),
        ("joint clips / episode", "joint_clips_per_episode", "{:.1f}"),
        ("motion cost (rad / episode)", "motion_cost_rad_per_episode", "{:.2f}"),
        ("energy (J / episode)", "energy_j_mean", "{:.2f}"),
        ("effort (N²m²s / episode)", "effort_mean", "{:.1f}"),
        ("peak torque / limit", "peak_torque_share_mean", "{:.1%}"),
        ("steps over a torque limit", "torque_limit_steps_mean", "{:.2f}"),
        ("steps until at rest", "time_to_rest_steps_mean", "{:.1f}"),
        ("paper accuracy (cosine)", "paper_accuracy", "{:.4f}"),
        ("obstacle collision rate", "obstacle_collision_rate", "{:.2%}"),
    ]
    arms = list(metrics["per_arm"])
    lines = [f"{'metric':<30}{'both':>12}" + "".join(f"{a:>12}" for a in arms)]
    for label, key, fmt in rows:
        if key not in metrics:
            continue
        values = [metrics[key]] + [metrics["per_arm"][a].get(key, float("nan")) for a in arms]
        lines.append(f"{label:<30}" + "".join(f"{fmt.format(v):>12}" for v in values))
    lines.append(f"{'collision rate (episodes)':<30}{metrics['collision_rate']:>12.2%}")
    lines.append(f"{'safety cost (steps / episode)':<30}{metrics['episode_cost_mean']:>12.3f}")
    lines.append(f"{'success 10 mm, no collision':<30}{metrics['success_10mm_no_collision_rate']:>12.1%}")
    lines.append(f"{'min clearance (mm)':<30}{metrics['min_clearance_m'] * 1000:>12.1f}")
    if "obstacle_collision_rate" in metrics:
        lines.append(f"{'obstacle collision rate':<30}{metrics['obstacle_collision_rate']:>12.2%}")
        lines.append(f"{'min obstacle clearance (mm)':<30}{metrics['min_obstacle_clearance_m'] * 1000:>12.1f}")
        lines.append(f"{'any-contact rate (episodes)':<30}{metrics['any_contact_rate']:>12.2%}")
    if "safety_filter_interventions" in metrics:
        lines.append(f"{'safety filter: steps changed':<30}{metrics['safety_filter_interventions']:>12.2%}")
    lines.append(f"{'episodes':<30}{metrics['episodes']:>12d}")
    for what in ("collision", "self_collision", "contact"):  # the batched evaluation's counts and their bounds
        if f"{what}_rate_upper" in metrics:
            lines.append(f"{what.replace('_', '-')} episodes: {metrics[f'{what}_episodes']} (rate at most "
                         f"{metrics[f'{what}_rate_upper']:.4%} at {metrics['bound_level']:.0%} confidence)")
    return "\n".join(lines)
