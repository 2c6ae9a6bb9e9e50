"""Layering: ``marl_arms`` (the environment library) imports neither ``trainers`` nor ``rsl_rl``; moved modules keep
their old import names (one mapping, :mod:`marl_arms._moved`)."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from marl_arms._moved import MOVED

PACKAGE = Path(__file__).resolve().parents[1] / "marl_arms"
ABOVE = ("trainers", "rsl_rl")
"""Top-level packages the environment library must not import."""


def _imported_modules(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every import statement in ``path``, at any depth (function-level ones included)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.append((node.lineno, node.module))
    return out


def _modules() -> list[str]:
    """Every module of the package, dotted (subpackages included)."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return [n for n in names if not n.endswith("__main__")]


def test_no_marl_arms_file_imports_trainers_or_rsl_rl() -> None:
    offenders = [f"{path.relative_to(PACKAGE)}:{line} imports {module}" for path in sorted(PACKAGE.rglob("*.py"))
                 for line, module in _imported_modules(path) if module.split(".")[0] in ABOVE]
    assert offenders == []


def test_importing_every_marl_arms_module_loads_no_trainers_or_rsl_rl_module() -> None:
    code = ("import importlib, sys\n"
            f"for m in {_modules()!r}: importlib.import_module(m)\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {ABOVE!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_package_is_subpackages_not_a_flat_list() -> None:
    flat = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert flat == ["__init__.py", "__main__.py", "_moved.py", "backend.py", "config.py", "retired.py"]


@pytest.mark.parametrize("old", sorted(MOVED))
def test_a_moved_module_imports_under_its_old_name_as_the_same_module(old: str) -> None:
    assert importlib.import_module(old) is importlib.import_module(MOVED[old])


def test_the_documented_imports_work() -> None:
    from marl_arms.kinematics import forward_kinematics

    from marl_arms import env, parallel_env, raw_env  # noqa: F401
    from marl_arms.evaluation import evaluate  # the old module's names, from the package
    from marl_arms.evaluation.episodes import evaluate as evaluate_function
    from marl_arms.robot.kinematics import forward_kinematics as new
    from marl_arms.safety import SafetyFilter  # noqa: F401

    assert forward_kinematics is new and evaluate is evaluate_function


@pytest.mark.slow
def test_python_m_marl_arms_runs_the_console_script() -> None:
    out = subprocess.run([sys.executable, "-m", "marl_arms", "eval", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "--kind" in out.stdout


def test_importing_old_names_keeps_the_documented_factory_and_the_new_modules_spec() -> None:
    import marl_arms

    importlib.import_module("marl_arms.parallel_env")
    importlib.import_module("marl_arms.kinematics")
    assert callable(marl_arms.parallel_env) and not isinstance(marl_arms.parallel_env, type(marl_arms))
    assert importlib.import_module("marl_arms.robot.kinematics").__spec__.name == "marl_arms.robot.kinematics"
    with pytest.raises(ImportError, match="moved to trainers.rsl_rl_env"):
        importlib.import_module("marl_arms.rsl_rl_env")
