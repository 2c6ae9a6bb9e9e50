"""One training run: build the batched env and rsl-rl runner from a :class:`TrainConfig`, learn, evaluate.

The run folder holds ``config.yaml`` (the fully resolved config), TensorBoard logs, ``model_<it>.pt`` checkpoints
(written atomically) and, after the final evaluation on the coal ParallelEnv, ``eval.json``.
"""

from __future__ import annotations

import json
import os
import random
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from marl_arms.control.residual import base_controller
from marl_arms.envs.batched_env import BatchedDualArmEnv, reuse_freed_memory
from marl_arms.evaluation.episodes import evaluate, format_table
from marl_arms.evaluation.metrics import jsonable
from marl_arms.safety.filter import evaluate_with_filter
from trainers.config import TrainConfig
from trainers.models import zero_action_head
from trainers.policy import deployed, make_controller, trainer_module
from trainers.runner import SafeOnPolicyRunner, atomic_write_text, latest_checkpoint, safe_load_checkpoint


def distributed_rank(device: str) -> tuple[int, int, str]:
    """``(world size, global rank, device)`` from torchrun's variables.

    Raises:
        ValueError: when ``WORLD_SIZE > 1`` but the device is not CUDA.
    """
    world = int(os.getenv("WORLD_SIZE", "1"))
    if world <= 1:
        return 1, 0, device
    if not device.startswith("cuda"):
        raise ValueError(f"WORLD_SIZE={world} (a torchrun launch) needs --device cuda, got device {device!r}; "
                         "unset WORLD_SIZE for a single-process CPU run")
    return world, int(os.getenv("RANK", "0")), f"cuda:{int(os.getenv('LOCAL_RANK', '0'))}"


def seed_everything(seed: int) -> None:
    """Seeds Python, numpy and torch."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


class TimeLimitReached(Exception):
    """Raised after the iteration that crossed ``time_limit_minutes``."""

    def __init__(self, iteration: int) -> None:
        super().__init__(f"time limit reached after iteration {iteration}")
        self.iteration = iteration


class ProgressPrinter:
    """One compact line per iteration (beside rsl-rl's block): env-steps, env-steps/s, reward, error, ETA.

    It also enforces the wall-clock budget: after logging the iteration that crosses ``time_limit_s`` it raises
    :class:`TimeLimitReached`.
    """

    def __init__(self, runner: SafeOnPolicyRunner, env_steps_per_iteration: int, time_limit_s: float = 0.0) -> None:
        self.runner, self.per_iteration, self.time_limit_s = runner, env_steps_per_iteration, time_limit_s
        self.start, self.done = time.time(), 0
        self._log = runner.logger.log
        runner.logger.log = self.log

    def log(self, it: int, start_it: int, total_it: int, **kwargs) -> None:
        extras = {k: float(torch.stack([torch.as_tensor(e[k]).float().mean() for e in self.runner.logger.ep_extras
                                        if k in e]).mean())
                  for k in ("Metrics/final_pos_error_mm", "Metrics/collision_rate", "Metrics/safety_filter_rate",
                            "Metrics/cost")
                  if any(k in e for e in self.runner.logger.ep_extras)}
        rewards = self.runner.logger.rewbuffer
        self._log(it=it, start_it=start_it, total_it=total_it, **kwargs)
        lagrangian = self._log_lagrangian(it)
        self.done += 1
        elapsed = time.time() - self.start
        eta = elapsed / self.done * (total_it - start_it - self.done)
        if self.time_limit_s:
            eta = min(eta, max(self.time_limit_s - elapsed, 0.0))
        env_steps = (it + 1) * self.per_iteration
        print(f"[marl_arms] it {it + 1}/{total_it}  env-steps {env_steps:,}  "
              f"{self.done * self.per_iteration / elapsed:,.0f} env-steps/s  "
              f"reward {np.mean(rewards) if rewards else float('nan'):.2f}  "
              f"final error {extras.get('Metrics/final_pos_error_mm', float('nan')):.1f} mm  "
              f"collisions {100 * extras.get('Metrics/collision_rate', float('nan')):.2f} %  "
              + (f"filter {100 * extras['Metrics/safety_filter_rate']:.2f} %  "
                 if "Metrics/safety_filter_rate" in extras else "") + lagrangian +
              f"ETA {eta / 60:.1f} min", flush=True)
        if self.time_limit_s and elapsed > self.time_limit_s and it + 1 < total_it:
            raise TimeLimitReached(it)

    def _log_lagrangian(self, it: int) -> str:
        """``Metrics/lambda`` and ``Metrics/episode_cost`` to TensorBoard for a constrained trainer; their text."""
        alg = self.runner.alg
        if not hasattr(alg, "lagrangian"):
            return ""
        writer = self.runner.logger.writer
        if writer is not None:
            writer.add_scalar("Metrics/lambda", alg.lagrangian, it)
            if np.isfinite(alg.last_episode_cost):
                writer.add_scalar("Metrics/episode_cost", alg.last_episode_cost, it)
        return f"episode cost {alg.last_episode_cost:.2f}  lambda {alg.lagrangian:.3f}  "


def native_bf16(device: str) -> bool:
    """Whether ``device`` runs bf16 matmuls natively: a CUDA GPU with bf16, or a CPU where oneDNN has bf16 kernels
    (AVX-512 and up; on an AVX2 CPU it emulates them, ~8× slower than fp32 for this update)."""
    kind = torch.device(device).type
    if kind == "cuda":
        return torch.cuda.is_bf16_supported()
    return kind != "cpu" or bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def resolve_precision(config: TrainConfig, device: str, native: bool | None = None) -> TrainConfig:
    """``config`` with rsl-rl's ``use_mixed_precision`` turned off where :attr:`TrainConfig.bf16_fallback` applies.

    Args:
        config: The train config.
        device: The training device.
        native: Whether the device has native bf16; None asks :func:`native_bf16`.

    Returns:
        ``config`` itself, or a copy with ``runner.algorithm.use_mixed_precision: false`` (and a printed note).
    """
    given = config.to_dict()
    values = fp32_fallback(given)
    if values == given or (native if native is not None else native_bf16(device)):
        return config
    print(f"[marl_arms] {device} has no native bf16 (oneDNN would emulate it, ~8x slower): the PPO update runs in "
          "fp32 (runner.algorithm.use_mixed_precision: false; --set bf16_fallback=false keeps bf16)", flush=True)
    return TrainConfig.from_dict(values)


def fp32_fallback(values: dict) -> dict:
    """A train-config dict as it runs on a device without native bf16: a copy with ``use_mixed_precision`` off where
    ``bf16_fallback`` is on (else ``values`` unchanged)."""
    algorithm = values.get("runner", {}).get("algorithm", {})
    if not (values.get("bf16_fallback", True) and algorithm.get("use_mixed_precision", False)):
        return values
    values = json.loads(json.dumps(values))
    values["runner"]["algorithm"]["use_mixed_precision"] = False
    return values


def build_runner(config: TrainConfig, run_dir: Path | None, device: str, seed: int) -> SafeOnPolicyRunner:
    """The batched env, its rsl-rl adapter and the runner for ``config``."""
    env = BatchedDualArmEnv(config.env_config(), config.num_envs, device=device,
                            collision_backend=config.collision_backend, seed=seed, compile=config.compile_env,
                            close_start_share=config.reset.close_start_share,
                            close_start_clearance=config.reset.close_start_clearance,
                            safety_filter_margin=config.in_loop_margin,
                            safety_filter_weight=config.safety_filter.weight)
    make_vec_env = trainer_module(config.trainer).make_vec_env
    if config.residual is None:
        vec_env = make_vec_env(env)
    else:  # the trainer's adapter, its actions residuals on the classical controller (multi-agent trainers only)
        vec_env = make_vec_env(env, (base_controller(config.residual.base, config.env_config()), config.residual.scale))
    runner_cfg = json.loads(json.dumps(config.runner))  # rsl-rl mutates its config: hand it a deep copy
    runner_cfg.setdefault("run_name", run_dir.name if run_dir else None)
    runner = SafeOnPolicyRunner(vec_env, runner_cfg, log_dir=str(run_dir) if run_dir else None, device=device)
    if config.residual is not None and config.residual.zero_init:
        zero_action_head(runner.alg.actor)  # the first policy is the base controller itself
    return runner


def train(config: TrainConfig, run_dir: str | Path, resume: bool = False, evaluate_after: bool = True) -> dict:
    """Trains (or resumes) a run and evaluates the final policy.

    Args:
        config: The resolved config (written to ``run_dir/config.yaml``).
        run_dir: The run folder.
        resume: Continue from the latest checkpoint in ``run_dir`` (optimizer, normalisers, iteration restored).
        evaluate_after: Evaluate on the coal ParallelEnv when done (rank 0 only).

    Returns:
        The evaluation metrics (empty when not evaluated).
    """
    run_dir = Path(run_dir)
    world, rank, device = distributed_rank(config.device)
    reuse_freed_memory()  # eager env temporaries stay in glibc's pool instead of faulting in fresh pages
    seed_everything(config.seed + rank)
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    config = resolve_precision(config, device)
    if rank == 0:
        run_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(yaml.safe_dump(config.to_dict(), sort_keys=False), run_dir / "config.yaml")
    runner = build_runner(config, run_dir if rank == 0 else None, device, config.seed + rank)
    done = 0
    if resume:
        checkpoint = latest_checkpoint(run_dir)
        if checkpoint is None:
            raise ValueError(f"--resume {run_dir}: no checkpoint to resume from")
        runner.load(str(checkpoint), map_location=device)
        done = int(safe_load_checkpoint(checkpoint)["iter"]) + 1
        print(f"[marl_arms] resuming {checkpoint} (iteration {done} of {config.iterations})", flush=True)
    remaining = max(config.iterations - done, 0)
    per_iteration = config.num_envs * config.runner["num_steps_per_env"] * world
    limit = 60.0 * config.time_limit_minutes if world == 1 else 0.0  # ranks must stop together: no limit there
    if rank == 0:
        ProgressPrinter(runner, per_iteration, limit)
    start = time.time()
    iterations_run = remaining
    if remaining:
        try:
            # the env's episodes are not in the checkpoint: a resumed run starts fresh ones, staggered like a new run's
            # (synchronised episodes would end all at once every max_steps / num_steps_per_env iterations)
            runner.learn(remaining, init_at_random_ep_len=True)
        except TimeLimitReached as stop:
            iterations_run = stop.iteration + 1 - done
            runner.current_learning_iteration = stop.iteration
            runner.save(str(run_dir / f"model_{stop.iteration}.pt"))
            if runner.logger.writer is not None:
                runner.logger.writer.close()
            print(f"[marl_arms] {stop}; stopped after {config.time_limit_minutes:g} min", flush=True)
    train_seconds = time.time() - start
    if rank != 0 or not evaluate_after or config.eval.episodes == 0:
        return {}
    controller = make_controller(runner.get_inference_policy(device="cpu"), config.trainer)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the evaluation's batches are small: one thread is ~3x faster than fighting over two
    try:
        metrics = evaluate(deployed(controller, config), config.env_config(), config.eval.episodes, config.eval.seed)
        filtered = (evaluate_with_filter(deployed(controller, config), config.env_config(), config.eval.episodes,
                                         config.eval.seed, config.safety_filter.margin)
                    if config.eval.safety_filter or config.safety_filter.in_loop else None)
    finally:
        torch.set_num_threads(threads)
    metrics.update(trainer=config.trainer, seed=config.seed, iterations=done + iterations_run,
                   env_steps=(done + iterations_run) * per_iteration, train_seconds=train_seconds)
    print("[marl_arms] the policy alone, coal ParallelEnv:\n" + format_table(metrics), flush=True)
    if filtered is not None:
        metrics["with_safety_filter"] = filtered
        how = "it was trained with" if config.safety_filter.in_loop else "(marl_arms.safety.filter)"
        print(f"[marl_arms] the policy behind the safety filter {how}:\n" + format_table(filtered), flush=True)
    atomic_write_text(json.dumps(jsonable(metrics), indent=2, allow_nan=False), run_dir / "eval.json")
    return metrics
