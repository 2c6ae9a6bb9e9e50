"""The action semantics of :mod:`marl_arms.envs.batched_actions`: the joint update, its inverse and task actions."""

from __future__ import annotations

import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.task_space import TaskSpaceMap
from marl_arms.envs.batched_actions import ActionMap
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER
from marl_arms.robot.torch_fk import TorchDualArmFK


def _action_map(action_mode: str, num_envs: int = 32) -> ActionMap:
    config = EnvConfig(action_mode=action_mode)
    fk = TorchDualArmFK(config.resolved_base_poses(), torch.float64, torch.device("cpu"))
    return ActionMap(config, num_envs, fk, torch.float64, torch.device("cpu"))


def _mid_range_q(n: int) -> torch.Tensor:
    """Joint angles in the middle half of each range, joint first. Shape: (7, 2, n)."""
    lo, hi = torch.as_tensor(JOINT_LOWER), torch.as_tensor(JOINT_UPPER)
    u = torch.rand(n, 2, 7, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    return (lo + (0.25 + 0.5 * u) * (hi - lo)).permute(2, 1, 0)


@pytest.mark.parametrize("action_mode", ["delta", "absolute"])
def test_as_actions_inverts_the_joint_update_inside_the_limits(action_mode: str) -> None:
    m = _action_map(action_mode)
    q = _mid_range_q(32)
    actions = torch.rand(32, 2, 7, generator=torch.Generator().manual_seed(1), dtype=torch.float64) - 0.5
    q_next, clipped = m.next_q(q, actions)
    assert q_next.shape == (7, 2, 32) and (clipped == 0).all()
    torch.testing.assert_close(m.as_actions(q.permute(2, 1, 0), q_next.permute(2, 1, 0)), actions)


def test_the_joint_update_clips_to_the_limits_and_counts_the_clipped_joints() -> None:
    m, full = _action_map("delta", 1), lambda v: torch.full((1, 2, 7), v, dtype=torch.float64)  # noqa: E731
    q_next, clipped = m.next_q(m.hi.expand(7, 2, 1), full(1.0))  # every joint at its upper limit
    assert torch.equal(q_next, m.hi.expand(7, 2, 1)) and clipped.tolist() == [[7], [7]]
    q_next, clipped = m.next_q(_mid_range_q(1), full(3.0))  # the action is clipped, not the joints
    assert torch.equal(q_next, _mid_range_q(1) + m.scale) and clipped.tolist() == [[0], [0]]


def test_task_actions_are_the_simulators_task_space_map() -> None:
    m = _action_map("task")
    q = _mid_range_q(32).permute(2, 1, 0)
    actions = torch.rand(32, 2, 7, generator=torch.Generator().manual_seed(2), dtype=torch.float64) * 2 - 1
    expected = TaskSpaceMap(m.config, torch.as_tensor(m.config.resolved_base_poses())).joint_actions(q, actions)
    torch.testing.assert_close(m.task_deltas(q, actions), expected, atol=1e-9, rtol=0)


def test_check_names_what_is_allowed() -> None:
    m = _action_map("delta", 4)
    with pytest.raises(ValueError, match=r"shape \(4, 2, 7\)"):
        m.check(torch.zeros(4, 14))
    assert m.check(torch.zeros(4, 2, 7, dtype=torch.float32)).dtype == torch.float64
