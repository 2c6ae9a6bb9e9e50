"""Training configuration: one dataclass whose fields map one-to-one onto a run's ``config.yaml``.

Its defaults are the base preset (MAPPO on reach); the presets of ``configs/`` state only what differs from it
(:mod:`trainers.presets`), and ``docs/configuration.md`` is generated from the field docstrings below.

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
from marl_arms.robot.geometry import check_backend
from marl_arms.safety.safe_motion import check_safety_filter
from trainers.registry import CENTRAL, PPO, spec

RUNNER_KEYS = {"num_steps_per_env", "save_interval", "obs_groups", "logger", "check_for_nan", "algorithm", "actor",
               "critic", "run_name", "torch_compile_mode"}
RUNNER_INTERNAL = {"algorithm": {"actor", "critic", "storage", "device", "multi_gpu_cfg", "self"},
                   "model": {"self", "obs", "obs_groups", "obs_set", "output_dim"}}


@dataclass
class ResetConfig:
    """The training env's episode starts beyond ρ0 (``BatchedDualArmEnv``'s close-start curriculum)."""

    close_start_share: float = 0.3
    """Training curriculum (reach): share of episodes started with the arms close (see ``BatchedDualArmEnv``)."""
    close_start_clearance: float = 0.1
    """Largest inter-arm clearance of a close start (m)."""


@dataclass
class SafetyFilterConfig:
    """The safety filter (:mod:`marl_arms.safety`): its margin, and whether it runs in the training loop."""

    margin: float = 0.003
    """``safety_filter_margin``: the clearance the safety filter keeps above D (m), in the loop and in the filtered
    evaluation."""
    in_loop: bool = True
    """The safety filter in the batched env's training loop, so no training step goes below D and the policy learns
    around the filter it is deployed with."""
    weight: float = -5.0
    """Reward weight of the share of motion the safety filter in the loop took away (shared by both agents; 0: no
    penalty)."""


@dataclass
class ResidualConfig:
    """Residual policy learning (:mod:`marl_arms.control.residual`; Silver et al. 2018): the agents' actions are
    added to a classical controller's. Multi-agent trainers only."""

    base: str = "tracker"
    """The classical controller (``tracker``: :mod:`marl_arms.control.tracker`)."""
    scale: float = 0.5
    """Weight of the residual action: the env gets ``clip(base + scale · a, -1, 1)``."""
    zero_init: bool = False
    """Start the actor's mean output layer at zero, so the first policy is the classical controller itself (plus
    exploration noise)."""


@dataclass
class EvalConfig:
    """The evaluation after training, on the coal ParallelEnv (the referee)."""

    episodes: int = 1000
    """Episodes of the final evaluation (0 skips it)."""
    seed: int = 10_000
    """Seed of the first evaluation episode."""
    safety_filter: bool = True
    """Also evaluate the policy behind the safety filter (:mod:`marl_arms.safety.filter`); ``eval.json`` gets it as
    ``with_safety_filter``."""


SECTIONS = {"reset": ResetConfig, "safety_filter": SafetyFilterConfig, "residual": ResidualConfig, "eval": EvalConfig}
"""The sub-configs of :class:`TrainConfig` (``residual`` may be null)."""

FLAT_KEYS = {
    "close_start_share": ("reset", "close_start_share"), "close_start_clearance": ("reset", "close_start_clearance"),
    "train_safety_filter": ("safety_filter", "in_loop"), "safety_filter_margin": ("safety_filter", "margin"),
    "safety_filter_weight": ("safety_filter", "weight"), "residual_base": ("residual", "base"),
    "residual_scale": ("residual", "scale"), "residual_zero_init": ("residual", "zero_init"),
    "eval_episodes": ("eval", "episodes"), "eval_seed": ("eval", "seed"),
    "eval_safety_filter": ("eval", "safety_filter"),
}
"""The flat keys of configs written before the sub-configs (every committed run record, release and quoted
``--set`` command) -> where they live now; :meth:`TrainConfig.from_dict` accepts them."""


@dataclass
class TrainConfig:
    """Everything one training run needs: the run's settings, then the sub-configs, ``env`` and rsl-rl's ``runner``."""

    trainer: str = "mappo"
    """``mappo`` (centralised critic), ``ippo`` (local critic), ``joint`` (one policy for all 14 joints) or
    ``mappo_lagrangian`` / ``ippo_lagrangian`` (MAPPO / IPPO with a shared safety cost, a cost critic, a learned λ)
    or ``mappo_shield`` (MAPPO with the safety filter in the loop and shield distillation,
    :mod:`trainers.ppo_shield`; the main job's). Its identity: :mod:`trainers.registry`."""
    seed: int = 0
    """Seed of the env, the networks and PPO's sampling (rank r of a multi-GPU run uses seed + r)."""
    device: str = "cpu"
    """``cpu`` or ``cuda[:k]`` for the batched env and the networks."""
    num_envs: int = 1024
    """Parallel environments (each holds both arms)."""
    iterations: int = 1500
    """PPO iterations (each collects ``num_steps_per_env`` steps of every env)."""
    time_limit_minutes: float = 13.0
    """Stop learning after the iteration that crosses this wall-clock budget (0: no limit); checkpoint kept."""
    collision_backend: str = "torch"
    """Batched env's distance kernel during training: ``torch`` (closed form) or ``coal``."""
    compile_env: bool = True
    """``torch.compile`` the batched env's step (torch backend; the first step compiles for tens of seconds)."""
    torch_threads: int = 0
    """Torch's intra-op threads for training (0: torch's default, one per core); the evaluation uses 1."""
    bf16_fallback: bool = True
    """Where the training device has no native bf16 (a CPU without AVX-512: oneDNN emulates it, several times slower,
    ``python -m benchmarks.bench_train``), run the update in fp32 even if ``runner.algorithm.use_mixed_precision``
    asks for bf16; the run's ``config.yaml`` records what ran. False: always as asked."""
    reset: ResetConfig = field(default_factory=ResetConfig)
    """Episode starts of the training env (:class:`ResetConfig`)."""
    safety_filter: SafetyFilterConfig = field(default_factory=SafetyFilterConfig)
    """The safety filter (:class:`SafetyFilterConfig`)."""
    residual: ResidualConfig | None = None
    """Residual policy learning (:class:`ResidualConfig`), or null: the actions are the env's own."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """The final evaluation (:class:`EvalConfig`)."""
    env: dict[str, Any] = field(default_factory=lambda: EnvConfig().to_dict())
    """Environment fields (:class:`marl_arms.config.EnvConfig`)."""
    runner: dict[str, Any] = field(default_factory=lambda: base_runner())
    """rsl-rl-lib's train config for ``OnPolicyRunner`` (:func:`base_runner`)."""

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        """Builds and validates a config; unknown keys and wrong types are errors naming the key.

        Retired keys (:mod:`marl_arms.retired`) at their off-value are dropped, at any other value refused; the flat
        keys of older configs (:data:`FLAT_KEYS`) go into their sub-configs."""
        values = nest_flat_keys(retire(values))
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown train config key(s) {unknown}; allowed keys: {sorted(known)}")
        defaults = cls()
        kwargs = {}
        for key, value in copy.deepcopy(values).items():
            if key in SECTIONS:
                kwargs[key] = _section(key, value)
            else:
                _check_type(key, value, getattr(defaults, key))
                kwargs[key] = value
        config = cls(**kwargs)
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

    @property
    def in_loop_margin(self) -> float | None:
        """The safety filter's margin when it runs in the training loop, else None (the batched env's
        ``safety_filter_margin``)."""
        return self.safety_filter.margin if self.safety_filter.in_loop else None

    def validate(self) -> None:
        """Raises ``ValueError`` naming the first bad value."""
        row = spec(self.trainer)
        check_backend(self.collision_backend)
        for key in ("num_envs", "iterations"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be >= 1, got {getattr(self, key)!r}")
        if self.torch_threads < 0:
            raise ValueError(f"torch_threads must be >= 0 (0: torch's default), got {self.torch_threads!r}")
        if self.time_limit_minutes < 0:
            raise ValueError(f"time_limit_minutes must be >= 0, got {self.time_limit_minutes!r}")
        if self.eval.episodes < 0:
            raise ValueError(f"eval.episodes must be >= 0, got {self.eval.episodes!r}")
        check_close_starts(self.env_config(), self.reset.close_start_share, self.reset.close_start_clearance)
        if self.residual is not None:
            check_residual(self.residual.base, self.residual.scale)
            if self.trainer == "joint":
                raise ValueError(f"residual.base={self.residual.base!r} needs a multi-agent trainer (one agent per "
                                 "arm), got trainer='joint'; set residual: null")
        check_safety_filter(self.safety_filter.margin)
        if self.safety_filter.weight and not self.safety_filter.in_loop:
            raise ValueError(f"safety_filter.weight={self.safety_filter.weight!r} needs the safety filter in the loop: "
                             "set safety_filter.in_loop: true, or safety_filter.weight: 0")
        check_training_filter(self.in_loop_margin, self.safety_filter.weight)
        self._check_dynamics()
        validate_runner(self.runner)
        if self.runner.get("obs_groups") != row.obs_groups:
            raise ValueError(f"runner.obs_groups of trainer {self.trainer!r} must be {row.obs_groups} (what the "
                             f"trainer is, trainers/registry.py), got {self.runner.get('obs_groups')!r}")
        self._check_shield_distillation()

    def _check_dynamics(self) -> None:
        """``env.dynamics: torque`` has no safety filter (a one-step kinematic projection), in the loop or in the
        final evaluation (``configs/dynamics/torque.yaml`` turns both off)."""
        if self.env.get("dynamics", "kinematic") == "kinematic":
            return
        for key, on in (("safety_filter.in_loop", self.safety_filter.in_loop),
                        ("eval.safety_filter", self.eval.safety_filter)):
            if on:
                raise ValueError(f"env.dynamics={self.env['dynamics']!r} has no safety filter (it projects one "
                                 f"kinematic step): set {key}: false (got true), e.g. --config "
                                 "configs/dynamics/torque.yaml")

    def _check_shield_distillation(self) -> None:
        """An algorithm that learns from the in-the-loop filter (``needs_training_filter``) needs it in the loop."""
        name = self.runner["algorithm"]["class_name"]
        if not getattr(resolve_callable(name), "needs_training_filter", False):
            return
        if not self.safety_filter.in_loop:
            raise ValueError(f"runner.algorithm.class_name {name} needs the safety filter in the training loop: set "
                             f"safety_filter.in_loop: true (got false)")
        fast, mode = self.runner["algorithm"].get("shield_margin_fast"), self.env.get("action_mode", "delta")
        if fast is not None and mode == "absolute":
            raise ValueError(f"runner.algorithm.shield_margin_fast={fast!r} scales the margin with the speed asked "
                             "for, and absolute actions are positions: use env.action_mode 'delta' or 'task', or "
                             "shield_margin_fast: null")


def _model(stochastic: bool) -> dict[str, Any]:
    """rsl-rl's ``MLPModel`` settings of the actor (``stochastic``: with its Gaussian) or the critic."""
    model: dict[str, Any] = {"class_name": "MLPModel", "hidden_dims": [128, 128], "activation": "elu",
                             "obs_normalization": True}
    if stochastic:
        model["distribution_cfg"] = {"class_name": "GaussianDistribution", "init_std": 0.6, "std_type": "log"}
    return model


def base_runner() -> dict[str, Any]:
    """rsl-rl-lib's train config of the base preset (MAPPO): PPO with 24 steps per env and iteration, 5 epochs of
    4 mini-batches, an adaptive learning rate, bf16 autocast of the update (``use_mixed_precision``) and
    ``torch.compile`` of the networks; one ``[128, 128]`` ELU MLP actor and critic with observation normalisation.
    Every trainer shares these sizes and PPO settings (the comparison is fair); what each trainer changes is its
    preset in ``configs/``."""
    return {
        "num_steps_per_env": 24,
        "save_interval": 25,
        "obs_groups": copy.deepcopy(CENTRAL),
        "logger": "tensorboard",
        "check_for_nan": True,
        "torch_compile_mode": "max-autotune-no-cudagraphs",
        "algorithm": {
            "class_name": PPO,
            "num_learning_epochs": 5,
            "num_mini_batches": 4,
            "clip_param": 0.2,
            "gamma": 0.99,
            "lam": 0.95,
            "value_loss_coef": 1.0,
            "entropy_coef": 0.002,
            "learning_rate": 0.001,
            "max_grad_norm": 1.0,
            "schedule": "adaptive",
            "desired_kl": 0.01,
            "use_mixed_precision": True,
        },
        "actor": _model(stochastic=True),
        "critic": _model(stochastic=False),
    }


def nest_flat_keys(values: dict[str, Any]) -> dict[str, Any]:
    """A copy of a train-config dict with the flat keys of older configs (:data:`FLAT_KEYS`) in their sub-configs
    (a flat key wins over the same key in its sub-config: it is an override such as ``--set close_start_share=0``).

    ``residual_base: null`` is ``residual: null``; ``residual_scale`` / ``residual_zero_init`` without a residual
    base are dropped at their defaults and refused otherwise (there is nothing for them to act on).

    Raises:
        ValueError: naming a flat residual key that has no residual to act on.
    """
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in values.items()}
    flat = {key: out.pop(key) for key in list(out) if key in FLAT_KEYS}
    for section in {FLAT_KEYS[key][0] for key in flat}:
        if not isinstance(out.get(section), (dict, type(None))):
            raise ValueError(f"{section} must be a mapping of its settings, got {out[section]!r}")
    if "residual_base" in flat:
        base = flat.pop("residual_base")
        out["residual"] = None if base is None else {**(out.get("residual") or {}), "base": base}
    for key, value in flat.items():
        section, name = FLAT_KEYS[key]
        if section == "residual" and out.get("residual") is None:
            if value != getattr(ResidualConfig(), name):
                raise ValueError(f"{key}={value!r} needs a residual base: set residual.base (e.g. tracker)")
            continue
        out[section] = {**(out.get(section) or {}), name: value}
    return out


def _section(name: str, values: Any) -> Any:
    """Sub-config ``name`` from its mapping (``residual`` may be null); unknown keys and wrong types name the key."""
    cls = SECTIONS[name]
    if values is None and name == "residual":
        return None
    if name == "residual" and isinstance(values, dict) and values.get("base") is None:
        raise ValueError(f"residual needs its base (e.g. residual.base: tracker), got {values!r}; residual: null "
                         "turns residual learning off")
    if not isinstance(values, dict):
        raise ValueError(f"{name} must be a mapping of {sorted(f.name for f in dataclasses.fields(cls))}, got "
                         f"{values!r}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown {name} key(s) {unknown}; allowed keys: {sorted(known)}")
    defaults = cls()
    for key, value in values.items():
        _check_type(f"{name}.{key}", value, getattr(defaults, key))
    return cls(**values)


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
            if node.get(part) is None:  # a null sub-config (e.g. residual) gets a mapping
                node[part] = {}
            node = node[part]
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
