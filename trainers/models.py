"""Actor models beyond rsl-rl's: one MLP per arm for MAPPO/IPPO (``separate actors``).

Select it in the config with ``runner.actor.class_name: "trainers.models:PerAgentMLPModel"``. It is an rsl-rl
``MLPModel`` whose MLP holds one network per agent; each row is routed by the agent one-hot, the last two columns of
the ``policy`` group (they stay ordered after observation normalisation: both columns have the same statistics).
Both networks run on every row and ``torch.where`` picks one, which keeps the model traceable for ONNX export.
"""

from __future__ import annotations

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import MLP
from tensordict import TensorDict
from torch import nn


class AgentRoutedMLP(nn.Module):
    """Two MLPs; row r uses ``mlps[0]`` when its one-hot says agent 0, else ``mlps[1]``.

    Args:
        mlps: One network per agent (two).
    """

    def __init__(self, mlps: list[nn.Module]) -> None:
        super().__init__()
        self.mlps = nn.ModuleList(mlps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Shape: (B, in) -> (B, out); the last two input columns are the (normalised) agent one-hot."""
        first = (x[..., -2] >= x[..., -1]).unsqueeze(-1)
        return torch.where(first, self.mlps[0](x), self.mlps[1](x))

    def __getitem__(self, index: int) -> nn.Module:
        """Layer ``index`` of agent 0's MLP (rsl-rl's distributions initialise ``mlp[-2]``)."""
        return self.mlps[0][index]


class PerAgentMLPModel(MLPModel):
    """``MLPModel`` with a separate MLP per arm (same sizes as the shared one), routed by the agent one-hot."""

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 hidden_dims: tuple[int, ...] | list[int] = (256, 256, 256), activation: str = "elu",
                 obs_normalization: bool = False, distribution_cfg: dict | None = None) -> None:
        super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims, activation, obs_normalization,
                         distribution_cfg)
        second = MLP(self._get_latent_dim(), self.mlp[-1].out_features, hidden_dims, activation)
        if self.distribution is not None:
            self.distribution.init_mlp_weights(second)
        self.mlp = AgentRoutedMLP([self.mlp, second])


def zero_action_head(actor: MLPModel) -> None:
    """Sets the last linear layer of each of ``actor``'s MLPs (one, or one per agent) to zero: a zero mean action.

    rsl-rl's ``GaussianDistribution`` keeps its std as a separate parameter, so exploration is unchanged."""
    mlps = actor.mlp.mlps if isinstance(actor.mlp, AgentRoutedMLP) else [actor.mlp]
    for mlp in mlps:
        last = [m for m in mlp.modules() if isinstance(m, nn.Linear)][-1]
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)
