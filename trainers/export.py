"""ONNX export of a trained rsl-rl actor, and an onnxruntime controller for the evaluation.

The exported graph is rsl-rl's deterministic actor (``MLPModel.as_onnx``: observation normaliser, MLP, mean of the
Gaussian) with a dynamic batch axis: input ``obs`` of shape (B, D), output ``actions`` of shape (B, A), where the rows
are laid out as the trainer lays them out (the multi-agent trainers: B = 2E agent-rows, D = 38 + 2, A = 7; joint:
B = E, D = 2 · 38, A = 14; D on the default env, :func:`marl_arms.envs.simulator.observation_dim`). The trainer's
name and the run's resolved config are stored in the model's ``metadata_props`` (``marl_arms.trainer``,
``marl_arms.config``), so ``marl-arms eval --onnx policy.onnx`` needs nothing else.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import numpy as np
import torch
from rsl_rl.models import MLPModel

from marl_arms.config import EnvConfig
from marl_arms.envs.simulator import OBS_DIM, STATE_DIM, observation_dim, state_dim
from marl_arms.evaluation.episodes import Controller
from trainers.config import TrainConfig
from trainers.policy import make_controller, trainer_module

TRAINER_KEY = "marl_arms.trainer"
CONFIG_KEY = "marl_arms.config"


def _onnx_module(actor: torch.nn.Module) -> torch.nn.Module:
    """rsl-rl's exportable actor; ``as_onnx`` takes ``verbose`` in rsl-rl-lib 5.5.1 and no argument from 5.5.2."""
    if "verbose" in inspect.signature(actor.as_onnx).parameters:
        return actor.as_onnx(verbose=False)
    return actor.as_onnx()


def export_onnx(actor: MLPModel, config: TrainConfig, path: str | Path) -> Path:
    """Writes ``actor`` as an ONNX file (plus ``<name>.data`` when torch stores weights externally).

    Args:
        actor: The trained actor (any device).
        config: The run's config (stored in the metadata).
        path: The ``.onnx`` file to write.

    Returns:
        The written path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = _onnx_module(actor).to("cpu").eval()
    dummy = torch.zeros(2, model.input_size)
    batch = torch.export.Dim("batch", min=1)
    program = torch.onnx.export(model, (dummy,), dynamo=True, input_names=["obs"], output_names=["actions"],
                                dynamic_shapes={"x": {0: batch}}, opset_version=18, verbose=False)
    program.model.metadata_props.update({TRAINER_KEY: config.trainer, CONFIG_KEY: json.dumps(config.to_dict())})
    program.save(str(path))
    return path


def read_metadata(path: str | Path) -> tuple[str, TrainConfig]:
    """``(trainer, config)`` stored in an exported file.

    Raises:
        ValueError: for a missing or unreadable file, or one without marl_arms metadata.
    """
    import onnx

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such ONNX file")
    try:
        proto = onnx.load(str(path), load_external_data=False)
    except Exception as exc:  # noqa: BLE001 - protobuf raises several kinds for bad files
        raise ValueError(f"{path}: not a readable ONNX file ({type(exc).__name__}: {exc})") from exc
    meta = {p.key: p.value for p in proto.metadata_props}
    if TRAINER_KEY not in meta or CONFIG_KEY not in meta:
        raise ValueError(f"{path}: no marl_arms metadata (export it with `marl-arms export RUN_DIR`)")
    config = TrainConfig.from_dict(json.loads(meta[CONFIG_KEY]))
    if config.trainer != meta[TRAINER_KEY]:
        raise ValueError(f"{path}: metadata trainer {meta[TRAINER_KEY]!r} != config trainer {config.trainer!r}")
    return config.trainer, config


def onnx_session(path: str | Path):
    """An onnxruntime CPU session for ``path``.

    Raises:
        ValueError: when onnxruntime cannot load the file (truncated, missing ``.data`` file, ...).
    """
    import onnxruntime as ort

    try:
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1  # small batches: threads only contend
        return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own exception types
        raise ValueError(f"{path}: onnxruntime cannot load it ({type(exc).__name__}: {exc})") from exc


def onnx_controller(path: str | Path, trainer: str) -> Controller:
    """A controller running the exported actor with onnxruntime.

    Args:
        path: The ``.onnx`` file.
        trainer: The trainer's name (``mappo``, ``ippo``, ``joint``, ...: how rows are laid out).

    Returns:
        ``controller(obs (E, 2, 38), state (E, 37)) -> actions (E, 2, 7)``.
    """
    module = trainer_module(trainer)
    session = onnx_session(path)
    name = session.get_inputs()[0].name

    def controller(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        x = module.policy_observations(obs, state)["policy"].numpy().astype(np.float32)
        out = session.run(None, {name: x})[0]
        return module.env_actions(torch.from_numpy(out), obs.shape[0]).double().numpy()

    return controller


def env_dims(config: EnvConfig) -> dict[str, int]:
    """``obs_size`` and ``state_size`` of :func:`max_abs_difference` for ``config``'s env."""
    return {"obs_size": observation_dim(config), "state_size": state_dim(config)}


def max_abs_difference(actor: MLPModel, trainer: str, path: str | Path, episodes: int = 64, seed: int = 0,
                       obs_size: int = OBS_DIM, state_size: int = STATE_DIM) -> float:
    """Largest |onnxruntime - torch| action over random observations of ``episodes`` envs (a parity check; the
    observation and state lengths of the env, :func:`marl_arms.envs.simulator.observation_dim` and ``state_dim``)."""
    rng = np.random.default_rng(seed)
    obs, state = rng.normal(size=(episodes, 2, obs_size)), rng.normal(size=(episodes, state_size))
    reference = make_controller(actor, trainer)(obs, state)
    return float(np.abs(onnx_controller(path, trainer)(obs, state) - reference).max())
