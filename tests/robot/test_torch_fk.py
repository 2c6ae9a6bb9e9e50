"""The batched torch FK of :mod:`marl_arms.robot.torch_fk` equals the reference FK."""

from __future__ import annotations

import numpy as np
import torch

from marl_arms.config import EnvConfig
from marl_arms.control.ik import geometric_jacobian
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics
from marl_arms.robot.torch_fk import TorchDualArmFK


def test_torch_fk_equals_forward_kinematics() -> None:
    base_poses = EnvConfig().resolved_base_poses()
    fk = TorchDualArmFK(base_poses, torch.float64, torch.device("cpu"))
    q = torch.as_tensor(JOINT_LOWER + np.random.default_rng(0).random((500, 2, 7)) * (JOINT_UPPER - JOINT_LOWER))
    frames = forward_kinematics(q, torch.as_tensor(base_poses))
    origins = fk.origins(q)
    for k, o in enumerate(origins):
        torch.testing.assert_close(o.permute(2, 1, 0), frames[:, :, k, :3, 3], atol=1e-12, rtol=0)
    torch.testing.assert_close(fk.hand_rotation(q), frames[:, :, -1, :3, :3], atol=1e-12, rtol=0)
    torch.testing.assert_close(fk.jacobian(q), geometric_jacobian(frames), atol=1e-12, rtol=0)


def test_joint_first_origins_are_the_batch_first_ones() -> None:
    fk = TorchDualArmFK(EnvConfig().resolved_base_poses(), torch.float64, torch.device("cpu"))
    q = torch.as_tensor(JOINT_LOWER + np.random.default_rng(1).random((20, 2, 7)) * (JOINT_UPPER - JOINT_LOWER))
    for a, b in zip(fk.origins(q), fk.origins_joint_first(q.permute(2, 1, 0))):
        assert torch.equal(a, b)
