"""Presets: a trainer on a task as the base config with the short files of ``configs/`` layered over it.

The base is :class:`trainers.config.TrainConfig`'s defaults (MAPPO on reach). A preset is resolved as

    base -> configs/<task>.yaml -> configs/<trainer>.yaml -> configs/<trainer>_<task>.yaml

(each file where it exists), and the trainer's identity from :mod:`trainers.registry` (``runner.obs_groups`` and
``runner.algorithm.class_name``). Mappings merge key by key and any other value replaces; so ``env.rewards`` merges
term by term (a term's parameters one by one), and a term given as ``null`` is removed.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from marl_arms.config import TASKS
from trainers.config import TrainConfig, nest_flat_keys
from trainers.registry import MAIN_JOB, TRAINERS, spec

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
"""The presets' folder (the repository's ``configs/``)."""
REMOVABLE = (("env", "rewards"),)
"""Mapping paths whose entries an overlay removes with ``null``."""

__all__ = ["CONFIGS", "MAIN_JOB", "default_config", "layer", "load_overlay", "overlay_files", "preset_files",
"resolve_file"]


def layer(base: dict[str, Any], overlay: dict[str, Any], path: tuple[str, ...] = ()) -> dict[str, Any]:
    """``base`` with ``overlay`` on top (neither changed): mappings merge, other values replace, and a ``null`` entry
    of a :data:`REMOVABLE` mapping (a reward term) removes it."""
    out = copy.deepcopy(base)
    for key, value in overlay.items():
        here = (*path, key)
        if value is None and path in REMOVABLE:
            out.pop(key, None)
        elif isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = layer(out[key], value, here)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_overlay(path: str | Path) -> dict[str, Any]:
    """A preset or config file as a mapping (empty for an empty file).

    Raises:
        ValueError: naming the file when it is missing or does not hold a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such config file")
    values = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    if not isinstance(values, dict):
        raise ValueError(f"{path}: a config file must hold a mapping, got {type(values).__name__}")
    return values


def overlay_files(trainer: str, task: str) -> list[Path]:
    """The preset files that apply to ``trainer`` on ``task``, in the order they are layered."""
    names = ([] if task == "reach" else [task]) + [trainer, f"{trainer}_{task}"]
    return [CONFIGS / f"{name}.yaml" for name in names if (CONFIGS / f"{name}.yaml").is_file()]


def preset_files() -> list[Path]:
    """Every preset file of ``configs/`` (named after a task, a trainer or a trainer on a task; the folder also
    holds the configs of the paper's supervised method)."""
    names = {*TASKS, *TRAINERS, *(f"{trainer}_{task}" for trainer in TRAINERS for task in TASKS)}
    return sorted(p for p in CONFIGS.glob("*.yaml") if p.stem in names)


def default_config(trainer: str = "mappo", task: str = "reach") -> dict[str, Any]:
    """The resolved preset of ``trainer`` on ``task`` (a plain dict of :class:`TrainConfig`'s fields).

    Raises:
        ValueError: naming an unknown trainer or task, or a preset file that disagrees with its name.
    """
    row = spec(trainer)
    if task not in TASKS:
        raise ValueError(f"task must be one of {list(TASKS)}, got {task!r}")
    if not CONFIGS.is_dir():
        raise ValueError(f"{CONFIGS}: the presets folder is missing (marl_arms trains from a clone of the repository)")
    values = TrainConfig().to_dict()
    for path in overlay_files(trainer, task):
        values = layer(values, nest_flat_keys(load_overlay(path)))
    if values["trainer"] != "mappo" and values["trainer"] != trainer or values["env"]["task"] != task:
        raise ValueError(f"the presets of {trainer!r} on {task!r} resolve to trainer {values['trainer']!r} on "
                         f"{values['env']['task']!r}: check the trainer and env.task of {overlay_files(trainer, task)}")
    values["trainer"] = trainer
    values["runner"]["obs_groups"] = copy.deepcopy(row.obs_groups)
    values["runner"]["algorithm"]["class_name"] = row.algorithm
    return values


def resolve_file(path: str | Path, trainer: str | None = None, task: str | None = None) -> dict[str, Any]:
    """A config file of one's own, layered over the preset of its ``trainer`` and ``env.task`` (or, where it names
    none, ``trainer`` / ``task``, then the main job's trainer on reach).

    Raises:
        ValueError: naming the file and the conflict when ``trainer`` differs from the file's own.
    """
    own = nest_flat_keys(load_overlay(path))  # a file of the flat keys of older configs too
    if trainer and own.get("trainer", trainer) != trainer:
        raise ValueError(f"--trainer {trainer} conflicts with trainer {own['trainer']!r} in {path}")
    file_task = (own.get("env") or {}).get("task")
    base = default_config(own.get("trainer", trainer or MAIN_JOB), file_task or task or "reach")
    return layer(base, own)
