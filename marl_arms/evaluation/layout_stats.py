"""Measured overlap of the two work areas: how often naive joint-space motion collides, and where each arm's
targets lie.

:func:`naive_motion_collision_share`: for each episode of the ``reach`` task (or of ``cross``, whose arms must pass
each other), each arm moves straight in joint space from its start configuration to the configuration that generated
its target; the episode counts when any of ``num_points`` evenly spaced configurations on the way has a clearance
below D.

:func:`target_sides`: per arm, how often its target lies in front of the shoulders and past the mid-plane, on the
other arm's side. Both arms have the same joint ranges, but the left arm is the right one turned about the vertical
(a proper rotation, :mod:`marl_arms.robot.layout`), not its mirror image, so in the default layout the two arms' targets
are not distributed alike: the right arm's lie in front and across the body more often.
"""

from __future__ import annotations

import numpy as np

from marl_arms.config import STATIC_TASKS, EnvConfig
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.envs.simulator import DualArmSim
from marl_arms.envs.tasks import mid_plane, past_mid_plane


def naive_motion_collision_share(config: EnvConfig | None = None, episodes: int = 1000, num_points: int = 25,
                                 seed: int = 0, task: str = "reach") -> float:
    """Share of episodes of ``task`` (``reach`` or ``cross``) whose straight joint-space motion start -> target
    passes through a collision."""
    if task not in STATIC_TASKS:
        raise ValueError(f"task must be one of {list(STATIC_TASKS)} (a static target), got {task!r}")
    config = EnvConfig.from_dict({**(config or EnvConfig()).to_dict(), "task": task})
    sim = DualArmSim(config)
    rng = np.random.default_rng(seed)
    d = config.collision_threshold
    hits = 0
    for _ in range(episodes):
        episode = sim.sample_episode(rng)
        q0, q1 = episode.q0, episode.target_q[0]
        for alpha in np.linspace(0.0, 1.0, num_points):
            clearance, _, _ = sim.geometry(q0 + alpha * (q1 - q0))
            if clearance < d:
                hits += 1
                break
    return hits / episodes


def straight_motion_contact_shares(config: EnvConfig, episodes: int = 1000, seed: int = 0) -> dict[str, float]:
    """How often the straight joint-space motion from start to target, executed at the joint speed limit through the
    env's own steps (the ParallelEnv, coal), touches the other arm, an obstacle, or either, in the seeded episodes
    ``seed .. seed + episodes - 1`` of ``config`` (a static task; with or without obstacles, moving ones where the
    env puts them at each step).

    Both arms follow one composite straight line: at step t both are at ``q0 + α_t (q* - q0)`` with
    ``α_t = min(1, t s / L)``, ``s = max_joint_speed · dt`` and ``L`` the largest joint distance of the two arms, so the
    joint that has farthest to go moves at full speed.

    Returns:
        ``inter_arm``, ``obstacle`` and ``any`` (shares of episodes with such a contact at some step).
    """
    if config.task not in STATIC_TASKS:
        raise ValueError(f"task must be one of {list(STATIC_TASKS)} (a static target), got {config.task!r}")
    env = DualArmParallelEnv(config)
    step = config.max_joint_speed * config.dt
    hits = {"inter_arm": 0, "obstacle": 0, "any": 0}
    for k in range(episodes):
        env.reset(seed=seed + k)
        q0, q1 = env.sim.q.copy(), env.sim.episode.target_q[0]
        length = max(float(np.abs(q1 - q0).max()), 1e-12)
        inter_arm = obstacle = False
        for t in range(1, config.max_steps + 1):
            before, after = (q0 + min(1.0, u * step / length) * (q1 - q0) for u in (t - 1, t))
            infos = env.step({a: (after[i] - before[i]) / step for i, a in enumerate(env.possible_agents)})[4]
            inter_arm |= infos["arm_0"]["collision"]
            obstacle |= any(info.get("obstacle_collision", False) for info in infos.values())
        hits["inter_arm"] += inter_arm
        hits["obstacle"] += obstacle
        hits["any"] += inter_arm or obstacle
    return {key: value / episodes for key, value in hits.items()}


def target_sides(config: EnvConfig | None = None, episodes: int = 2000, seed: int = 0) -> dict[str, dict[str, float]]:
    """Where each arm's targets lie, over ``episodes`` episodes of ``config``'s static task (collision-free pairs,
    as the env draws them).

    Returns:
        Per agent (``arm_0``, ``arm_1``): ``front`` (share of targets in front of the line through the two
        shoulders, world ``+x``), ``past_mid_plane`` (share past the mid-plane, on the other arm's side) and
        ``past_mid_plane_mean_m`` (mean signed distance past it, m; negative: on the own side).
    """
    config = config or EnvConfig()
    if config.task not in STATIC_TASKS:
        raise ValueError(f"task must be one of {list(STATIC_TASKS)} (a static target), got {config.task!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    sim = DualArmSim(config)
    rng = np.random.default_rng(seed)
    targets = np.empty((episodes, 2, 3))
    for k in range(episodes):
        sim.reset(sim.sample_episode(rng))
        targets[k] = sim.target_pos[0]
    past = past_mid_plane(targets, *mid_plane(sim.base_poses))
    front = targets[..., 0] > sim.base_poses[:, 0, 3]
    return {f"arm_{i}": {"front": float(front[:, i].mean()), "past_mid_plane": float((past[:, i] > 0).mean()),
                         "past_mid_plane_mean_m": float(past[:, i].mean())} for i in range(2)}


def episode_targets(config: EnvConfig, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Where the targets of the seeded ParallelEnv episodes ``seed .. seed + episodes - 1`` (those of ``marl-arms
    eval``; static tasks) lie.

    Returns:
        How far each arm's target lies past the mid-plane (m; negative: on the own side), shape (episodes, 2), and
        the target clearance: the inter-arm clearance with both arms at their target configurations (m; >= D, the
        tightest end an episode asks for), shape (episodes,).
    """
    if config.task not in STATIC_TASKS:
        raise ValueError(f"task must be one of {list(STATIC_TASKS)} (a static target), got {config.task!r}")
    env = DualArmParallelEnv(config)
    plane = mid_plane(env.sim.base_poses)
    past, clearance = np.empty((episodes, 2)), np.empty(episodes)
    for k in range(episodes):
        env.reset(seed=seed + k)
        past[k] = past_mid_plane(env.sim.target_pos[0], *plane)
        clearance[k] = env.sim.geometry(env.sim.episode.target_q[0])[0]
    return past, clearance
