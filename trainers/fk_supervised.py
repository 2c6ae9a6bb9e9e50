"""The paper's method (sections II-III): a feed-forward network trained through differentiable forward kinematics.

The network maps both targets ``(C1, C2)`` (6 linear inputs, world metres) through 6 hidden ReLU layers of 1,024
units to both arms' joint angles (14 linear outputs). Training needs no angle labels: the predicted angles go
through FK (:func:`marl_arms.robot.kinematics.forward_kinematics`, torch, differentiable) and the loss is the distance
of the resulting end effectors to the targets. Two variants share data, network and budget:

``faithful`` — exactly the paper's loss, per sample
    ``1e5 · (|p1 - C1| + |p2 - C2|) + 1000 · [collision or joint outside Table 1's range]``,
    distances in hundredths of a millimetre (metres · 1e5), a collision being clearance or a self distance below D;
    the batch loss is its mean. Linear outputs, constant learning rate (Keras' Adam default 1e-3).
    **The fine of 1,000 is a constant on a set of samples: its derivative with respect to the weights is zero
    almost everywhere** (the indicator is piecewise constant), so it only shifts the reported loss and teaches the
    network nothing about collisions or limits; any decline of the fined share comes from the distance term alone
    (exact targets come from within-limit, mostly free angles).

``improved`` — the outputs are squashed into the joint ranges, ``q = lo + (hi - lo) · sigmoid(z)`` (limits can
    no longer be violated), the constant fine is replaced by a differentiable clearance hinge
    ``hinge_weight · (relu(D + m - clearance) + Σ relu(D + m - self distance))`` in the same units as the distance,
    and the learning rate follows a cosine decay to ``min_lr_ratio`` of its start.

Both report the same per-epoch metrics on the training set (aggregated over the epoch's batches, as Keras does) and
on the validation set (a full pass after the epoch): the optimised ``loss``, the paper's ``paper_loss`` (equal to
``loss`` for ``faithful``), the paper's ``accuracy`` (Fig. 7, see :mod:`trainers.fk_supervised_data`), the shares of
fined / colliding / limit-violating samples and the position error in mm (mean, median, p95).

:class:`FKSupervisedConfig` maps one-to-one onto ``configs/fk_supervised*.yaml``; :func:`load_fk_policy` turns a saved
model into a one-shot controller ``targets (N, 2, 3) -> q (N, 2, 7)``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from marl_arms.config import EnvConfig
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, NUM_JOINTS
from trainers.fk_supervised_data import BatchGeometry, FKDataset, FKTargetGeometry, make_dataset

VARIANTS = ("faithful", "improved")
MODEL_FORMAT = "marl_arms.fk_supervised/1"


@dataclass
class FKSupervisedConfig:
    """Every setting of the differentiable-FK training; the defaults are the paper's sizes."""

    variant: str = "faithful"
    """``faithful`` (the paper's loss as written) or ``improved`` (squashed outputs, hinge, cosine schedule)."""
    train_size: int = 1_000_000
    """L, training pairs."""
    val_size: int = 100_000
    """V, validation pairs."""
    hidden_layers: int = 6
    """Hidden ReLU layers."""
    hidden_units: int = 1024
    """Units per hidden layer."""
    batch_size: int = 1000
    """Samples per gradient step."""
    epochs: int = 25
    """Passes over the training set."""
    learning_rate: float = 1e-3
    """Adam's learning rate (Keras' default)."""
    distance_scale: float = 1e5
    """Loss units per metre of end-effector distance (1e5: hundredths of a millimetre)."""
    collision_penalty: float = 1000.0
    """The paper's fine per colliding or limit-violating sample (loss units)."""
    hinge_weight: float = 5.0
    """improved: weight of the clearance hinge (metres of hinge -> metres of distance)."""
    hinge_margin: float = 0.01
    """improved: clearance sought above D (m)."""
    min_lr_ratio: float = 0.1
    """improved: final learning rate of the cosine decay as a share of ``learning_rate``."""
    filter_collisions: bool = False
    """Keep only collision-free source angles in the data (the paper keeps all)."""
    eval_batch_size: int = 10_000
    """Samples per validation forward pass."""
    seed: int = 0
    """Seed of the data (train: seed, validation: seed + 1) and of the network's initialisation."""
    device: str = "cpu"
    """Torch device."""
    env: dict = field(default_factory=dict)
    """Overrides of :class:`marl_arms.config.EnvConfig` (base poses, link radii, collision threshold)."""

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> FKSupervisedConfig:
        """Builds a validated config; unknown keys and wrong types are errors naming the key."""
        values = dict(values or {})
        defaults = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(defaults))
        if unknown:
            raise ValueError(f"unknown fk_supervised config key(s) {unknown}; allowed keys: {sorted(defaults)}")
        for key, value in values.items():
            _check_type(key, value, _default(defaults[key]))
        config = cls(**values)
        config.validate()
        return config

    def validate(self) -> None:
        """Raises ``ValueError`` naming the first bad value."""
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {list(VARIANTS)}, got {self.variant!r}")
        for key in ("train_size", "val_size", "hidden_layers", "hidden_units", "batch_size", "epochs",
                    "eval_batch_size"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be >= 1, got {getattr(self, key)!r}")
        for key in ("learning_rate", "distance_scale"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key} must be > 0, got {getattr(self, key)!r}")
        if not 0.0 <= self.min_lr_ratio <= 1.0:
            raise ValueError(f"min_lr_ratio must be in [0, 1], got {self.min_lr_ratio!r}")
        self.env_config()

    def env_config(self) -> EnvConfig:
        """The validated environment config the data and collisions use."""
        return EnvConfig.from_dict(self.env)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (YAML- and ``torch.load(weights_only=True)``-safe)."""
        return dataclasses.asdict(self)


def _default(f: dataclasses.Field) -> Any:
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _check_type(key: str, value: Any, default: Any) -> None:
    """Accepts ``value`` when it has the type of ``default`` (an int where a float is expected)."""
    expected = type(default)
    ok = isinstance(value, expected) and not (expected is not bool and isinstance(value, bool))
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        ok = True
    if not ok:
        raise ValueError(f"fk_supervised config key {key!r} must be of type {expected.__name__}, got {value!r}")


# ---------------------------------------------------------------------------------------------------- network
class FKNet(nn.Module):
    """6 linear inputs -> ``hidden_layers`` x ``hidden_units`` ReLU -> 14 outputs (optionally squashed).

    Args:
        hidden_layers: Number of hidden layers.
        hidden_units: Units per hidden layer.
        squash: Map outputs into the joint ranges with ``lo + (hi - lo) · sigmoid(z)`` (else linear).
    """

    def __init__(self, hidden_layers: int = 6, hidden_units: int = 1024, squash: bool = False) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = 6
        for _ in range(hidden_layers):
            layers += [nn.Linear(width, hidden_units), nn.ReLU()]
            width = hidden_units
        layers.append(nn.Linear(width, 2 * NUM_JOINTS))
        self.mlp = nn.Sequential(*layers)
        self.squash = squash
        self.register_buffer("lower", torch.as_tensor(JOINT_LOWER, dtype=torch.float32))
        self.register_buffer("upper", torch.as_tensor(JOINT_UPPER, dtype=torch.float32))

    def forward(self, targets: torch.Tensor) -> torch.Tensor:
        """Joint angles of both arms. Shapes: targets (n, 2, 3) -> q (n, 2, 7) (rad)."""
        z = self.mlp(targets.reshape(-1, 6)).reshape(-1, 2, NUM_JOINTS)
        if self.squash:
            return self.lower + (self.upper - self.lower) * torch.sigmoid(z)
        return z


def build_model(config: FKSupervisedConfig) -> FKNet:
    """The network of ``config`` (squashed outputs for the improved variant)."""
    return FKNet(config.hidden_layers, config.hidden_units, squash=config.variant == "improved")


# ---------------------------------------------------------------------------------------------------- losses
def paper_loss_terms(geom: BatchGeometry, config: FKSupervisedConfig) -> torch.Tensor:
    """The paper's per-sample loss: ``scale · (d1 + d2) + penalty · [collision or limit violation]``. Shape: (n,).

    The second term is constant on the fined samples, so it contributes nothing to the gradient.
    """
    return config.distance_scale * geom.distance.sum(-1) + config.collision_penalty * geom.invalid.to(
        geom.distance.dtype)


def improved_loss_terms(geom: BatchGeometry, config: FKSupervisedConfig, threshold: float) -> torch.Tensor:
    """Per-sample ``scale · (d1 + d2 + w · hinge)`` with the differentiable clearance hinge. Shape: (n,)."""
    bound = threshold + config.hinge_margin
    hinge = torch.relu(bound - geom.clearance) + torch.relu(bound - geom.self_distance).sum(-1)
    return config.distance_scale * (geom.distance.sum(-1) + config.hinge_weight * hinge)


def loss_terms(geom: BatchGeometry, config: FKSupervisedConfig, threshold: float) -> torch.Tensor:
    """The optimised per-sample loss of ``config.variant``. Shape: (n,)."""
    if config.variant == "faithful":
        return paper_loss_terms(geom, config)
    return improved_loss_terms(geom, config, threshold)


# ---------------------------------------------------------------------------------------------------- metrics
class MetricAccumulator:
    """Sums per-sample quantities over batches and reports the epoch's metrics."""

    def __init__(self) -> None:
        self.n = 0
        self.sums: dict[str, float] = {}
        self.errors: list[torch.Tensor] = []

    def add(self, geom: BatchGeometry, loss: torch.Tensor, paper_loss: torch.Tensor) -> None:
        """Adds a batch (per-sample losses of shape (n,))."""
        values = {"loss": loss, "paper_loss": paper_loss, "accuracy": geom.accuracy.mean(-1),
                  "invalid_share": geom.invalid, "collision_share": geom.collides,
                  "limit_share": geom.out_of_limits}
        for key, v in values.items():
            self.sums[key] = self.sums.get(key, 0.0) + float(v.detach().to(torch.float64).sum())
        self.errors.append(geom.distance.detach().flatten().cpu())
        self.n += loss.shape[0]

    def result(self) -> dict[str, float]:
        """Means over samples; position errors over arms and samples in mm."""
        out = {key: total / self.n for key, total in self.sums.items()}
        err = torch.cat(self.errors).to(torch.float64) * 1e3
        out["pos_err_mean_mm"] = float(err.mean())
        out["pos_err_median_mm"] = float(err.median())
        out["pos_err_p95_mm"] = float(torch.quantile(err, 0.95)) if err.numel() <= 16_000_000 else float("nan")
        return out


def evaluate(model: FKNet, data: FKDataset, geometry: FKTargetGeometry, config: FKSupervisedConfig
             ) -> dict[str, float]:
    """Metrics of ``model`` on ``data`` (no gradients).

    Besides the raw outputs' metrics, ``exec_*`` keys give those of the angles clipped into the joint ranges: what a
    one-shot controller actually executes in the environment (which clips), so a faithful network cannot score by
    leaving the ranges.
    """
    acc, executed = MetricAccumulator(), MetricAccumulator()
    model.eval()
    with torch.no_grad():
        for start in range(0, len(data), config.eval_batch_size):
            targets = data.targets[start:start + config.eval_batch_size]
            q = model(targets)
            geom = geometry.evaluate(q, targets)
            acc.add(geom, loss_terms(geom, config, geometry.threshold), paper_loss_terms(geom, config))
            geom = geometry.evaluate(torch.minimum(torch.maximum(q, geometry.lower), geometry.upper), targets)
            executed.add(geom, loss_terms(geom, config, geometry.threshold), paper_loss_terms(geom, config))
    out = acc.result()
    keep = ("paper_loss", "accuracy", "invalid_share", "collision_share", "pos_err_mean_mm", "pos_err_median_mm",
            "pos_err_p95_mm")
    out.update({f"exec_{k}": v for k, v in executed.result().items() if k in keep})
    return out


# ---------------------------------------------------------------------------------------------------- training
@dataclass
class TrainResult:
    """A trained network and its per-epoch history (one dict per epoch, ``train_*`` and ``val_*`` keys)."""

    model: FKNet
    history: list[dict[str, float]]
    config: FKSupervisedConfig


def _scheduler(optimizer: torch.optim.Optimizer, config: FKSupervisedConfig, steps: int):
    """Cosine decay per step for ``improved``; ``None`` (constant) for ``faithful``."""
    if config.variant == "faithful":
        return None
    floor = config.min_lr_ratio

    def factor(step: int) -> float:
        return floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * min(step, steps) / steps))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)


def train_epoch(model: FKNet, data: FKDataset, geometry: FKTargetGeometry, config: FKSupervisedConfig,
                optimizer: torch.optim.Optimizer, scheduler, generator: torch.Generator) -> dict[str, float]:
    """One shuffled pass over ``data``; returns the metrics aggregated over its batches."""
    acc = MetricAccumulator()
    model.train()
    order = torch.randperm(len(data), generator=generator).to(data.targets.device)
    for start in range(0, len(data), config.batch_size):
        targets = data.targets[order[start:start + config.batch_size]]
        geom = geometry.evaluate(model(targets), targets)
        loss = loss_terms(geom, config, geometry.threshold)
        optimizer.zero_grad(set_to_none=True)
        loss.mean().backward()
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        acc.add(geom, loss, paper_loss_terms(geom, config))
    return acc.result()


def train(config: FKSupervisedConfig, callback: Callable[[dict[str, float], FKNet], None] | None = None
          ) -> TrainResult:
    """Generates the data (step 2), trains for ``config.epochs`` (step 3), validates after each epoch (step 4).

    Args:
        config: The training config.
        callback: Called after each epoch with the epoch's record and the model (logging, checkpoints).

    Returns:
        The trained model and its history.
    """
    torch.manual_seed(config.seed)
    geometry = FKTargetGeometry(config.env_config(), config.device)
    train_set = make_dataset(config.train_size, geometry, config.seed, config.filter_collisions)
    val_set = make_dataset(config.val_size, geometry, config.seed + 1, config.filter_collisions)
    model = build_model(config).to(config.device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    steps = config.epochs * math.ceil(config.train_size / config.batch_size)
    scheduler, generator = _scheduler(optimizer, config, steps), torch.Generator().manual_seed(config.seed)
    history = []
    for epoch in range(1, config.epochs + 1):
        start = time.perf_counter()
        record: dict[str, float] = {"epoch": epoch}
        record.update(_prefixed("train", train_epoch(model, train_set, geometry, config, optimizer, scheduler,
                                                      generator)))
        record.update(_prefixed("val", evaluate(model, val_set, geometry, config)))
        record["lr"] = optimizer.param_groups[0]["lr"]
        record["epoch_seconds"] = time.perf_counter() - start
        history.append(record)
        if callback is not None:
            callback(record, model)
    return TrainResult(model, history, config)


def _prefixed(prefix: str, metrics: dict[str, float]) -> dict[str, float]:
    return {f"{prefix}_{key}": value for key, value in metrics.items()}


# ---------------------------------------------------------------------------------------------------- files
def save_model(path: str | os.PathLike, model: FKNet, config: FKSupervisedConfig) -> None:
    """Writes ``{"format", "state_dict", "config"}`` atomically (tmp file + ``os.replace``)."""
    tmp = f"{os.fspath(path)}.tmp"
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    torch.save({"format": MODEL_FORMAT, "state_dict": state, "config": config.to_dict()}, tmp)
    os.replace(tmp, path)


def load_model(path: str | os.PathLike, device: str = "cpu") -> tuple[FKNet, FKSupervisedConfig]:
    """Loads a file written by :func:`save_model` with ``torch.load(weights_only=True)``."""
    blob = torch.load(path, map_location=device, weights_only=True)
    if blob.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path}: not an fk_supervised model file (format {blob.get('format')!r})")
    config = FKSupervisedConfig.from_dict(blob["config"])
    model = build_model(config).to(device)
    model.load_state_dict(blob["state_dict"])
    return model.eval(), config


class FKPolicy:
    """One-shot controller: targets of both arms -> joint angles (the paper's control mode).

    Args:
        model: A trained network.
        config: Its training config (``env_config()`` gives the base poses it was trained for).
        clip: Clip the predicted angles into Table 1's ranges (the faithful variant's outputs may leave them).
    """

    def __init__(self, model: FKNet, config: FKSupervisedConfig, clip: bool = True) -> None:
        self.model, self.config, self.clip = model, config, clip
        self.device = next(model.parameters()).device

    @property
    def env_config(self) -> EnvConfig:
        """The environment (base poses, radii, D) the network was trained for."""
        return self.config.env_config()

    def __call__(self, targets: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """Predicted angles. Shapes: targets (N, 2, 3) or (2, 3) world m -> q (N, 2, 7) or (2, 7) rad.

        numpy in -> numpy float64 out; torch in -> torch out (input's dtype and device).
        """
        is_numpy = not isinstance(targets, torch.Tensor)
        x = torch.as_tensor(np.asarray(targets) if is_numpy else targets)
        single = x.dim() == 2
        with torch.no_grad():
            q = self.model(x.reshape(-1, 2, 3).to(self.device, torch.float32))
            if self.clip:
                q = torch.minimum(torch.maximum(q, self.model.lower), self.model.upper)
        q = q[0] if single else q
        if is_numpy:
            return q.cpu().numpy().astype(np.float64)
        return q.to(x.device, x.dtype if x.is_floating_point() else torch.float32)


def load_fk_policy(path: str | os.PathLike, device: str = "cpu", clip: bool = True) -> FKPolicy:
    """A trained model file -> a callable ``targets (N, 2, 3) -> q (N, 2, 7)``; see :class:`FKPolicy`."""
    model, config = load_model(path, device)
    return FKPolicy(model, config, clip)
