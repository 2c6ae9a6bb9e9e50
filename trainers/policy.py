"""Trained actors as controllers: rebuild an rsl-rl ``MLPModel`` from a run and drive the ParallelEnv with it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from rsl_rl.models import MLPModel
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from marl_arms.control.residual import base_controller, residual_controller
from marl_arms.envs.simulator import observation_dim, state_dim
from marl_arms.evaluation.episodes import Controller
from trainers.config import TrainConfig
from trainers.registry import spec, trainer_module
from trainers.runner import latest_checkpoint, safe_load_checkpoint


def build_actor(config: TrainConfig) -> MLPModel:
    """An untrained actor with the architecture of ``config``."""
    module = trainer_module(config.trainer)
    env = config.env_config()
    dummy = module.policy_observations(np.zeros((1, 2, observation_dim(env))), np.zeros((1, state_dim(env))))
    actor_class, actor_cfg = resolve_class(dict(config.runner["actor"]))
    obs_groups = {"actor": list(config.runner["obs_groups"]["actor"])}
    return actor_class(dummy, obs_groups, "actor", spec(config.trainer).action_dim, **actor_cfg)


def make_controller(actor: MLPModel, trainer: str, device: str = "cpu") -> Controller:
    """Deterministic controller (the actor's mean) for :func:`marl_arms.evaluation.episodes.evaluate`."""
    module = trainer_module(trainer)
    actor = actor.to(device).eval()

    def controller(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            td: TensorDict = module.policy_observations(obs, state).to(device)
            out = actor(td)
        return module.env_actions(out, obs.shape[0]).cpu().double().numpy()

    return controller


def deployed(controller: Controller, config: TrainConfig) -> Controller:
    """The controller a run deploys: the actor's, or with a ``residual`` sub-config the classical controller plus the
    actor's residual (:func:`marl_arms.control.residual.residual_controller`, a fresh base per call: one stream of
    episodes each)."""
    if config.residual is None:
        return controller
    return residual_controller(base_controller(config.residual.base, config.env_config()), controller,
                               config.residual.scale)


def resolve_checkpoint(path: str | Path) -> tuple[Path, Path]:
    """``(checkpoint file, run folder)`` for a run folder (latest checkpoint) or a checkpoint file."""
    path = Path(path)
    if path.is_dir():
        checkpoint = latest_checkpoint(path)
        if checkpoint is None:
            raise ValueError(f"{path}: no model_<iteration>.pt checkpoint in this folder")
        return checkpoint, path
    if not path.is_file():
        raise ValueError(f"{path}: no such run folder or checkpoint file")
    return path, path.parent


def load_run(path: str | Path, device: str = "cpu") -> tuple[TrainConfig, MLPModel, Path]:
    """Loads a run's config and its trained actor (safely: ``weights_only=True``).

    Raises:
        ValueError: for a missing config, a bad checkpoint, or a checkpoint that does not fit the config's trainer.
    """
    checkpoint, run_dir = resolve_checkpoint(path)
    config_path = run_dir / "config.yaml"
    if not config_path.is_file():
        raise ValueError(f"{run_dir}: no config.yaml beside the checkpoint")
    config = TrainConfig.from_yaml(str(config_path))
    data = safe_load_checkpoint(checkpoint, map_location="cpu")
    actor = build_actor(config)
    try:
        actor.load_state_dict(data["actor_state_dict"])
    except RuntimeError as exc:
        raise ValueError(f"{checkpoint}: weights do not fit a {config.trainer!r} actor ({exc})") from exc
    return config, actor.to(device).eval(), checkpoint
