"""The per-agent actor: rows are routed by the agent one-hot, and it trains under rsl-rl's PPO."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from trainers.models import PerAgentMLPModel


def make_model() -> PerAgentMLPModel:
    obs = TensorDict({"policy": torch.zeros(4, 33)}, batch_size=[4])
    return PerAgentMLPModel(obs, {"actor": ["policy"]}, "actor", 7, hidden_dims=[16, 16], obs_normalization=True,
                            distribution_cfg={"class_name": "GaussianDistribution", "init_std": 0.5})


def test_rows_use_their_agents_network():
    model = make_model()
    x = torch.randn(6, 33)
    x[:, -2:] = torch.tensor([[1.0, 0.0], [0.0, 1.0]]).repeat(3, 1)
    latent = model.get_latent(TensorDict({"policy": x}, batch_size=[6]))
    out = model(TensorDict({"policy": x}, batch_size=[6]))
    net0, net1 = model.mlp.mlps
    torch.testing.assert_close(out[0::2], net0(latent[0::2]))
    torch.testing.assert_close(out[1::2], net1(latent[1::2]))
    assert not torch.allclose(net0(latent), net1(latent))  # two different networks


def test_trains_with_the_runner(tmp_path):
    from marl_arms.envs.batched_env import BatchedDualArmEnv
    from trainers.mappo import make_vec_env
    from trainers.presets import default_config
    from trainers.runner import SafeOnPolicyRunner

    env = make_vec_env(BatchedDualArmEnv({"max_steps": 10}, 8))
    cfg = default_config("mappo")["runner"]
    cfg["num_steps_per_env"] = 4
    cfg["actor"].update(class_name="trainers.models:PerAgentMLPModel", hidden_dims=[16, 16])
    cfg["critic"]["hidden_dims"] = [16, 16]
    cfg["torch_compile_mode"] = None  # compiling would take longer than the two tiny iterations
    runner = SafeOnPolicyRunner(env, cfg, log_dir=str(tmp_path))
    before = [p.clone() for p in runner.alg.get_policy().mlp.mlps[1].parameters()]
    runner.learn(2)
    after = list(runner.alg.get_policy().mlp.mlps[1].parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after))
