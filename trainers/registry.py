"""The trainers: one row per trainer, the one place that says what a trainer is.

A trainer is an rsl-rl adapter of the batched env (its module's ``make_vec_env``, ``policy_observations`` and
``deployed_actions``), what its critic sees, its algorithm class and the observation groups its actor and critic
read. Its tunable settings (PPO's, the Lagrangian's, shield distillation's) are presets in ``configs/``
(:mod:`trainers.presets`), not here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from types import ModuleType

from marl_arms.config import EnvConfig
from marl_arms.envs.simulator import observation_dim, state_dim

LOCAL = {"actor": ["policy"], "critic": ["policy"]}
CENTRAL = {"actor": ["policy"], "critic": ["critic"]}


@dataclass(frozen=True)
class TrainerSpec:
    """One trainer.

    Attributes:
        module: The module with the trainer's env adapter (``make_vec_env``, ``policy_observations``, ...).
        critic: What the critic sees: ``global`` (the global state and the actor's input: MAPPO's centralised critic),
            ``local`` (the actor's input) or ``joint`` (both agents' observations: the single joint-policy agent).
        algorithm: The rsl-rl algorithm class (``runner.algorithm.class_name``).
        action_dim: Actions per actor row: 7 (one agent per arm) or 14 (one policy for both arms).
        obs_groups: rsl-rl's ``obs_groups`` (``runner.obs_groups``).
    """

    module: str
    critic: str
    algorithm: str
    action_dim: int = 7
    obs_groups: dict[str, list[str]] = field(default_factory=lambda: {k: list(v) for k, v in CENTRAL.items()})


PPO, LAGRANGIAN, SHIELD = ("trainers.ppo:PPO", "trainers.ppo_lagrangian:PPOLagrangian",
                           "trainers.ppo_shield:PPOShieldDistillation")

REGISTRY: dict[str, TrainerSpec] = {
    "mappo": TrainerSpec("trainers.mappo", "global", PPO),
    "ippo": TrainerSpec("trainers.ippo", "local", PPO, obs_groups=LOCAL),
    "joint": TrainerSpec("trainers.joint", "joint", PPO, action_dim=14),
    "mappo_lagrangian": TrainerSpec("trainers.mappo_lagrangian", "global", LAGRANGIAN),
    "ippo_lagrangian": TrainerSpec("trainers.ippo_lagrangian", "local", LAGRANGIAN, obs_groups=LOCAL),
    "mappo_shield": TrainerSpec("trainers.mappo_shield", "global", SHIELD),
}
"""Every trainer by name."""

TRAINERS = tuple(REGISTRY)
MAIN_JOB = "mappo_shield"
"""The trainer of the main job (``python scripts/train_marl.py`` with no ``--trainer``)."""


def spec(name: str) -> TrainerSpec:
    """The row of trainer ``name``; raises ``ValueError`` naming it and the trainers there are."""
    if name not in REGISTRY:
        raise ValueError(f"trainer must be one of {list(TRAINERS)}, got {name!r}")
    return REGISTRY[name]


def trainer_module(name: str) -> ModuleType:
    """The module of trainer ``name`` (e.g. ``trainers.mappo``)."""
    return importlib.import_module(spec(name).module)


def critic_input_width(name: str, config: EnvConfig) -> int:
    """Width of trainer ``name``'s critic input on ``config``'s env (tells a MAPPO checkpoint from an IPPO one, whose
    actors are the same): the actor's input is the observation and the agent's one-hot."""
    obs, state = observation_dim(config), state_dim(config)
    return {"global": state + obs + 2, "local": obs + 2, "joint": 2 * obs}[spec(name).critic]


def critic_inputs(config: EnvConfig) -> dict[str, int]:
    """:func:`critic_input_width` of every trainer on ``config``'s env."""
    return {name: critic_input_width(name, config) for name in TRAINERS}
