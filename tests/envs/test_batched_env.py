"""The batched torch env is the ParallelEnv: equal transitions, same reset distribution, both collision backends."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig, default_rewards
from marl_arms.envs.batched_env import BatchedDualArmEnv
from marl_arms.envs.layout_spec import OBS_DIM, SEPARATION_SLOT, STATE_DIM
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.envs.tasks import is_collision_free, mid_plane, past_mid_plane
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER

MAX_STEPS, NUM_ENVS, EPISODES = 20, 3, 2
SEPARATION = {"obs": np.arange(SEPARATION_SLOT, SEPARATION_SLOT + 3), "state": np.arange(STATE_DIM - 3, STATE_DIM)}
"""The separation-direction slots of the observation and of the state."""


def _reference(env: DualArmParallelEnv, episode, actions: np.ndarray) -> dict[str, np.ndarray]:
    """One ParallelEnv episode: observations (T+1, 2, 37), rewards (T, 2), clearance (T,), done flags (T,)."""
    agents = env.possible_agents
    obs, _ = env.reset(options={"episode": episode})
    out = {"obs": [np.stack([obs[a] for a in agents])], "reward": [], "clearance": [], "done": [], "state": [],
           "cost": [], "energy_j": [], "peak_torque_share": [], "obstacle_clearance": []}
    for a in actions:
        obs, rewards, terms, truncs, infos = env.step({agent: a[i] for i, agent in enumerate(agents)})
        out["obs"].append(np.stack([obs[agent] for agent in agents]))
        out["state"].append(env.state())
        out["reward"].append([rewards[agent] for agent in agents])
        out["clearance"].append(infos["arm_0"]["clearance"])
        out["cost"].append(infos["arm_0"]["cost"])
        out["done"].append(truncs["arm_0"] or terms["arm_0"])
        for key in ("energy_j", "peak_torque_share", "obstacle_clearance"):
            out[key].append([infos[agent].get(key, 0.0) for agent in agents])
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-9), (torch.float32, 1e-4)])
@pytest.mark.parametrize("task", ["reach", "cross", "track"])
@pytest.mark.parametrize("action_mode", ["delta", "absolute", "task"])
def test_equal_to_parallel_env(task: str, action_mode: str, dtype: torch.dtype, tol: float) -> None:
    _check_equal(task, action_mode, dtype, tol, "torch")


@pytest.mark.parametrize("task", ["reach", "cross", "track"])
def test_equal_to_parallel_env_with_coal_backend(task: str) -> None:
    _check_equal(task, "delta", torch.float64, 1e-9, "coal")


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-9), (torch.float32, 1e-4)])
@pytest.mark.parametrize("task", ["reach", "cross", "track"])
@pytest.mark.parametrize("action_mode", ["delta", "task"])
def test_equal_to_parallel_env_with_pose_targets(task: str, action_mode: str, dtype: torch.dtype, tol: float) -> None:
    _check_equal(task, action_mode, dtype, tol, "torch", target="pose")


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-9), (torch.float32, 1e-4)])
@pytest.mark.parametrize("task, target, action_mode",
                         [("reach", "position", "delta"), ("cross", "position", "absolute"), ("track", "pose", "task")])
def test_equal_to_parallel_env_with_joint_motion(task: str, target: str, action_mode: str, dtype: torch.dtype,
                                                  tol: float) -> None:
    _check_equal(task, action_mode, dtype, tol, "torch", target=target, observe_joint_motion=True)


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-9), (torch.float32, 1e-4)])
@pytest.mark.parametrize("task", ["reach", "track"])
def test_equal_to_parallel_env_with_the_joint_limit_term(task: str, dtype: torch.dtype, tol: float) -> None:
    rewards = {**default_rewards(), "joint_pos_limits": {"weight": -1.0, "margin": 0.2}}
    _check_equal(task, "delta", dtype, tol, "torch", rewards=rewards)


OBSTACLES = {"static_kinds": ["sphere", "sphere", "capsule"], "moving_kinds": ["sphere", "capsule"],
             "moving_motions": ["pass", "periodic"]}
"""Static and moving obstacles of both kinds."""


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-9), (torch.float32, 1e-4)])
@pytest.mark.parametrize("task, action_mode", [("reach", "delta"), ("cross", "task")])
def test_equal_to_parallel_env_with_obstacles(task: str, action_mode: str, dtype: torch.dtype, tol: float) -> None:
    _check_equal(task, action_mode, dtype, tol, "torch", obstacles=OBSTACLES)


TORQUE_REWARDS = {**default_rewards(), "mechanical_energy": {"weight": -0.1}, "effort": {"weight": -0.001},
                  "in_motion": {"weight": -0.01, "rest_speed": 0.01}}
"""The default terms and the three dynamics terms, weighted so that each moves the reward."""


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-9), (torch.float32, 1e-4)])
@pytest.mark.parametrize("task", ["reach", "track"])
def test_equal_to_parallel_env_with_the_torque_terms_and_infos(task: str, dtype: torch.dtype, tol: float) -> None:
    _check_equal(task, "delta", dtype, tol, "torch", rewards=TORQUE_REWARDS, dynamics_infos=True)


@pytest.mark.parametrize("task, action_mode, dtype, tol", [
    ("reach", "delta", torch.float64, 1e-9), ("reach", "absolute", torch.float32, 1e-4),
    pytest.param("cross", "task", torch.float64, 1e-9, marks=pytest.mark.slow),
    pytest.param("cross", "task", torch.float32, 1e-4, marks=pytest.mark.slow),
    pytest.param("reach", "delta", torch.float32, 1e-4, marks=pytest.mark.slow),
    pytest.param("reach", "absolute", torch.float64, 1e-9, marks=pytest.mark.slow)])
def test_equal_to_parallel_env_with_torque_dynamics(task: str, action_mode: str, dtype: torch.dtype, tol: float
                                                    ) -> None:
    """``dynamics: torque``: Pinocchio's ABA in the ParallelEnv, the torch twin in the batched env, step by step."""
    _check_equal(task, action_mode, dtype, tol, "torch", dynamics="torque", observe_joint_motion=True,
                 dynamics_infos=True)


@pytest.mark.slow
def test_compiled_step_with_the_joint_limit_term_equals_eager() -> None:
    """``compile_env`` (the training default) traces the reward terms too, and rsl-rl steps the env under inference
    mode: a term that turned a numpy array into a tensor there failed dynamo's guards on its first step."""
    config = EnvConfig(rewards={**default_rewards(), "joint_pos_limits": {"weight": -1.0, "margin": 0.3}})
    eager, compiled = (BatchedDualArmEnv(config, 16, seed=2, compile=c) for c in (False, True))
    actions = torch.rand(4, 16, 2, 7, generator=torch.Generator().manual_seed(0)) * 2.6 - 1.3
    for a in actions:
        with torch.inference_mode():
            ours, theirs = compiled.step(a), eager.step(a)
        torch.testing.assert_close(ours.reward, theirs.reward, atol=1e-5, rtol=0)
        torch.testing.assert_close(ours.info["reward_terms"]["joint_pos_limits"],
                                   theirs.info["reward_terms"]["joint_pos_limits"], atol=1e-6, rtol=0)
    assert float(theirs.info["reward_terms"]["joint_pos_limits"].abs().sum()) > 0  # the term was exercised


def _check_equal(task: str, action_mode: str, dtype: torch.dtype, tol: float, backend: str,
                 target: str = "position", rewards: dict | None = None, **options) -> None:
    """Whole consecutive episodes from the same Episodes and actions: every step's outputs agree to ``tol``."""
    config = EnvConfig(task=task, action_mode=action_mode, max_steps=MAX_STEPS, target=target,
                       **({} if rewards is None else {"rewards": rewards}), **options)
    reference_env = DualArmParallelEnv(config)
    rng = np.random.default_rng(7)
    env = BatchedDualArmEnv(config, NUM_ENVS, dtype=dtype, seed=3, collision_backend=backend)
    for _ in range(EPISODES):  # consecutive whole episodes, each started from the same Episode on both sides
        episodes = [reference_env.sim.sample_episode(rng) for _ in range(NUM_ENVS)]
        actions = rng.uniform(-1.3, 1.3, (MAX_STEPS, NUM_ENVS, 2, 7)).astype(np.float32)
        ref = [_reference(reference_env, e, actions[:, k]) for k, e in enumerate(episodes)]
        env.reset_to(episodes)
        def close(ours: torch.Tensor, key: str, k: int, ref=ref) -> None:
            ours, theirs = ours.double().cpu().numpy(), np.stack([r[key][k] for r in ref])
            if key in SEPARATION and dtype == torch.float32:  # the direction of a short gap vector: float32
                # rounding of the link points is magnified (seen 1.8e-4 at a 1e-4 tolerance on the cross task)
                s = SEPARATION[key]
                np.testing.assert_allclose(ours[..., s], theirs[..., s], atol=10 * tol, rtol=0, err_msg=key)
                ours, theirs = np.delete(ours, s, -1), np.delete(theirs, s, -1)
            np.testing.assert_allclose(ours, theirs, atol=tol, rtol=0, err_msg=key)

        close(env.observations(), "obs", 0)
        for k in range(MAX_STEPS):
            step = env.step(torch.as_tensor(actions[k]))
            done = k == MAX_STEPS - 1
            close(step.info["final_observation"] if done else step.observations, "obs", k + 1)
            close(step.info["final_state"] if done else step.info["state"], "state", k)
            close(step.reward, "reward", k)
            close(step.info["clearance"], "clearance", k)
            close(step.info["cost"], "cost", k)
            if config.obstacles is not None:
                close(step.info["obstacle_clearance"], "obstacle_clearance", k)
            if config.dynamics_infos:
                close(step.info["energy_j"], "energy_j", k)
                close(step.info["peak_torque_share"], "peak_torque_share", k)
            assert step.truncated.tolist() == [r["done"][k] for r in ref]
            assert not step.terminated.any()
        assert (env.t == 0).all()  # auto-reset


@pytest.mark.parametrize("task", ["reach", "cross", "track"])
def test_reset_samples_collision_free_episodes(task: str) -> None:
    env = BatchedDualArmEnv(EnvConfig(task=task, max_steps=10), 64, dtype=torch.float64, seed=5)
    _, clearance, self_d = env.geometry(env.q)
    assert is_collision_free(clearance, self_d, env.config.collision_threshold).all()
    assert (env.q >= torch.as_tensor(JOINT_LOWER)).all() and (env.q <= torch.as_tensor(JOINT_UPPER)).all()
    again = BatchedDualArmEnv(EnvConfig(task=task, max_steps=10), 64, dtype=torch.float64, seed=5)
    torch.testing.assert_close(again.q, env.q)  # seeded
    torch.testing.assert_close(again.target_pos, env.target_pos)
    if task == "track":
        torch.testing.assert_close(env.target_pos[:, 0], env.ee_pos)  # the arms start on the trajectory
    if task == "cross":  # targets past the mid-plane, starts on the own side, both by the margin
        plane = mid_plane(torch.as_tensor(env.base_poses))
        assert (past_mid_plane(env.target_pos[:, 0], *plane) >= env.config.cross_margin - 1e-9).all()
        assert (past_mid_plane(env.ee_pos, *plane) <= -env.config.cross_margin + 1e-9).all()


def test_close_start_curriculum_draws_close_collision_free_starts() -> None:
    env = BatchedDualArmEnv(None, 256, dtype=torch.float64, seed=3, close_start_share=1.0, close_start_clearance=0.06)
    _, clearance, self_d = env.geometry(env.q)
    assert is_collision_free(clearance, self_d, env.config.collision_threshold).all()
    assert (clearance <= 0.06).all()
    plain = BatchedDualArmEnv(None, 256, dtype=torch.float64, seed=3)
    assert (plain.clearance > 0.06).float().mean() > 0.5  # rho0 mostly starts farther apart
    half = BatchedDualArmEnv(None, 2000, seed=3, close_start_share=0.5, close_start_clearance=0.06)
    share = float((half.clearance <= 0.06).float().mean())
    rho0_share = float((plain.clearance <= 0.06).float().mean())
    assert abs(share - (0.5 + 0.5 * rho0_share)) < 0.05


def test_close_start_clearance_is_not_checked_without_the_curriculum() -> None:
    BatchedDualArmEnv(EnvConfig(collision_threshold=0.12), 2, close_start_share=0.0, close_start_clearance=0.1)
    with pytest.raises(ValueError, match="close_start_clearance must be a number > collision_threshold=0.12"):
        BatchedDualArmEnv(EnvConfig(collision_threshold=0.12), 2, close_start_share=0.5, close_start_clearance=0.1)


def test_close_start_share_zero_keeps_rho0() -> None:
    off = BatchedDualArmEnv(None, 64, dtype=torch.float64, seed=4, close_start_share=0.0, close_start_clearance=0.3)
    plain = BatchedDualArmEnv(None, 64, dtype=torch.float64, seed=4)
    torch.testing.assert_close(off.q, plain.q)
    torch.testing.assert_close(off.target_pos, plain.target_pos)


@pytest.mark.parametrize("kwargs, message", [
    ({"close_start_share": 1.5}, r"close_start_share must be a number in \[0, 1\], got 1.5"),
    ({"close_start_share": 0.2, "close_start_clearance": 0.01}, "close_start_clearance must be a number > "
                                                               "collision_threshold=0.02 m, got 0.01"),
    ({"close_start_share": 0.2, "config": EnvConfig(task="track")}, "reach task only"),
])
def test_bad_close_start_arguments(kwargs, message: str) -> None:
    config = kwargs.pop("config", None)
    with pytest.raises(ValueError, match=message):
        BatchedDualArmEnv(config, 4, **kwargs)


def test_auto_reset_and_episode_length() -> None:
    env = BatchedDualArmEnv(EnvConfig(max_steps=5), 8, seed=0)
    env.t[:4] = 3  # rows at different points of their episodes
    actions = torch.zeros(8, 2, 7)
    truncated = [env.step(actions).truncated.clone() for _ in range(5)]
    assert truncated[1][:4].all() and not truncated[1][4:].any()
    assert truncated[4][4:].all() and not truncated[4][:4].any()
    obs = env.observations()
    assert obs.shape == (8, 2, OBS_DIM) and env.state().shape == (8, STATE_DIM)
    torch.testing.assert_close(obs[4:, :, 30], torch.ones(4, 2))  # fresh episodes: all of the episode left


@pytest.mark.parametrize("bad, message", [
    (torch.zeros(4, 2, 6), "shape"),
    (torch.zeros(4, 14), "shape"),
    (torch.zeros(4, 2, 7, dtype=torch.long), "float"),
    ([[0.0] * 7] * 2, "torch.Tensor"),
])
def test_bad_actions_raise_and_leave_state(bad, message: str) -> None:
    env = BatchedDualArmEnv(None, 4, seed=0)
    before = (env.q.clone(), env.t.clone(), env.clearance.clone())
    with pytest.raises(ValueError, match=message):
        env.step(bad)
    for old, new in zip(before, (env.q, env.t, env.clearance)):
        torch.testing.assert_close(old, new)


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_actions_name_the_env(value: float) -> None:
    env = BatchedDualArmEnv(None, 4, seed=0)
    q = env.q.clone()
    actions = torch.zeros(4, 2, 7)
    actions[2, 1, 3] = value
    with pytest.raises(ValueError, match=r"finite .*env 2, arm 1"):
        env.step(actions)
    torch.testing.assert_close(env.q, q)


def test_bad_constructor_arguments() -> None:
    with pytest.raises(ValueError, match="collision_backend"):
        BatchedDualArmEnv(None, 2, collision_backend="fcl")
    with pytest.raises(ValueError, match="num_envs"):
        BatchedDualArmEnv(None, 0)
    with pytest.raises(ValueError, match="dtype"):
        BatchedDualArmEnv(None, 2, dtype=torch.float16)


@pytest.mark.slow
def test_bench_script_reports_batched_figures() -> None:
    """Smoke test of ``python -m benchmarks.bench_env --json`` with a tiny budget (figures are not checked, keys
    are)."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    cmd = [sys.executable, "-m", "benchmarks.bench_env", "--quick", "--no-compile", "--seconds", "0.02",
           "--repeats", "1", "--episodes", "5", "--json"]
    out = subprocess.run(cmd, cwd=root, env={**os.environ, "PYTHONPATH": str(root)}, capture_output=True, text=True,
                         check=True, timeout=120)
    figures = json.loads(out.stdout.strip().splitlines()[-1])
    for key in ("parallel_env_steps_per_s", "batched_torch_4096_env_steps_per_s", "batched_coal_4096_env_steps_per_s",
                "collision_torch_vs_coal_speedup_4096", "rsl_rl_multi_agent_4096_env_steps_per_s",
                "rsl_rl_joint_4096_env_steps_per_s"):
        assert figures[key] > 0
    assert 0 <= figures["naive_motion_collision_share_cross"] <= 1 and "naive_motion_collision_share" in figures
    for arm in ("arm_0", "arm_1"):
        assert 0 <= figures[f"reach_target_past_mid_plane_share_{arm}"] <= 1
        assert 0 <= figures[f"reach_target_front_share_{arm}"] <= 1


def test_cross_task_couples_the_arms_more_than_reach() -> None:
    """Straight joint-space motion collides far more often when the arms must pass each other."""
    from marl_arms.evaluation.layout_stats import naive_motion_collision_share

    cross = naive_motion_collision_share(episodes=150, task="cross")
    reach = naive_motion_collision_share(episodes=150, task="reach")
    assert cross > 0.3 and cross > 2 * reach, (cross, reach)
    with pytest.raises(ValueError, match="track"):
        naive_motion_collision_share(episodes=1, task="track")


@pytest.mark.slow
def test_compiled_step_with_the_torque_terms_equals_eager() -> None:
    """The compiled step traces the torch dynamics twin (its constants are Python floats)."""
    config = EnvConfig(rewards=TORQUE_REWARDS, dynamics_infos=True)
    eager, compiled = (BatchedDualArmEnv(config, 16, seed=2, compile=c) for c in (False, True))
    actions = torch.rand(4, 16, 2, 7, generator=torch.Generator().manual_seed(0)) * 2.6 - 1.3
    for a in actions:
        with torch.inference_mode():
            ours, theirs = compiled.step(a), eager.step(a)
        torch.testing.assert_close(ours.reward, theirs.reward, atol=1e-5, rtol=0)
        torch.testing.assert_close(ours.info["energy_j"], theirs.info["energy_j"], atol=1e-5, rtol=1e-5)
    assert float(theirs.info["reward_terms"]["mechanical_energy"].abs().sum()) > 0
