"""rsl-rl-lib's ``OnPolicyRunner`` with crash-safe checkpoints and safe loading.

``save`` writes to a temporary file in the same folder and renames it over the target (``os.replace`` is atomic on
POSIX), so a run killed at any moment leaves either the previous or the new checkpoint, never half of one. ``load``
uses ``torch.load(weights_only=True)``: a checkpoint holds tensors and plain values only, so a file with pickled code
is refused instead of executed.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

CHECKPOINT_PATTERN = re.compile(r"^model_(\d+)\.pt$")


def atomic_torch_save(obj: object, path: str | os.PathLike) -> None:
    """``torch.save`` to a temporary sibling, fsync, then rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            torch.save(obj, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(text: str, path: str | os.PathLike) -> None:
    """Writes a text file atomically (temporary sibling, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as handle:
        handle.write(text)
    os.replace(tmp, path)


def safe_load_checkpoint(path: str | os.PathLike, map_location: str = "cpu") -> dict:
    """Loads a checkpoint without executing pickled code.

    Raises:
        ValueError: for a truncated or foreign file, or one that needs code to unpickle.
    """
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises several kinds for bad files
        raise ValueError(f"{path}: not a loadable marl_arms checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict) or "actor_state_dict" not in data:
        raise ValueError(f"{path}: not an rsl-rl checkpoint (no 'actor_state_dict')")
    return data


def latest_checkpoint(run_dir: str | os.PathLike) -> Path | None:
    """The ``model_<iteration>.pt`` with the highest iteration in ``run_dir``, or None."""
    found = [(int(m.group(1)), p) for p in Path(run_dir).glob("model_*.pt") if (m := CHECKPOINT_PATTERN.match(p.name))]
    return max(found)[1] if found else None


class SafeOnPolicyRunner(OnPolicyRunner):
    """``OnPolicyRunner`` whose checkpoints are written atomically and loaded with ``weights_only=True``."""

    def save(self, path: str, infos: dict | None = None) -> None:
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        atomic_torch_save(saved, path)
        self.logger.save_model(path, self.current_learning_iteration)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict | None:
        loaded = safe_load_checkpoint(path, map_location or "cpu")
        if self.alg.load(loaded, load_cfg, strict):
            self.current_learning_iteration = loaded["iter"]
        return loaded.get("infos")
