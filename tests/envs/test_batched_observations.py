"""The torch state and observations of :mod:`marl_arms.envs.batched_observations` are the simulator's layout."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.batched_observations import BatchedObserver
from marl_arms.envs.layout_spec import observation_dim, state_dim
from marl_arms.envs.simulator import DualArmSim
from marl_arms.robot.kinematics import NUM_JOINTS


def _column(x: np.ndarray) -> torch.Tensor:
    """A per-arm array (2, k) as the batched env holds it: feature first, one env. Shape: (k, 2, 1)."""
    return torch.as_tensor(np.array(x, dtype=np.float64)).T[..., None]


@pytest.mark.parametrize("options", [{}, {"target": "pose", "task": "track"}, {"observe_joint_motion": True},
                                     {"target": "pose", "observe_joint_motion": True}])
def test_observer_builds_the_simulators_state_and_observations(options: dict) -> None:
    config = EnvConfig(max_steps=10, **options)
    sim = DualArmSim(config)
    sim.reset(sim.sample_episode(np.random.default_rng(1)))
    for _ in range(3):
        sim.step(np.random.default_rng(2).uniform(-1, 1, (2, NUM_JOINTS)))
    observer = BatchedObserver(config, sim.base_poses, torch.float64, torch.device("cpu"))
    pose = config.target == "pose"
    rotation_target = torch.tensor(sim.target_rot[min(sim.t + 1, config.max_steps)])[None] if pose else None
    hand_rot = torch.as_tensor(sim.fk.frames[:, NUM_JOINTS, :3, :3])[None] if pose else None
    velocity = _column(sim.joint_velocity) if config.observe_joint_motion else None
    clearance, separation = torch.tensor([sim.clearance], dtype=torch.float64), torch.tensor(sim.separation)[:, None]
    s = observer.state(_column(sim.q), torch.tensor([sim.t]), _column(sim.current_target()), _column(sim.ee_pos),
                       clearance, separation, rotation_target, hand_rot, velocity)
    assert s.shape == (state_dim(config), 1)
    np.testing.assert_allclose(s[:, 0].numpy(), sim.state(), atol=1e-12, rtol=0)
    obs = observer.observations(torch.as_tensor(sim.state())[:, None])
    assert obs.shape == (1, 2, observation_dim(config))
    np.testing.assert_allclose(obs[0].numpy(), sim.observations(), atol=1e-12, rtol=0)
