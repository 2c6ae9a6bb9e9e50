"""Deterministic evaluation of a controller on the coal ParallelEnv (the referee).

A *controller* maps a batch of observations to actions: ``controller(obs, state) -> actions`` with ``obs`` of shape
(E, 2, 38), ``state`` of shape (E, 37) and ``actions`` of shape (E, 2, 7) (numpy). ``E`` ParallelEnvs run in lockstep,
each episode seeded with ``seed + k``, so every controller meets the same targets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from marl_arms.config import EnvConfig
from marl_arms.envs.parallel_env import AGENTS, DualArmParallelEnv
from marl_arms.evaluation.metrics import paper_accuracy, summarise_errors

Controller = Callable[[np.ndarray, np.ndarray], np.ndarray]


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


def new_record(n: int) -> EpisodeRecord:
    """An empty record of ``n`` episodes (zeros; no step reached 5 mm yet, no clearance seen yet)."""
    zeros = np.zeros((n, 2))
    return EpisodeRecord(zeros.copy(), zeros.copy(), zeros.copy(), np.full((n, 2), np.nan), zeros.copy(),
                         np.zeros(n, bool), np.full(n, np.inf), np.zeros((n, 2), bool), zeros.copy(), zeros.copy(),
                         np.zeros((n, 2, 7)), np.zeros(n), zeros.copy(), zeros.copy())


def _observe(envs: list[DualArmParallelEnv]) -> tuple[np.ndarray, np.ndarray]:
    obs = np.stack([e.sim.observations() for e in envs])
    state = np.stack([e.state() for e in envs])
    return obs, state


def run_episodes(controller: Controller, config: EnvConfig, episodes: int, seed: int = 0,
                 batch: int = 250, on_frame: Callable | None = None) -> EpisodeRecord:
    """Runs ``episodes`` episodes and returns the raw per-episode records."""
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
    rec.last_q = q
    _record_distances(rec, envs)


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


def summarise(rec: EpisodeRecord, config: EnvConfig) -> dict:
    """Turns raw records into the evaluation table (stable top-level keys plus ``per_arm``)."""
    both = slice(None)
    out = {"episodes": int(rec.final_error.shape[0]), "task": config.task}
    pose = config.target == "pose"
    out["target"] = config.target
    out.update(_arm_metrics(rec, both, config.task, config.max_steps, pose))
    out["collision_rate"] = float(rec.collided.mean())
    out["episode_cost_mean"] = float(rec.cost.mean())
    clean = ~rec.collided & ~rec.self_collided.any(-1)
    out["success_10mm_no_collision_rate"] = float((clean & (rec.final_error <= 0.01).all(-1)).mean())
    out["min_clearance_m"] = float(rec.min_clearance.min())
    out["motion_cost_rad_per_episode"] = float(rec.motion.sum(-1).mean())
    out["per_arm"] = {a: _arm_metrics(rec, i, config.task, config.max_steps, pose) for i, a in enumerate(AGENTS)}
    for a, i in zip(AGENTS, range(2)):
        out["per_arm"][a]["motion_cost_rad_per_episode"] = float(rec.motion[:, i].mean())
    return out


def evaluate(controller: Controller, config: EnvConfig, episodes: int = 1000, seed: int = 10_000) -> dict:
    """Evaluates ``controller`` on ``episodes`` seeded episodes of the coal ParallelEnv."""
    return summarise(run_episodes(controller, config, episodes, seed), config)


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
        ("paper accuracy (cosine)", "paper_accuracy", "{:.4f}"),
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
    if "safety_filter_interventions" in metrics:
        lines.append(f"{'safety filter: steps changed':<30}{metrics['safety_filter_interventions']:>12.2%}")
    lines.append(f"{'episodes':<30}{metrics['episodes']:>12d}")
    for what in ("collision", "self_collision", "contact"):  # the batched evaluation's counts and their bounds
        if f"{what}_rate_upper" in metrics:
            lines.append(f"{what.replace('_', '-')} episodes: {metrics[f'{what}_episodes']} (rate at most "
                         f"{metrics[f'{what}_rate_upper']:.4%} at {metrics['bound_level']:.0%} confidence)")
    return "\n".join(lines)
