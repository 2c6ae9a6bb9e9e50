"""A real client: TorchRL's ``PettingZooWrapper`` builds its specs from the env and rolls it out."""

from __future__ import annotations

import pytest
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

from marl_arms import parallel_env


@pytest.mark.parametrize("overrides", [{}, {"target": "pose", "task": "track", "action_mode": "task"}])
def test_torchrl_wrapper_checks_specs_and_rolls_out(overrides: dict) -> None:
    env = PettingZooWrapper(env=parallel_env(max_steps=20, **overrides), return_state=True, use_mask=False)
    check_env_specs(env)
    rollout = env.rollout(25, break_when_any_done=False)  # past one episode: the wrapper resets after truncation
    obs_dim = 44 if overrides else 38
    assert rollout["arm", "observation"].shape == (25, 2, obs_dim)  # TorchRL groups arm_0 and arm_1 as "arm"
    assert rollout["next", "arm", "info", "reward/collision"].shape == (25, 2)
    assert rollout["next", "truncated"][19].all() and not rollout["next", "truncated"][18].any()
