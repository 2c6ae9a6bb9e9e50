"""Layering: ``marl_arms`` (the environment library) never imports ``trainers``; no import cycles to hide."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "marl_arms"


def _imported_modules(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every import statement in ``path``, at any depth (function-level ones included)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.append((node.lineno, node.module))
    return out


def test_no_marl_arms_file_imports_trainers() -> None:
    offenders = [f"{path.name}:{line} imports {module}" for path in sorted(PACKAGE.glob("*.py"))
                 for line, module in _imported_modules(path) if module.split(".")[0] == "trainers"]
    assert offenders == []


def test_importing_every_marl_arms_module_loads_no_trainers_module() -> None:
    modules = [f"marl_arms.{p.stem}" for p in sorted(PACKAGE.glob("*.py")) if p.stem not in ("__init__", "__main__")]
    code = ("import importlib, sys\n"
            f"for m in {modules!r}: importlib.import_module(m)\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'trainers'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.slow
def test_python_m_marl_arms_runs_the_console_script() -> None:
    out = subprocess.run([sys.executable, "-m", "marl_arms", "eval", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "--kind" in out.stdout
