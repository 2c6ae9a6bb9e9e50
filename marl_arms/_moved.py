"""Modules that moved when the flat package became subpackages: their old names keep importing.

Code, records and notebooks written before the move name modules as ``marl_arms.kinematics``,
``marl_arms.batched_env``, ...; :data:`MOVED` maps each old name onto its new one, and :func:`install` puts a finder
on ``sys.meta_path`` that hands out the new module under the old name (the same module object, so classes and
``isinstance`` checks are shared). One mapping, not a shim file per module. ``marl_arms.safety`` and
``marl_arms.evaluation`` became the packages of those modules and hand out their names themselves.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from types import ModuleType

MOVED = {
    "marl_arms.kinematics": "marl_arms.robot.kinematics",
    "marl_arms.fast_fk": "marl_arms.robot.fast_fk",
    "marl_arms.orientation": "marl_arms.robot.orientation",
    "marl_arms.layout": "marl_arms.robot.layout",
    "marl_arms.collision": "marl_arms.robot.collision",
    "marl_arms.segment_distance": "marl_arms.robot.segment_distance",
    "marl_arms.parallel_env": "marl_arms.envs.parallel_env",
    "marl_arms.pettingzoo_api": "marl_arms.envs.pettingzoo_api",
    "marl_arms.gym_env": "marl_arms.envs.gym_env",
    "marl_arms.simulator": "marl_arms.envs.simulator",
    "marl_arms.batched_env": "marl_arms.envs.batched_env",
    "marl_arms.tasks": "marl_arms.envs.tasks",
    "marl_arms.rewards": "marl_arms.envs.rewards",
    "marl_arms.fast_rewards": "marl_arms.envs.fast_rewards",
    "marl_arms.costs": "marl_arms.envs.costs",
    "marl_arms.controllers": "marl_arms.control.controllers",
    "marl_arms.ik": "marl_arms.control.ik",
    "marl_arms.task_space": "marl_arms.control.task_space",
    "marl_arms.tracker": "marl_arms.control.tracker",
    "marl_arms.residual": "marl_arms.control.residual",
    "marl_arms.safe_motion": "marl_arms.safety.safe_motion",
    "marl_arms.batched_evaluation": "marl_arms.evaluation.batched",
    "marl_arms.referee": "marl_arms.evaluation.referee",
    "marl_arms.metrics": "marl_arms.evaluation.metrics",
    "marl_arms.rendering": "marl_arms.evaluation.rendering",
    "marl_arms.gif": "marl_arms.evaluation.gif",
    "marl_arms.layout_stats": "marl_arms.evaluation.layout_stats",
}
"""Old module name -> new module name."""

MOVED_UP = {"marl_arms.rsl_rl_env": "trainers.rsl_rl_env"}
"""Old module names that left the environment library (importing them is an error that names the new place)."""


class _Alias(importlib.abc.Loader):
    """Loads an old name as the module of its new name."""

    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        """Python's default module (replaced in :meth:`exec_module`, so the new module's own spec stays intact)."""
        return None

    def exec_module(self, module: ModuleType) -> None:
        """Hands out the new module under the old name."""
        sys.modules[module.__name__] = importlib.import_module(self.target)


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Finds the old names of :data:`MOVED`."""

    def find_spec(self, fullname: str, path=None, target=None) -> importlib.machinery.ModuleSpec | None:
        if fullname in MOVED_UP:
            raise ImportError(f"{fullname} moved to {MOVED_UP[fullname]} (the environment library does not import "
                              "rsl-rl): import it from there", name=fullname)
        if fullname not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, _Alias(MOVED[fullname]))


def install() -> None:
    """Puts the finder on ``sys.meta_path`` once."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.append(MovedModuleFinder())


def alias_clashing_names(package: ModuleType) -> None:
    """Registers the old module names that are also attributes of ``package`` (``marl_arms.parallel_env`` is the
    PettingZoo factory and was a module): imported later, the old module would replace the attribute."""
    for old, new in MOVED.items():
        parent, name = old.rsplit(".", 1)
        if parent == package.__name__ and hasattr(package, name) and old not in sys.modules:
            sys.modules[old] = importlib.import_module(new)
