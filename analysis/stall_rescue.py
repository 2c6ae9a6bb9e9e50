"""Are a policy's failed episodes traps or stalls? Hand each one over from where it ended.

    python -m analysis.stall_rescue RUN_DIR [--episodes 1000] [--seed 10000] [--steps STEPS] [--json FILE]
    python -m analysis.stall_rescue --markdown FILE.json [FILE.json ...]   # the docs' table of such files

Runs the same seeded coal ParallelEnv episodes as ``marl-arms eval``, takes every failed one (an arm ends more than
``success_threshold``, 10 mm, off) and measures, for its lagging arms:

* **the joint-limit trap ratio** ``r = |J_freeᵀ e| / |J_pᵀ e|``: the error's descent direction ``J_pᵀ e`` (e = target -
  hand) with the joints it pushes past a limit taken out. ``r`` near 0: the limits stop every first-order way
  towards the target (a trap); near 1: the arm could go on with its other joints.
* **a restart from the end state**, ``STEPS`` more steps (default: the task's ``max_steps``) with the same targets,
  of (a) the policy itself (a new episode from there: its time-left input starts again at 1) and (b) the classical
  tracker (``marl_arms.control.tracker``: proportional control with joint-limit weights, blind to the other arm),
  counting the episodes where both arms end within ``success_threshold`` and, of those, the ones without contact.

A policy that does not get out while the tracker does has *stalled* (a fixed point of the policy), not met a wall.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from analysis import collision_report
from marl_arms.config import EnvConfig
from marl_arms.control.controllers import Controller, tracker_reference
from marl_arms.envs.parallel_env import AGENTS, DualArmParallelEnv
from marl_arms.envs.simulator import Episode
from marl_arms.evaluation.episodes import run_episodes
from trainers.loading import load_controller


def trap_ratio(q: np.ndarray, error: np.ndarray, base_poses: np.ndarray) -> np.ndarray:
    """``|J_freeᵀ e| / |J_pᵀ e|`` per arm (module docstring). Shapes: q (E, 7) rad, error (E, 3) m (world), base_poses
    (E, 4, 4) -> (E,)."""
    full = collision_report.descent(q, error, base_poses)
    free = np.where(collision_report.at_limit(q) * full > 0, 0.0, full)
    return np.linalg.norm(free, axis=1) / np.maximum(np.linalg.norm(full, axis=1), 1e-12)


def restart(controller: Controller, config: EnvConfig, episodes: list[Episode], steps: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """Runs ``controller`` from each episode's start for ``steps`` steps.

    Returns:
        ``(final errors (E, 2) m, touched (E,))``: touched where a step went below D (inter-arm or self).
    """
    config = EnvConfig.from_dict({**config.to_dict(), "max_steps": steps})
    envs = [DualArmParallelEnv(config) for _ in episodes]
    for env, episode in zip(envs, episodes):
        env.reset(options={"episode": Episode(episode.q0, episode.target_q[:1].repeat(steps + 1, 0))})
    touched = np.zeros(len(envs), dtype=bool)
    d = config.collision_threshold
    for _ in range(steps):
        obs, state = np.stack([e.sim.observations() for e in envs]), np.stack([e.state() for e in envs])
        actions = np.asarray(controller(obs, state), dtype=np.float64)
        for k, env in enumerate(envs):
            env.step({a: actions[k, i] for i, a in enumerate(AGENTS)})
            touched[k] |= env.sim.clearance < d or bool((env.sim.self_distance < d).any())
    return np.stack([e.sim.pos_error for e in envs]), touched


def failed_end_states(controller: Controller, config: EnvConfig, episodes: int, seed: int
                      ) -> tuple[np.ndarray, list[Episode]]:
    """The failed episodes' indices and their end states as new episodes with the same targets."""
    rec = run_episodes(controller, config, episodes, seed=seed)
    failed = np.flatnonzero((rec.final_error > config.success_threshold).any(1))
    starts = []
    for k in failed:
        env = DualArmParallelEnv(config)
        env.reset(seed=seed + int(k))
        starts.append(Episode(q0=rec.last_q[k], target_q=env.sim.episode.target_q))
    return failed, starts


def rescue(controller: Controller, config: EnvConfig, episodes: int, seed: int, steps: int) -> dict:
    """The figures of the module docstring as a dict."""
    failed, starts = failed_end_states(controller, config, episodes, seed)
    out = {"episodes": episodes, "failed": len(failed)}
    if not len(failed):
        return out
    base_poses = config.resolved_base_poses()
    envs = [DualArmParallelEnv(config) for _ in starts]
    for env, episode in zip(envs, starts):
        env.reset(options={"episode": episode})
    error_vectors = np.stack([e.sim.target_pos[0] - e.sim.ee_pos for e in envs])  # (F, 2, 3)
    lagging = np.linalg.norm(error_vectors, axis=-1).argmax(1)
    rows = np.arange(len(starts))
    ratio = trap_ratio(np.stack([e.q0 for e in starts])[rows, lagging], error_vectors[rows, lagging],
                       base_poses[lagging])
    out["trap_ratio_quantiles"] = dict(zip(("p10", "p25", "p50", "p75", "p90"),
                                           np.quantile(ratio, [0.1, 0.25, 0.5, 0.75, 0.9]).round(3).tolist()))
    out["trapped_share"] = float((ratio < 0.2).mean())
    for name, ctrl in (("policy", controller), ("tracker", tracker_reference(config).controller)):
        error, touched = restart(ctrl, config, starts, steps)
        reached = (error <= config.success_threshold).all(1)
        out[name] = {"reached": int(reached.sum()), "reached_without_contact": int((reached & ~touched).sum()),
                     "worst_arm_error_mm_median": float(np.median(error.max(1)) * 1000)}
    return out


def markdown(paths: list[str]) -> str:
    """One table row per ``--json`` file, named by its folder."""
    lines = ["| run | episodes an arm ends > 10 mm off | trap ratio: p10 / median / p90 | trapped (< 0.2) | "
             "policy restarted: reached | tracker: reached | of them without contact |",
             "|---|---|---|---|---|---|---|"]
    for path in paths:
        d = json.loads(Path(path).read_text())
        q = d["trap_ratio_quantiles"]
        lines.append(f"| {Path(path).parent.name} | {d['failed']} | {q['p10']:.2f} / {q['p50']:.2f} / {q['p90']:.2f} | "
                     f"{100 * d['trapped_share']:.1f} % | {d['policy']['reached']} | {d['tracker']['reached']} | "
                     f"{d['tracker']['reached_without_contact']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", nargs="?", help="run folder, checkpoint or ONNX file")
    p.add_argument("--markdown", nargs="+", metavar="FILE", help="print the table of these --json files instead")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--steps", type=int, help="steps of the restart (default: the task's max_steps)")
    p.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = p.parse_args(argv)
    if args.markdown:
        print(markdown(args.markdown))
        return 0
    if args.run is None:
        p.error("give a run folder (or --markdown FILE ...)")
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.steps is not None and args.steps < 1:
        p.error(f"--steps must be >= 1, got {args.steps}")
    loaded = load_controller(args.run)
    config = loaded.env_config
    if config.task not in ("reach", "cross"):
        p.error(f"the restart keeps a static target: tasks 'reach' and 'cross', got {config.task!r}")
    torch.set_num_threads(1)
    out = rescue(loaded.controller, config, args.episodes, args.seed, args.steps or config.max_steps)
    print(json.dumps(out, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
