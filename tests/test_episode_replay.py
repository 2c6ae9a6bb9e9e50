"""Failure replay (``marl_arms.episode_replay`` and the batched env's ``replay_share``)."""

import numpy as np
import pytest
import torch

from marl_arms.batched_env import BatchedDualArmEnv
from marl_arms.config import EnvConfig
from marl_arms.episode_replay import FailureReplay
from marl_arms.simulator import Episode


def _rows(x: torch.Tensor) -> list[tuple]:
    """The rows of ``x`` (first axis) as a sorted list: which episodes a batch holds, whatever their order."""
    return sorted(map(tuple, x.reshape(len(x), -1).tolist()))


def _run_episode(env: BatchedDualArmEnv, actions: torch.Tensor | None = None):
    zero = torch.zeros(env.num_envs, 2, 7, dtype=env.dtype) if actions is None else actions
    for _ in range(env.max_steps):
        step = env.step(zero)
    return step


def test_failed_episodes_are_played_again() -> None:
    """Standing still fails every episode (the arms start far from their targets): with ``replay_share=1`` the next
    episodes are the same starts and targets again, in some order; the buffer is then empty again."""
    env = BatchedDualArmEnv(EnvConfig(task="cross", max_steps=4), 16, dtype=torch.float64, seed=3, replay_share=1.0)
    q0, targets = env.q.clone(), env.target_pos.clone()
    step = _run_episode(env)
    assert (step.info["pos_error"] > 0.01).any(1).all()
    assert _rows(env.q) == _rows(q0) and _rows(env.target_pos) == _rows(targets)
    assert (env.replay.pushed, env.replay.replayed, len(env.replay), step.info["replay_buffer"]) == (16, 16, 0, 0)


def test_solved_episodes_are_not_replayed() -> None:
    """An episode that starts at its target and stands still succeeds: it does not enter the buffer, so the next
    episode is a fresh draw from ρ0."""
    env = BatchedDualArmEnv(EnvConfig(max_steps=3), 2, dtype=torch.float64, seed=1, replay_share=1.0)
    free = env.q[0].numpy().copy()  # a collision-free configuration of both arms
    episode = Episode(q0=free, target_q=np.repeat(free[None], env.max_steps + 1, 0))
    env.reset_to([episode, episode])
    _run_episode(env)
    assert env.replay.pushed == 0 and len(env.replay) == 0
    assert not torch.allclose(env.q[0], torch.as_tensor(free))


def test_replay_share_sets_the_largest_share_of_replays() -> None:
    """With half of the resets allowed from the buffer, about half of the episodes after a failed round are
    replays; the rest stay in the buffer."""
    env = BatchedDualArmEnv(EnvConfig(max_steps=2), 400, dtype=torch.float64, seed=2, replay_share=0.5)
    _run_episode(env)
    assert env.replay.pushed == 400
    assert 150 <= env.replay.replayed <= 250 and len(env.replay) == 400 - env.replay.replayed


def test_contacts_count_as_failures() -> None:
    """An episode whose arms end at their targets but touched on the way is stored: a contact is a failure."""
    env = BatchedDualArmEnv(EnvConfig(max_steps=2), 1, dtype=torch.float64, seed=1, replay_share=1.0)
    free = env.q[0].numpy().copy()
    env.reset_to([Episode(q0=free, target_q=np.repeat(free[None], env.max_steps + 1, 0))])
    env._touched[0] = True  # as if the first step had gone below D
    _run_episode(env)
    assert env.replay.pushed == 1


def test_zero_replay_share_keeps_rho0() -> None:
    off = BatchedDualArmEnv(None, 32, dtype=torch.float64, seed=4, replay_share=0.0)
    plain = BatchedDualArmEnv(None, 32, dtype=torch.float64, seed=4)
    assert off.replay is None and off._episode_q0 is None and off._touched is None  # no bookkeeping without replay
    for _ in range(2):
        _run_episode(off), _run_episode(plain)
        torch.testing.assert_close(off.q, plain.q)
        torch.testing.assert_close(off.target_pos, plain.target_pos)


def test_a_full_buffer_drops_the_oldest() -> None:
    buffer = FailureReplay(3, torch.float64, torch.device("cpu"))
    episodes = torch.arange(5, dtype=torch.float64)[:, None, None].expand(5, 2, 7)
    for k in range(5):
        buffer.push(episodes[k:k + 1], episodes[k:k + 1, None])
    q0, target_q = buffer.take(10, torch.Generator().manual_seed(0))
    assert sorted(q0[:, 0, 0].tolist()) == [2.0, 3.0, 4.0] and len(buffer) == 0
    torch.testing.assert_close(target_q[:, 0], q0)


@pytest.mark.parametrize("kwargs, message", [
    ({"replay_share": 1.5}, r"replay_share must be a number in \[0, 1\], got 1.5"),
    ({"replay_share": True}, r"replay_share must be a number in \[0, 1\], got True"),
    ({"replay_share": 0.5, "replay_capacity": 0}, "replay_capacity must be an integer >= 1, got 0"),
    ({"replay_share": 0.5, "replay_capacity": 2.5}, "replay_capacity must be an integer >= 1, got 2.5"),
    ({"replay_share": 0.5, "config": EnvConfig(task="track")}, "replay_share replays static episodes"),
])
def test_bad_replay_arguments(kwargs, message: str) -> None:
    config = kwargs.pop("config", None)
    with pytest.raises(ValueError, match=message):
        BatchedDualArmEnv(config, 4, **kwargs)
