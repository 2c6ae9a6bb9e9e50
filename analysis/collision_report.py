"""Where a controller touches the other arm or itself, or fails an episode: one line per such evaluation episode.

    python -m analysis.collision_report RUN_DIR [--episodes 1000] [--seed 10000] [--safety-filter] [--failures]
        [--batched]

Runs the same seeded coal ParallelEnv episodes as ``marl-arms eval`` and prints, for each episode with a step below
D: the first and last such step, how many steps, the clearance at the start, its minimum and at the end, and both
arms' final errors; then a summary (collisions in the first 5 steps, median start clearance of colliding episodes
against all). Then the same for the *self* contacts (an arm's upper arm and hand closer than D, the one self pair of
:mod:`marl_arms.robot.collision`), one line per arm and episode: its self distance at the start, minimum, end and at the
target's configuration, the arm's final error, the elbow angle and the joints at a limit when it first touched; and
how many arms (and target configurations) come within ``SELF_NEAR`` of D at all. ``--batched`` plays the same
episodes on the batched env (:func:`marl_arms.evaluation.batched.referee_episodes_at`), which gives the same report
to float rounding in a fraction of the time: enough for the rare contacts of 100,000 episodes.

With ``--failures``, every *failed* episode instead (an arm ends more than ``success_threshold``, 10 mm, off, or a
step is below D: the crossing task's episode success, negated): the lagging arm (the one farther off at the end), its
error at 50, 70, 85 and 100 % of the episode, the other arm's final error and whether the arms collided; then how
many failed episodes end with the other arm at its target, and how many lagging arms *stalled* (their error shrank by
less than ``STALL_SHARE`` over the last 30 % of the episode: stuck, not slow) rather than still closing in. Each
failed episode also gets its likely cause: ``blocked`` where the median inter-arm clearance over the last 30 % of the
episode is within ``BLOCKED_MARGIN`` of D (the arms pressed together: a deadlock), ``limit`` where the lagging arm
ends with a joint within ``LIMIT_MARGIN`` of its range *and that limit is in the way*: the joint's component of the
error's descent direction ``J_pᵀ e`` (e = target - hand) points past the limit, so the greedy motion towards the target
is the one the limit stops. A joint merely resting on its limit does not count (trained policies park joints on their
limits in most successful episodes too; the summary gives that base rate). The last line says where the failed and
the successful episodes come to rest: their inter-arm clearance over the last 30 %, and how many rest inside the
band where the shared ``clearance_hinge`` reward term pushes the arms apart. Two lines before it say where the
targets of the failed episodes lie (static tasks; :func:`marl_arms.evaluation.layout_stats.episode_targets`): the
failure rate by *target clearance* (the clearance with both arms at their targets: how tight the end the episode asks
for is) and, on ``reach``, how often the lagging arm's target lies past the mid-plane, on the other arm's side, against
how often each arm's targets do in all the episodes.
"""

from __future__ import annotations

import argparse
from typing import NamedTuple

import numpy as np
import torch

from marl_arms.config import STATIC_TASKS
from marl_arms.control.ik import position_jacobian
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.parallel_env import AGENTS, DualArmParallelEnv
from marl_arms.evaluation.batched import play, referee_episodes_at
from marl_arms.evaluation.layout_stats import episode_targets
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics
from marl_arms.safety.filter import FilteredController
from trainers.loading import load_controller

CHECKPOINTS = (0.5, 0.7, 0.85, 1.0)
"""Shares of the episode at which ``--failures`` prints the lagging arm's error."""
STALL_SHARE = 0.1
"""A lagging arm whose error shrank by less than this share over the last 30 % of the episode stalled."""
LATE_SHARE = 0.7
"""The late part of an episode, where stalls and blocks are judged: from this share of its steps on (the last 30 %)."""
BLOCKED_MARGIN = 0.03
"""A failed episode whose median clearance over its last 30 % is below D plus this (m) is ``blocked``."""
LIMIT_MARGIN = 0.02
"""A lagging arm that ends with a joint this close (rad) to a limit of Table 1 is at a ``limit``."""
TARGET_CLEARANCE_BINS_MM = (0, 3, 10, 20, 30, 60)
"""Lower edges of the target-clearance bins of ``--failures``, in mm above D (the last bin is open)."""


class Traces(NamedTuple):
    """What :func:`clearance_traces` records of every evaluation episode (E episodes of T steps; step 0 = the start).

    Attributes:
        clearance: Inter-arm clearance (m). Shape: (E, T + 1).
        errors: Both arms' position errors (m). Shape: (E, T + 1, 2).
        q: Joint angles (rad). Shape: (E, T + 1, 2, 7).
        final_error: Target minus hand at the end (world, m). Shape: (E, 2, 3).
        self_distance: Each arm's self distance, upper arm to hand (m). Shape: (E, T + 1, 2).
        target_q: The joint angles the targets were drawn from (FK; static tasks) (rad). Shape: (E, 2, 7).
    """

    clearance: np.ndarray
    errors: np.ndarray
    q: np.ndarray
    final_error: np.ndarray
    self_distance: np.ndarray
    target_q: np.ndarray

    @property
    def final_q(self) -> np.ndarray:
        """Joint angles at the end (rad). Shape: (E, 2, 7)."""
        return self.q[:, -1]


def clearance_traces(controller, config, episodes: int, seed: int) -> Traces:
    """Runs ``episodes`` seeded coal ParallelEnv episodes (seeds ``seed``, ``seed + 1``, ...) of ``controller`` and
    records every step (:class:`Traces`)."""
    envs = [DualArmParallelEnv(config) for _ in range(episodes)]
    for k, env in enumerate(envs):
        env.reset(seed=seed + k)
    shape = (episodes, config.max_steps + 1)
    clearance, errors, self_d = np.zeros(shape), np.zeros((*shape, 2)), np.zeros((*shape, 2))
    q = np.zeros((*shape, 2, 7))

    def record(t: int) -> None:
        clearance[:, t], errors[:, t] = [e.sim.clearance for e in envs], [e.sim.pos_error for e in envs]
        self_d[:, t], q[:, t] = [e.sim.self_distance for e in envs], [e.sim.q for e in envs]

    record(0)
    for t in range(config.max_steps):
        obs = np.stack([e.sim.observations() for e in envs])
        actions = np.asarray(controller(obs, np.stack([e.state() for e in envs])), dtype=np.float64)
        for k, env in enumerate(envs):
            env.step({a: actions[k, i] for i, a in enumerate(AGENTS)})
        record(t + 1)
    final_error = np.stack([e.sim.target_pos[e.sim.t] - e.sim.ee_pos for e in envs])
    target_q = np.stack([e.sim.episode.target_q[0] for e in envs])
    return Traces(clearance, errors, q, final_error, self_d, target_q)


def batched_traces(controller, config, episodes: int, seed: int, batch_size: int = 10_000) -> Traces:
    """:func:`clearance_traces` of the same seeded episodes played on the batched env (float64), ``batch_size`` at a
    time: the same traces to float rounding, fast enough for 100,000 episodes (``--batched``)."""
    parts = []
    for start in range(0, episodes, batch_size):
        seeds = range(seed + start, seed + min(start + batch_size, episodes))
        played = referee_episodes_at(config, seeds)
        env = BatchedDualArmEnv(config, len(seeds), dtype=torch.float64)
        env.reset_to(played)
        target = env.target_pos[torch.arange(env.num_envs), 0]
        clearance, errors, self_d, q = ([env.clearance.numpy().copy()], [(target - env.ee_pos).norm(dim=-1).numpy()],
                                        [env.self_distance.numpy().copy()], [env.q.numpy().copy()])
        for _, info, q_t, ee_t, target_t in play(controller, env):
            clearance.append(info["clearance"].numpy().copy())
            errors.append(info["pos_error"].numpy().copy())
            self_d.append(info["self_distance"].numpy().copy())
            q.append(q_t.numpy().copy())
            final_error = (target_t - ee_t).numpy()  # the last step's is the episode's
        parts.append(Traces(np.stack(clearance, 1), np.stack(errors, 1), np.stack(q, 1), final_error,
                            np.stack(self_d, 1), np.stack([e.target_q[0] for e in played])))
    return Traces(*(np.concatenate(field) for field in zip(*parts)))


def report(clearance: np.ndarray, errors: np.ndarray, threshold: float, seed: int) -> str:
    """The per-episode lines and the summary as text."""
    below = clearance < threshold
    hit = np.flatnonzero(below.any(1))
    lines = [f"{'seed':>6} {'first':>5} {'last':>5} {'steps':>5} {'start mm':>9} {'min mm':>8} {'end mm':>8} "
             f"{'final error mm (arm_0, arm_1)':>30}"]
    for k in hit:
        steps = np.flatnonzero(below[k])
        c = clearance[k] * 1000
        lines.append(f"{seed + k:>6} {steps[0]:>5} {steps[-1]:>5} {len(steps):>5} {c[0]:>9.1f} {c.min():>8.1f} "
                     f"{c[-1]:>8.1f} {errors[k, 0] * 1000:>14.1f} {errors[k, 1] * 1000:>15.1f}")
    early = int((below[hit, :6].any(1)).sum()) if len(hit) else 0
    lines.append(f"{len(hit)} of {len(clearance)} episodes collided; {early} of them within the first 5 steps")
    if len(hit):
        lines.append(f"median start clearance: {np.median(clearance[hit, 0]) * 1000:.1f} mm (colliding), "
                     f"{np.median(clearance[:, 0]) * 1000:.1f} mm (all)")
    return "\n".join(lines)


SELF_NEAR = 0.01
"""An arm whose self distance comes within this (m) of D counts as near a self contact in the self summary."""


def limits_named(q: np.ndarray) -> str:
    """The joints of one arm within ``LIMIT_MARGIN`` of a limit, 1-based with the side: ``"4+,6-"``; ``"-"`` for
    none (q: (7,) rad)."""
    side = at_limit(q)
    return ",".join(f"{j + 1}{'+' if side[j] > 0 else '-'}" for j in np.flatnonzero(side)) or "-"


def self_report(traces: Traces, threshold: float, seed: int, target_self: np.ndarray | None = None) -> str:
    """The self contacts (an arm's upper arm and hand closer than D) as text: one line per arm and episode with such
    a step (its steps, its self distance at the start, minimum and end, at the target configuration, the arm's final
    error, the elbow angle and the joints at a limit at the first such step), then a summary.

    Args:
        traces: The episodes (:func:`clearance_traces`).
        threshold: D (m).
        seed: The first episode's seed.
        target_self: Each arm's self distance at its target configuration (m), none where unknown. Shape: (E, 2).
    """
    s = traces.self_distance
    below = s < threshold
    episode, arm = np.nonzero(below.any(1))
    lines = [f"{'seed':>6} {'arm':>4} {'first':>5} {'last':>5} {'steps':>5} {'start mm':>9} {'min mm':>8} "
             f"{'end mm':>8} {'target mm':>9} {'error mm':>9} {'elbow °':>8} {'limits':>8}"]
    for k, a in zip(episode, arm):
        steps = np.flatnonzero(below[k, :, a])
        d, q = s[k, :, a] * 1000, traces.q[k, steps[0], a]
        target = "-" if target_self is None else f"{target_self[k, a] * 1000:.1f}"
        lines.append(f"{seed + k:>6} {a:>4} {steps[0]:>5} {steps[-1]:>5} {len(steps):>5} {d[0]:>9.1f} {d.min():>8.1f} "
                     f"{d[-1]:>8.1f} {target:>9} {traces.errors[k, -1, a] * 1000:>9.1f} {np.rad2deg(q[3]):>8.1f} "
                     f"{limits_named(q):>8}")
    early = int(below[episode, :6, arm].any(1).sum()) if len(episode) else 0
    lines.append(f"{len(episode)} self contacts in {len(s)} episodes (arm_0 {int((arm == 0).sum())}, arm_1 "
                 f"{int((arm == 1).sum())}); {early} of them within the first 5 steps")
    near = (s.min(1) < threshold + SELF_NEAR).sum(0)
    lines.append(f"arms whose self distance came within {SELF_NEAR * 1000:g} mm of D: arm_0 {near[0]}, arm_1 {near[1]} "
                 f"of {len(s)}; median self distance at the start {np.median(s[:, 0]) * 1000:.1f} mm (all arms)")
    if target_self is not None:
        lines.append(f"targets whose configuration is within {SELF_NEAR * 1000:g} mm of D (self): arm_0 "
                     f"{int((target_self[:, 0] < threshold + SELF_NEAR).sum())}, arm_1 "
                     f"{int((target_self[:, 1] < threshold + SELF_NEAR).sum())}; median "
                     f"{np.median(target_self) * 1000:.1f} mm (all)")
    return "\n".join(lines)


def target_self_distance(config, target_q: np.ndarray) -> np.ndarray:
    """Each arm's self distance (m) at the configurations ``target_q`` (rad; (E, 2, 7)) -> (E, 2)."""
    geometry = BatchedDualArmEnv(config, 1, dtype=torch.float64).geometry
    return geometry(torch.as_tensor(target_q, dtype=torch.float64))[2].numpy()


def at_limit(q: np.ndarray) -> np.ndarray:
    """Joints within ``LIMIT_MARGIN`` of a limit: -1 (lower), +1 (upper) or 0. Shapes: (..., 7) -> (..., 7)."""
    return np.where(q - JOINT_LOWER < LIMIT_MARGIN, -1, np.where(JOINT_UPPER - q < LIMIT_MARGIN, 1, 0))


def descent(q: np.ndarray, error: np.ndarray, base_poses: np.ndarray) -> np.ndarray:
    """The joint motion that reduces the position error fastest, ``J_pᵀ e``.

    Args:
        q: Joint angles (rad). Shape: (E, 7).
        error: Target minus hand (world, m). Shape: (E, 3).
        base_poses: Each arm's base pose in the world. Shape: (E, 4, 4).

    Returns:
        Shape: (E, 7).
    """
    frames = forward_kinematics(torch.as_tensor(q), torch.as_tensor(base_poses))
    return np.einsum("eij,ei->ej", position_jacobian(frames).numpy(), error)


def limit_in_the_way(q: np.ndarray, error: np.ndarray, base_poses: np.ndarray) -> np.ndarray:
    """Whether an arm has a joint at a limit that :func:`descent` pushes past (arguments as there). Shape: (E,)."""
    return ((at_limit(q) * descent(q, error, base_poses)) > 0).any(-1)


def causes(clearance: np.ndarray, final_q: np.ndarray, lagging: np.ndarray, threshold: float,
           final_error: np.ndarray, base_poses: np.ndarray) -> list[str]:
    """Each episode's likely failure cause: ``blocked``, ``limit`` or ``""`` (module docstring). Shapes: clearance
    (E, T + 1) m, final_q (E, 2, 7) rad, lagging (E,) the lagging arm's index, final_error (E, 2, 3) m (world),
    base_poses (2, 4, 4)."""
    late = clearance[:, round(LATE_SHARE * (clearance.shape[1] - 1)):]
    blocked = np.median(late, axis=1) < threshold + BLOCKED_MARGIN
    rows = np.arange(len(final_q))
    in_the_way = limit_in_the_way(final_q[rows, lagging], final_error[rows, lagging], base_poses[lagging])
    return ["blocked" if b else "limit" if lim else "" for b, lim in zip(blocked, in_the_way)]


def limit_base_rate(final_q: np.ndarray, final_error: np.ndarray, base_poses: np.ndarray,
                    success_threshold: float) -> str:
    """How often the arms that reached their target end with a joint at a limit, and with one in the way."""
    ok = np.linalg.norm(final_error, axis=-1) <= success_threshold  # (E, 2)
    episode, arm = np.nonzero(ok)
    resting = int((at_limit(final_q[episode, arm]) != 0).any(-1).sum())
    in_the_way = int(limit_in_the_way(final_q[episode, arm], final_error[episode, arm], base_poses[arm]).sum())
    return (f"of the {len(arm)} arms within {success_threshold * 1000:g} mm of their target at the end, {resting} end "
            f"with a joint at a limit and {in_the_way} with a limit in the way")


def late_clearance(clearance: np.ndarray, failed: np.ndarray, threshold: float, band: float | None) -> str:
    """Where the failed and the other episodes rest: the median inter-arm clearance over their last 30 % (its
    p10 / median / p90 over the episodes) and how many rest within ``band`` (m) above D: the clearance hinge's
    margin, below which the shared ``clearance_hinge`` reward term pushes the arms apart (none: not in the reward).
    Shapes: clearance (E, T + 1) m, failed (E,) bool."""
    rest = np.median(clearance[:, round(LATE_SHARE * (clearance.shape[1] - 1)):], axis=1)
    parts = []
    for name, group in (("failed", rest[failed]), ("succeeded", rest[~failed])):
        if not len(group):
            continue
        p10, p50, p90 = np.percentile(group, [10, 50, 90]) * 1000
        within = "" if band is None else f", {int((group < threshold + band).sum())} within the hinge band"
        parts.append(f"{name} {p10:.0f} / {p50:.0f} / {p90:.0f} mm ({len(group)} episodes{within})")
    head = "clearance over the last 30 % (median per episode; p10 / median / p90): "
    tail = "" if band is None else f"; hinge band: below D + {band * 1000:g} mm = {(threshold + band) * 1000:g} mm"
    return head + "; ".join(parts) + tail


def failure_sides(errors: np.ndarray, failed: np.ndarray, past: np.ndarray) -> str:
    """Per arm: in how many failed episodes it lags with its target past the mid-plane (on the other arm's side),
    against the share of all episodes whose target for that arm lies there. Shapes: errors (E, T + 1, 2) m, failed
    (E,) bool, past (E, 2) m (:func:`marl_arms.evaluation.layout_stats.episode_targets`)."""
    lagging = errors[:, -1].argmax(1)
    parts = []
    for arm in range(2):
        mine = failed & (lagging == arm)
        parts.append(f"arm_{arm} {int((past[mine, arm] > 0).sum())} of its {int(mine.sum())} failures "
                     f"(all episodes: {100 * (past[:, arm] > 0).mean():.1f} %)")
    return "lagging arm's target past the mid-plane, on the other arm's side: " + "; ".join(parts)


def failure_by_target_clearance(failed: np.ndarray, target_clearance: np.ndarray, threshold: float) -> str:
    """Failed episodes and episodes per bin of :data:`TARGET_CLEARANCE_BINS_MM` of the target clearance. Shapes:
    failed (E,) bool, target_clearance (E,) m."""
    above = (target_clearance - threshold) * 1000
    edges = (*TARGET_CLEARANCE_BINS_MM, np.inf)
    parts = []
    for lo, hi in zip(edges, edges[1:]):
        inside = (above >= lo) & (above < hi)
        name = f"{lo:g}-{hi:g}" if np.isfinite(hi) else f">= {lo:g}"
        rate = f" ({100 * failed[inside].mean():.0f} %)" if inside.any() else ""
        parts.append(f"{name} mm: {int(failed[inside].sum())} of {int(inside.sum())}{rate}")
    return "failed episodes by target clearance (both arms at their targets; above D): " + ", ".join(parts)


def failed_episodes(errors: np.ndarray, collided: np.ndarray, success_threshold: float) -> np.ndarray:
    """The crossing task's failure, per episode: an arm ends more than ``success_threshold`` (m) off, or a step was
    below D. Shapes: errors (E, T + 1, 2) m, collided (E,) -> (E,) bool."""
    return (errors[:, -1] > success_threshold).any(1) | collided


def failure_report(errors: np.ndarray, collided: np.ndarray, success_threshold: float, seed: int,
                   cause: list[str] | None = None) -> str:
    """``--failures``: the failed episodes' lines and the summary as text (errors (E, T + 1, 2) m, collided (E,),
    ``cause`` per episode from :func:`causes`, or none)."""
    steps = errors.shape[1] - 1
    final = errors[:, -1]
    failed = np.flatnonzero(failed_episodes(errors, collided, success_threshold))
    at = [round(share * steps) for share in CHECKPOINTS]
    late = round(LATE_SHARE * steps)
    lines = [f"{'seed':>6} {'arm':>4} " + " ".join(f"{f'@{round(100 * c)}%':>8}" for c in CHECKPOINTS)
             + f" {'other':>7} {'collided':>8} {'cause':>7}  (errors in mm)"]
    stalled = other_there = 0
    for k in failed:
        arm = int(final[k].argmax())
        trace = errors[k, :, arm] * 1000
        stall = trace[-1] > (1.0 - STALL_SHARE) * trace[late] and final[k, arm] > success_threshold
        stalled += int(stall)
        other_there += int(final[k, 1 - arm] <= success_threshold)
        lines.append(f"{seed + k:>6} {arm:>4} " + " ".join(f"{trace[t]:>8.1f}" for t in at)
                     + f" {final[k, 1 - arm] * 1000:>7.1f} {'yes' if collided[k] else 'no':>8}"
                     + f" {cause[k] if cause else '':>7}" + ("  stalled" if stall else ""))
    lines.append(f"{len(failed)} of {len(errors)} episodes failed; in {other_there} of them the other arm ended within "
                 f"{success_threshold * 1000:g} mm; {stalled} lagging arms stalled over the last 30 % of the episode")
    if cause:
        named = [cause[k] for k in failed]
        lines.append(f"causes: {named.count('blocked')} blocked by the other arm, {named.count('limit')} at a joint "
                     f"limit, {named.count('')} neither")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", help="run folder, checkpoint, ONNX file or fk_supervised model")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--safety-filter", action="store_true", help="behind the safety filter (marl_arms.safety.filter)")
    p.add_argument("--failures", action="store_true", help="every failed episode (an arm > 10 mm off or a collision)")
    p.add_argument("--batched", action="store_true",
                   help="play the same episodes on the batched env (float64): the same report, fast enough for "
                        "--episodes 100000")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    loaded = load_controller(args.run)
    controller = loaded.controller
    if args.safety_filter:
        controller = FilteredController(controller, loaded.env_config)
    config = loaded.env_config
    traces = (batched_traces if args.batched else clearance_traces)(controller, config, args.episodes, args.seed)
    clearance, errors, final_q, final_error = traces.clearance, traces.errors, traces.final_q, traces.final_error
    if args.failures:
        collided = (clearance < config.collision_threshold).any(1)
        base_poses = config.resolved_base_poses()
        cause = causes(clearance, final_q, errors[:, -1].argmax(1), config.collision_threshold, final_error,
                       base_poses)
        print(failure_report(errors, collided, config.success_threshold, args.seed, cause))
        print(limit_base_rate(final_q, final_error, base_poses, config.success_threshold))
        failed = failed_episodes(errors, collided, config.success_threshold)
        if config.task in STATIC_TASKS:
            past, target_clearance = episode_targets(config, args.episodes, args.seed)
            print(failure_by_target_clearance(failed, target_clearance, config.collision_threshold))
            if config.task == "reach":
                print(failure_sides(errors, failed, past))
        hinge = config.rewards.get("clearance_hinge", {})
        band = hinge.get("margin") if hinge.get("weight") else None
        print(late_clearance(clearance, failed, config.collision_threshold, band))
    else:
        print(report(clearance, errors[:, -1], config.collision_threshold, args.seed))
        target_self = target_self_distance(config, traces.target_q) if config.task in STATIC_TASKS else None
        print("\nself contacts (upper arm and hand of one arm closer than D):")
        print(self_report(traces, config.collision_threshold, args.seed, target_self))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
