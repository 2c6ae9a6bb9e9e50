"""Loading trained controllers for the evaluation: rsl-rl runs, ONNX exports and the paper's supervised network.

Every factory returns a :class:`marl_arms.control.controllers.LoadedController`. Factories live in :data:`FACTORIES`
(:func:`register_factory` adds one), so new kinds join the CLI and the comparison without changes there.

Loading is safe: checkpoints go through ``torch.load(weights_only=True)``; a file with pickled code, a truncated
file or a checkpoint that does not fit its run's trainer raises ``ValueError`` naming the path.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch

from marl_arms.config import EnvConfig
from marl_arms.control.controllers import LoadedController, one_shot_controller, with_task
from trainers.export import onnx_controller, read_metadata
from trainers.fk_supervised import MODEL_FORMAT, load_fk_policy
from trainers.policy import deployed, load_run, make_controller
from trainers.registry import critic_inputs
from trainers.runner import safe_load_checkpoint


def from_fk_model(path: str | Path, task: str | None = None, device: str = "cpu") -> LoadedController:
    """The paper's supervised network (``trainers.fk_supervised``): targets -> q, reached through delta steps."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such fk_supervised model file")
    try:
        policy = load_fk_policy(path, device=device)
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - torch raises several kinds for bad or unsafe files
        raise ValueError(f"{path}: not a loadable fk_supervised model ({type(exc).__name__}: {exc})") from exc
    config = with_task(policy.env_config, task)
    return LoadedController("fk_supervised", one_shot_controller(lambda t, q: policy(t), config), config, str(path))


def check_trainer(checkpoint: Path, data: dict, trainer: str, config: EnvConfig) -> None:
    """Raises ``ValueError`` when the checkpoint's critic does not have ``trainer``'s input width on ``config``."""
    weight = data.get("critic_state_dict", {}).get("mlp.0.weight")
    if weight is None:
        return
    widths = critic_inputs(config)
    expected = widths[trainer]
    if weight.shape[-1] != expected:
        found = [t for t, w in widths.items() if w == weight.shape[-1]]
        raise ValueError(f"{checkpoint}: checkpoint of another trainer ({found or 'unknown'}): its critic takes "
                         f"{weight.shape[-1]} inputs, a {trainer!r} critic (config.yaml) takes {expected}")


def from_run(path: str | Path, task: str | None = None, device: str = "cpu") -> LoadedController:
    """A trained rsl-rl run (folder: latest checkpoint) or one ``model_<it>.pt`` (its folder's config.yaml)."""
    config, actor, checkpoint = load_run(path, device=device)
    check_trainer(checkpoint, safe_load_checkpoint(checkpoint), config.trainer, config.env_config())
    env_config = with_task(config.env_config(), task)
    controller = deployed(make_controller(actor, config.trainer, device), config)
    return LoadedController(config.trainer, controller, env_config, str(checkpoint))


def from_onnx(path: str | Path, task: str | None = None, device: str = "cpu") -> LoadedController:
    """An exported actor (``marl-arms export``) run with onnxruntime; trainer and env come from its metadata."""
    trainer, config = read_metadata(path)
    controller = deployed(onnx_controller(path, trainer), config)
    return LoadedController(trainer, controller, with_task(config.env_config(), task), str(path))


FACTORIES: dict[str, Callable[..., LoadedController]] = {
    "rsl_rl": from_run,
    "onnx": from_onnx,
    "fk_supervised": from_fk_model,
}


def register_factory(kind: str, factory: Callable[..., LoadedController]) -> None:
    """Adds a controller kind: ``factory(path, task=None, device="cpu") -> LoadedController``."""
    FACTORIES[kind] = factory


def detect_kind(path: str | Path) -> str:
    """``onnx`` for ``*.onnx``, ``fk_supervised`` for a supervised model file, else ``rsl_rl``.

    Raises:
        ValueError: for a path that does not exist.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such run folder, checkpoint or model file")
    if path.suffix == ".onnx":
        return "onnx"
    if path.is_file() and _is_fk_model(path):
        return "fk_supervised"
    return "rsl_rl"


def _is_fk_model(path: Path) -> bool:
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001 - the rsl-rl loader reports bad files with a clear message
        return False
    return isinstance(blob, dict) and blob.get("format") == MODEL_FORMAT


def load_controller(path: str | Path, kind: str | None = None, task: str | None = None, device: str = "cpu"
                    ) -> LoadedController:
    """Loads any controller kind (auto-detected from ``path`` when ``kind`` is None)."""
    kind = kind or detect_kind(path)
    if kind not in FACTORIES:
        raise ValueError(f"unknown controller kind {kind!r}; known: {sorted(FACTORIES)}")
    return FACTORIES[kind](path, task=task, device=device)

