"""Behaviour lock: the resolved default configs and the networks after 3 training iterations stay as recorded.

``tests/data/behaviour_lock.json`` was written before the consolidation of issue 44 (``python
tests/test_behaviour.py --write``); every refactor since must give the same resolved configs (retired keys aside)
and bit-identical state dicts. Float kernels differ between CPU kinds (AVX2, AVX-512), so the state dicts are
recorded per kind; a kind with no record is skipped, not passed. Run them with torch's default threads: under
``OMP_NUM_THREADS=1`` the reductions add in another order and every state dict differs.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import torch

from marl_arms.retired import RETIRED_ALGORITHM, RETIRED_ENV, RETIRED_TRAIN
from trainers.config import FLAT_KEYS, ResidualConfig, TrainConfig
from trainers.presets import MAIN_JOB, default_config

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "tests" / "data" / "behaviour_lock.json"
TRAINERS = ("mappo", "ippo", "joint", "mappo_lagrangian", "ippo_lagrangian", "mappo_shield")
TASKS = ("reach", "cross", "track")


def cpu_kind() -> str:
    """``avx512`` or ``avx2`` (the float kernels torch dispatches to on this CPU)."""
    return "avx512" if "AVX512" in torch.backends.cpu.get_cpu_capability() else "avx2"


def without_retired(values: dict) -> dict:
    """A resolved config as recorded before the consolidation, less the keys retired since
    (:mod:`marl_arms.retired`)."""
    out = {k: v for k, v in values.items() if k not in RETIRED_TRAIN}
    out["env"] = {k: v for k, v in values["env"].items() if k not in RETIRED_ENV}
    out["runner"] = {**values["runner"], "algorithm": {k: v for k, v in values["runner"]["algorithm"].items()
                                                       if k not in RETIRED_ALGORITHM}}
    return out


ADDED_ENV_OFF = {"dynamics_infos": False, "obstacles": None, "dynamics": "kinematic", "drive_frequency_hz": 4.0,
                 "drive_damping_ratio": 1.0, "drive_substeps": 2}
"""Env keys added since the lock (issues 46 and 47), each at its default: the drive settings act only with
``dynamics: torque``, so at ``kinematic`` they keep today's behaviour."""


def without_added(values: dict) -> dict:
    """A resolved config less the keys added since the lock, which must sit at their off-values."""
    env = dict(values["env"])
    for key, off in ADDED_ENV_OFF.items():
        assert env.pop(key, off) == off, f"env.{key} must default to {off!r}"
    return {**values, "env": env}


def state_fingerprint(trainer: str, task: str) -> str:
    """sha256 of the actor's and critic's tensors after 3 iterations on 64 envs, seed 0, no compilation."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, str(ROOT / "scripts" / "train_marl.py"), "--trainer", trainer, "--task", task,
               "--seed", "0", "--num-envs", "64", "--iterations", "3", "--no-eval", "--run-dir", tmp,
               "--set", "compile_env=false", "--set", "runner.torch_compile_mode=null"]
        subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
        state = torch.load(Path(tmp) / "model_2.pt", weights_only=True)
    digest = hashlib.sha256()
    for part in ("actor_state_dict", "critic_state_dict"):
        for key in sorted(state[part]):
            digest.update(key.encode())
            digest.update(state[part][key].detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def flat(config: dict) -> dict:
    """A resolved config in the flat keys of the recorded ones (the sub-configs came after them)."""
    out = {k: v for k, v in config.items() if k not in ("reset", "safety_filter", "residual", "eval")}
    residual = config["residual"] or {**vars(ResidualConfig()), "base": None}
    for key, (section, name) in FLAT_KEYS.items():
        out[key] = (residual if section == "residual" else config[section])[name]
    return out


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("trainer", TRAINERS)
def test_resolved_configs_unchanged(trainer: str, task: str) -> None:
    recorded = without_retired(json.loads(LOCK.read_text())["configs"][f"{trainer}/{task}"])
    assert without_added(flat(TrainConfig.from_dict(default_config(trainer, task)).to_dict())) == recorded


def test_the_main_job_config_unchanged() -> None:
    recorded = without_retired(json.loads(LOCK.read_text())["configs"]["default"])
    assert without_added(flat(TrainConfig.from_dict(default_config(MAIN_JOB, "reach")).to_dict())) == recorded


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("trainer", TRAINERS)
def test_state_dicts_unchanged(trainer: str, task: str) -> None:
    lock = json.loads(LOCK.read_text())["state_sha256"].get(cpu_kind())
    if lock is None:
        pytest.skip(f"no state dicts recorded for CPU kind {cpu_kind()}")
    assert state_fingerprint(trainer, task) == lock[f"{trainer}/{task}"]


def write_lock() -> None:
    """Records this CPU kind's fingerprints into the lock file (the configs were recorded once, before the
    consolidation)."""
    lock = json.loads(LOCK.read_text()) if LOCK.exists() else {"configs": {}, "state_sha256": {}}
    kind = lock["state_sha256"].setdefault(cpu_kind(), {})
    for trainer in TRAINERS:
        for task in TASKS:
            kind[f"{trainer}/{task}"] = state_fingerprint(trainer, task)
            print(trainer, task, kind[f"{trainer}/{task}"], flush=True)
    LOCK.write_text(json.dumps(lock, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_behaviour.py --write")
    write_lock()
