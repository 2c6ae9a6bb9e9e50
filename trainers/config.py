"""Training configuration: one dataclass whose fields map one-to-one onto ``configs/<trainer>.yaml``.

The ``runner`` part is rsl-rl-lib's own train config (``num_steps_per_env``, ``obs_groups``, ``algorithm``, ``actor``,
``critic``, each component with a ``class_name``); its keys are checked against the signatures of the classes they
name, so a misspelt key is an error that names it instead of a silent default.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
from dataclasses import dataclass, field
from typing import Any

import yaml
from rsl_rl.utils import resolve_callable

from marl_arms.config import EnvConfig
from marl_arms.control.residual import check_residual
from marl_arms.envs.batched_env import check_close_starts, check_training_filter
from marl_arms.retired import RETIRED_ALGORITHM, RETIRED_TRAIN, drop_retired, drop_retired_env
from marl_arms.safety.safe_motion import check_safety_filter

TRAINERS = ("mappo", "ippo", "joint", "mappo_lagrangian", "ippo_lagrangian", "mappo_shield")
RUNNER_KEYS = {"num_steps_per_env", "save_interval", "obs_groups", "logger", "check_for_nan", "algorithm", "actor",
               "critic", "run_name", "torch_compile_mode"}
RUNNER_INTERNAL = {"algorithm": {"actor", "critic", "storage", "device", "multi_gpu_cfg", "self"},
                   "model": {"self", "obs", "obs_groups", "obs_set", "output_dim"}}


@dataclass
class TrainConfig:
    """Everything one training run needs."""

    trainer: str = "mappo"
    """``mappo`` (centralised critic), ``ippo`` (local critic), ``joint`` (one policy for all 14 joints) or
    ``mappo_lagrangian`` / ``ippo_lagrangian`` (MAPPO / IPPO with a shared safety cost, a cost critic, a learned λ)
    or ``mappo_shield`` (MAPPO with the safety filter in the loop and shield distillation,
    :mod:`trainers.ppo_shield`; the main job's)."""
    seed: int = 0
    """Seed of the env, the networks and PPO's sampling (rank r of a multi-GPU run uses seed + r)."""
    device: str = "cpu"
    """``cpu`` or ``cuda[:k]`` for the batched env and the networks."""
    num_envs: int = 4096
    """Parallel environments (each holds both arms)."""
    iterations: int = 300
    """PPO iterations (each collects ``num_steps_per_env`` steps of every env)."""
    time_limit_minutes: float = 0.0
    """Stop learning after the iteration that crosses this wall-clock budget (0: no limit); checkpoint kept."""
    collision_backend: str = "torch"
    """Batched env's distance kernel during training: ``torch`` (closed form) or ``coal``."""
    compile_env: bool = False
    """``torch.compile`` the batched env's step (torch backend; the first step compiles for ~20-60 s)."""
    torch_threads: int = 0
    """Torch's intra-op threads for training (0: torch's default, one per core); the evaluation uses 1."""
    close_start_share: float = 0.0
    """Training curriculum (reach): share of episodes started with the arms close (see ``BatchedDualArmEnv``)."""
    close_start_clearance: float = 0.1
    """Largest inter-arm clearance of a close start (m)."""
    train_safety_filter: bool = False
    """Shielded training: the safety filter (:mod:`marl_arms.safety.safe_motion`) in the batched env's loop, so no
    training step goes below D and the policy learns around the filter it is deployed with."""
    safety_filter_margin: float = 0.003
    """Clearance the safety filter keeps above D (m), in training and in the filtered evaluation."""
    safety_filter_weight: float = 0.0
    """Reward weight of the share of motion the in-the-loop filter took away (shared by both agents; e.g. -2)."""
    residual_base: str | None = None
    """Residual policy learning (:mod:`marl_arms.control.residual`): the classical controller the agents' actions are
    added to (``tracker``: :mod:`marl_arms.control.tracker`), or null (the actions are the env's own). Multi-agent
    trainers only."""
    residual_scale: float = 0.5
    """Weight of the residual action: the env gets ``clip(base + residual_scale · a, -1, 1)``."""
    residual_zero_init: bool = False
    """With ``residual_base``: start the actor's mean output layer at zero, so the first policy is the classical
    controller itself (plus exploration noise), as in residual policy learning (Silver et al. 2018)."""
    bf16_fallback: bool = True
    """Where the training device has no native bf16 (a CPU without AVX-512: oneDNN emulates it, and the update gets
    ~8× slower, ``scripts/bench_train.py``), run the update in fp32 even if ``runner.algorithm.use_mixed_precision``
    asks for bf16; the run's ``config.yaml`` records what ran. False: always as asked."""
    eval_episodes: int = 1000
    """Episodes of the final evaluation on the coal ParallelEnv (0 skips it)."""
    eval_seed: int = 10_000
    """Seed of the first evaluation episode."""
    eval_safety_filter: bool = True
    """Also evaluate the policy behind the safety filter (:mod:`marl_arms.safety.filter`); ``eval.json`` gets it as
    ``with_safety_filter``."""
    env: dict[str, Any] = field(default_factory=dict)
    """Environment fields (:class:`marl_arms.config.EnvConfig`)."""
    runner: dict[str, Any] = field(default_factory=dict)
    """rsl-rl-lib's train config for ``OnPolicyRunner``."""

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        """Builds and validates a config; unknown keys and wrong types are errors naming the key.

        Retired keys (:mod:`marl_arms.retired`) at their off-value are dropped, at any other value refused."""
        values = retire(values)
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"unknown train config key(s) {unknown}; allowed keys: {sorted(known)}")
        defaults = cls()
        for key, value in values.items():
            _check_type(key, value, getattr(defaults, key))
        config = cls(**copy.deepcopy(values))
        config.validate()
        return config

    @classmethod
    def from_yaml(cls, path: str) -> TrainConfig:
        """Reads a YAML config file."""
        with open(path, encoding="utf-8") as handle:
            values = yaml.safe_load(handle) or {}
        if not isinstance(values, dict):
            raise ValueError(f"{path}: a config file must hold a mapping, got {type(values).__name__}")
        return cls.from_dict(values)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (what the run folder's ``config.yaml`` holds)."""
        return copy.deepcopy(dataclasses.asdict(self))

    def env_config(self) -> EnvConfig:
        """The validated environment config."""
        return EnvConfig.from_dict(self.env)

    def validate(self) -> None:
        """Raises ``ValueError`` naming the first bad value."""
        if self.trainer not in TRAINERS:
            raise ValueError(f"trainer must be one of {list(TRAINERS)}, got {self.trainer!r}")
        if self.collision_backend not in ("torch", "coal"):
            raise ValueError(f"collision_backend must be 'torch' or 'coal', got {self.collision_backend!r}")
        for key in ("num_envs", "iterations"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be >= 1, got {getattr(self, key)!r}")
        if self.torch_threads < 0:
            raise ValueError(f"torch_threads must be >= 0 (0: torch's default), got {self.torch_threads!r}")
        if self.time_limit_minutes < 0:
            raise ValueError(f"time_limit_minutes must be >= 0, got {self.time_limit_minutes!r}")
        if self.eval_episodes < 0:
            raise ValueError(f"eval_episodes must be >= 0, got {self.eval_episodes!r}")
        check_close_starts(self.env_config(), self.close_start_share, self.close_start_clearance)
        check_residual(self.residual_base, self.residual_scale)
        if self.residual_base is not None and self.trainer == "joint":
            raise ValueError(f"residual_base={self.residual_base!r} needs a multi-agent trainer (one agent per arm), "
                             f"got trainer='joint'; set residual_base: null")
        check_safety_filter(self.safety_filter_margin)
        check_training_filter(self.safety_filter_margin if self.train_safety_filter else None,
                              self.safety_filter_weight)
        validate_runner(self.runner)
        self._check_shield_distillation()

    def _check_shield_distillation(self) -> None:
        """An algorithm that learns from the in-the-loop filter (``needs_training_filter``) needs it in the loop."""
        name = self.runner["algorithm"]["class_name"]
        if not getattr(resolve_callable(name), "needs_training_filter", False):
            return
        if not self.train_safety_filter:
            raise ValueError(f"runner.algorithm.class_name {name} needs the safety filter in the training loop: set "
                             f"train_safety_filter: true (got false)")
        fast, mode = self.runner["algorithm"].get("shield_margin_fast"), self.env.get("action_mode", "delta")
        if fast is not None and mode == "absolute":
            raise ValueError(f"runner.algorithm.shield_margin_fast={fast!r} scales the margin with the speed asked "
                             "for, and absolute actions are positions: use env.action_mode 'delta' or 'task', or "
                             "shield_margin_fast: null")


def retire(values: dict[str, Any]) -> dict[str, Any]:
    """A copy of a train-config dict without the retired keys at their off-value (top level, ``env`` and
    ``runner.algorithm``); raises ``ValueError`` naming a retired key at any other value."""
    out = drop_retired(values, RETIRED_TRAIN, "")
    if isinstance(out.get("env"), dict):
        out["env"] = drop_retired_env(out["env"])
    runner = out.get("runner")
    if isinstance(runner, dict) and isinstance(runner.get("algorithm"), dict):
        out["runner"] = {**runner, "algorithm": drop_retired(runner["algorithm"], RETIRED_ALGORITHM,
                                                             "runner.algorithm.")}
    return out


def _check_type(key: str, value: Any, default: Any) -> None:
    """Raises when ``value`` is not of the kind of ``default`` (ints are accepted for floats)."""
    if default is None or value is None and default is None:
        return
    if isinstance(default, bool) or isinstance(value, bool):
        ok = isinstance(value, bool) and isinstance(default, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and math.isfinite(value)
    elif isinstance(default, (list, tuple)):
        ok = isinstance(value, (list, tuple))
    else:
        ok = isinstance(value, type(default))
    if not ok:
        kind = "list" if isinstance(default, (list, tuple)) else type(default).__name__
        raise ValueError(f"{key} must be of type {kind}, got {value!r} ({type(value).__name__})")


def constructor_parameters(cls: type) -> dict[str, inspect.Parameter]:
    """The keyword parameters of ``cls(...)``: its ``__init__``'s, and its bases' where it passes ``**kwargs`` on."""
    params: dict[str, inspect.Parameter] = {}
    for klass in cls.__mro__:
        if klass is object or "__init__" not in vars(klass):
            continue
        own = inspect.signature(klass.__init__).parameters
        named = {k: v for k, v in own.items() if v.kind not in (v.VAR_KEYWORD, v.VAR_POSITIONAL)}
        params.update({k: v for k, v in named.items() if k not in params})
        if not any(v.kind is v.VAR_KEYWORD for v in own.values()):
            break
    return params


def _check_component(path: str, spec: Any, kind: str) -> None:
    """Checks a ``{class_name: ..., **kwargs}`` dict against the named class's constructor."""
    if not isinstance(spec, dict) or "class_name" not in spec:
        raise ValueError(f"runner.{path} must be a mapping with a 'class_name', got {spec!r}")
    try:
        cls = resolve_callable(spec["class_name"])
    except Exception as exc:  # noqa: BLE001 - rsl-rl raises several kinds
        raise ValueError(f"runner.{path}.class_name: cannot resolve {spec['class_name']!r} ({exc})") from exc
    params = constructor_parameters(cls)
    allowed = set(params) - RUNNER_INTERNAL[kind]
    for key, value in spec.items():
        if key == "class_name":
            continue
        if key not in allowed:
            raise ValueError(f"runner.{path}: unknown key {key!r} for {spec['class_name']}; allowed: {sorted(allowed)}")
        default = params[key].default
        if default is not inspect.Parameter.empty:
            _check_type(f"runner.{path}.{key}", value, default)
    if hasattr(cls, "check_config"):  # value checks of the class's own (e.g. PPOLagrangian's λ settings)
        cls.check_config(spec)
    if kind == "model" and spec.get("distribution_cfg") is not None:
        _check_component(f"{path}.distribution_cfg", spec["distribution_cfg"], "distribution")


RUNNER_INTERNAL["distribution"] = {"self", "output_dim"}


def validate_runner(runner: dict[str, Any]) -> None:
    """Checks rsl-rl's train config dict (keys and types) without building anything."""
    unknown = sorted(set(runner) - RUNNER_KEYS)
    if unknown:
        raise ValueError(f"unknown runner key(s) {unknown}; allowed: {sorted(RUNNER_KEYS)}")
    for key in ("num_steps_per_env", "save_interval"):
        if key in runner and (not isinstance(runner[key], int) or isinstance(runner[key], bool) or runner[key] < 1):
            raise ValueError(f"runner.{key} must be an integer >= 1, got {runner[key]!r}")
    for key in ("algorithm", "actor", "critic"):
        if key not in runner:
            raise ValueError(f"runner.{key} is required")
    _check_component("algorithm", runner["algorithm"], "algorithm")
    _check_component("actor", runner["actor"], "model")
    _check_component("critic", runner["critic"], "model")


def apply_overrides(values: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Applies ``key.sub=value`` overrides (values parsed as YAML) to a nested dict copy.

    Raises:
        ValueError: for a malformed override or a path through a non-mapping.
    """
    out = copy.deepcopy(values)
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"--set expects key=value, got {item!r}")
        key, raw = item.split("=", 1)
        parts = key.strip().split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"--set {key}: {part!r} is not a mapping")
        node[parts[-1]] = _parse_value(raw)
    return out


def _parse_value(raw: str) -> Any:
    """YAML value of ``raw``; numbers YAML 1.1 reads as strings (``3e-4``) become floats."""
    value = yaml.safe_load(raw)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value
