"""Released policies (:mod:`trainers.release`): packing a run, and every committed release reproduces its figures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from trainers.config import TrainConfig, apply_overrides
from trainers.presets import default_config
from trainers.release import DROPPED, float_kernel_kind, median_row, release, smoke_file, smoke_metrics
from trainers.runner import safe_load_checkpoint
from trainers.train import train

RELEASES = sorted(p for p in (Path(__file__).resolve().parents[2] / "results" / "policies").glob("*")
                  if (p / "smoke.json").is_file())
TINY = ["num_envs=16", "iterations=2", "runner.num_steps_per_env=8", "env.max_steps=10", "eval_episodes=3",
        "time_limit_minutes=0", "runner.torch_compile_mode=null", "compile_env=false", "eval_safety_filter=false"]


def test_release_packs_a_run_without_optimizer_state(tmp_path: Path) -> None:
    config = TrainConfig.from_dict(apply_overrides(default_config("mappo"), TINY))
    train(config, tmp_path / "run")
    out = release(tmp_path / "run", tmp_path / "release")
    assert {"config.yaml", "eval.json", "policy.onnx", "smoke.json"} <= {p.name for p in out.iterdir()}
    (checkpoint,) = out.glob("model_*.pt")
    assert not set(DROPPED) & set(safe_load_checkpoint(checkpoint))
    assert json.loads((out / "smoke.json").read_text()) == smoke_metrics(out, config.eval.seed)
    assert smoke_file(out).read_text() == (out / "smoke.json").read_text()


@pytest.mark.parametrize(("capability", "vendor", "kind"), [
    ("AVX512", "GenuineIntel", "AVX512"), ("AVX512", "AuthenticAMD", "AVX2"), ("AVX2", "GenuineIntel", "AVX2"),
    ("AVX2", "AuthenticAMD", "AVX2"), ("DEFAULT", "", "DEFAULT")])
def test_float_kernel_kind_counts_a_non_intel_avx512_cpu_as_avx2(capability: str, vendor: str, kind: str) -> None:
    assert float_kernel_kind(capability, vendor) == kind
    assert smoke_file("r", kind).name == f"smoke_{kind}.json"


def test_median_row_is_the_lower_middle_one() -> None:
    rows = [{"seed": s, "pos_error_mm_mean": e} for s, e in enumerate((3.0, 1.0, 2.0, 9.0))]
    assert median_row(rows)["seed"] == 2 and median_row(rows[:3])["seed"] == 2
    with pytest.raises(ValueError, match="no rows"):
        median_row([])


def test_release_needs_an_evaluated_run(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no model_<iteration>.pt|no such run folder"):
        release(tmp_path, tmp_path / "out")


@pytest.mark.notebook
@pytest.mark.parametrize("folder", RELEASES, ids=[p.name for p in RELEASES])
def test_committed_release_reproduces_its_smoke_figures(folder: Path) -> None:
    """The recorded figures of this CPU kind (:func:`trainers.release.smoke_file`): counts exactly, figures to 1e-3
    relative (on one AVX2 machine they moved by up to 2e-5 between a lone run and the full suite: thread and kernel
    state)."""
    config = TrainConfig.from_yaml(str(folder / "config.yaml"))
    expected = smoke_file(folder)
    if not expected.is_file():
        pytest.skip(f"{folder.name}: no smoke figures recorded for a {expected.stem[6:]} CPU")
    got, want = _flat(smoke_metrics(folder, config.eval.seed)), _flat(json.loads(expected.read_text()))
    assert want.keys() <= got.keys()  # figures added to the evaluation since the release are extra keys
    for key, value in want.items():
        assert got[key] == (pytest.approx(value, rel=1e-3, abs=1e-9) if isinstance(value, float) else value), key


def _flat(metrics: dict, prefix: str = "") -> dict:
    """Nested metrics as ``{"a.b": value}``."""
    out = {}
    for key, value in metrics.items():
        out.update(_flat(value, f"{prefix}{key}.") if isinstance(value, dict) else {f"{prefix}{key}": value})
    return out
