"""The embedded default configs of ``scripts/train_marl.py`` (``configs/<trainer>.yaml`` hold the same values).

All three trainers share the network sizes (parameter-matched up to the input/output layers), PPO settings and the
env-step budget (``num_envs × num_steps_per_env × iterations``), so the comparison is fair. They differ only in what
the actor and critic see: MAPPO — local observation + agent one-hot for the actor, global state + the actor's input
for the critic; IPPO — the local observation for both; joint — both observations for both and one 14-D action.
"""

from __future__ import annotations

import copy
from typing import Any

from marl_arms.config import EnvConfig, default_rewards

HIDDEN_DIMS = [128, 128]

OBS_GROUPS = {
    "mappo": {"actor": ["policy"], "critic": ["critic"]},
    "ippo": {"actor": ["policy"], "critic": ["policy"]},
    "joint": {"actor": ["policy"], "critic": ["critic"]},
    "mappo_lagrangian": {"actor": ["policy"], "critic": ["critic"]},
    "ippo_lagrangian": {"actor": ["policy"], "critic": ["policy"]},
    "mappo_shield": {"actor": ["policy"], "critic": ["critic"]},
}

CONSTRAINED = ("mappo_lagrangian", "ippo_lagrangian")
"""The trainers with a safety cost, a cost critic and a learned λ (:mod:`trainers.ppo_lagrangian`)."""

LAGRANGIAN = {"class_name": "trainers.ppo_lagrangian:PPOLagrangian", "cost_limit": 0.05, "lagrangian_init": 1.0,
              "lagrangian_lr": 0.05, "lagrangian_max": None, "cost_value_loss_coef": 1.0}
"""``mappo_lagrangian``'s algorithm settings beside PPO's: at most 0.05 near-contact steps per episode on average
(at 0.5 the stochastic policy met the limit within 20 iterations of a cross run and λ decayed to 0, leaving MAPPO with
an unused cost critic; 0.05 keeps λ active on reach and cross, docs/results/crossing-and-constrained-mappo.md)."""

MAIN_JOB = "mappo_shield"
"""The trainer of the main job (``python scripts/train_marl.py`` with no ``--trainer``): MAPPO with shield
distillation, whose policy alone touches the other arm in 0-0.03 % of 10,000 reach episodes at the four seeds of
its default config (an AVX-512 CPU with native bf16, 2026-12-20), against 2.5-3.5 % of 1,000 for MAPPO with the
filter in the loop alone (README "The main job")."""

DISTILLED = ("mappo_shield",)
"""The trainers with shield distillation (:mod:`trainers.ppo_shield`): the safety filter in the loop on every task."""

SHIELD_DISTILLATION = {"class_name": "trainers.ppo_shield:PPOShieldDistillation", "distill_coef": 1000.0,
                       "shield_margin": 0.01, "shield_margin_fast": None}
"""``mappo_shield``'s algorithm settings beside PPO's. At 1000 the
term's gradient is of the order of PPO's clipped one while the filter changes ~0.1 % of the mean actions; the targets
keep 10 mm above D (the in-the-loop filter 3 mm), so that the policy's imitation error does not use up the clearance:
4-9x fewer collisions of the policy alone on 10,000 reach episodes than with the filter's own 3 mm
(docs/results/shield-distillation.md)."""

SHIELD_MARGIN_FAST = {"reach": 0.02, "cross": None, "track": None}
"""``shield_margin_fast`` of shield distillation per task: on reach the targets' margin grows from 10 mm at rest to
20 mm at full speed. At two seeds of the 13-minute main job, on 10,000 episodes each, it lowered the mean error
(2.62 / 3.09 mm against 2.71 / 3.26), the p95 and the contacts of the policy alone (3 + 1 and 2 + 1 episodes with an
inter-arm + self contact against 4 + 1 and 7 + 6), docs/results/reach.md "The contacts: a margin that grows with
speed"; a fixed 20 mm margin took out the grazes too, but cost 1.2–1.6 points of the share within 10 mm. Cross and track
keep one margin (not measured there)."""

SHIELD_MARGIN = {"reach": 0.01, "cross": None, "track": 0.01}
"""``shield_margin`` of shield distillation per task: 10 mm on reach and track; on cross the filter's own 3 mm (null),
where passing the other arm needs the closeness: with 10 mm the cross runs lost 2-4 points of episode success at
both seeds (85.1 / 87.2 % against 89.6 / 89.3 %, docs/results/shield-distillation.md "A wider margin for the
targets")."""

TASK_BUDGETS = {"reach": {"iterations": 1500, "max_steps": 100}, "cross": {"iterations": 1500, "max_steps": 100},
                "track": {"iterations": 1500, "max_steps": 100}}
"""Per-task default budgets; on a 2-core CPU the 13-minute time limit binds first."""

CROSS_REWARDS = {"joint_pos_limits": {"weight": -1.0, "margin": 0.2},
                 "clearance_hinge": {"weight": -20.0, "margin": 0.03}}
"""The cross task's training reward beside the env's default terms: a joint-limit penalty 0.2 rad inside the limits,
and the shared clearance hinge from 50 mm above D narrowed to 30 mm. With the 50 mm hinge the failed episodes come
to rest nearer the other arm than the successful ones (median clearance 71-88 mm over the last 30 % of the episode,
against 117-121): the lagging arm gives up passing it. Both changes: 92.7 / 88.1 % episode success at seeds 0 / 1
against 83.3 / 82.8 % (fp32 update, same iterations; 86.2 / 90.4 % at seeds 2 / 3), 0.1-0.3 % collisions of the
policy alone at the four seeds against 0.2 / 0.1 %, none behind the filter; with a 20 mm hinge as successful
(92.0 / 89.0 %) but 0.6 / 0.3 % collisions; without the hinge at all 88.5 / 87.8 %
(docs/results/shield-distillation.md "What holds the stalled arm back")."""


def task_rewards(task: str) -> dict[str, dict[str, float]]:
    """The training reward terms for ``task``: the env's defaults, with :data:`CROSS_REWARDS` on ``cross``."""
    rewards = default_rewards()
    if task == "cross":
        rewards.update(copy.deepcopy(CROSS_REWARDS))
    return rewards


CLOSE_START_SHARE = {"reach": 0.3, "cross": 0.0, "track": 0.0}
"""Share of training episodes started with the arms close (reach only: track episodes start on their trajectory,
cross episodes on the own side)."""


ENTROPY_COEF = {"reach": 0.002, "cross": 0.01, "track": 0.002}
"""PPO's entropy bonus per task. On cross, 0.01 instead of 0.002: more exploration while the arms learn how to pass
each other. mappo_shield, 30 mm hinge: episode success alone 93.9 / 95.0 / 92.8 / 95.5 % at seeds 0-3 against
92.7 / 88.1 / 86.2 / 90.4 % (fp32 update, same iterations), collisions alone 0.1-0.4 %
(docs/results/shield-distillation.md "More exploration on the crossing task")."""

DISTILLED_ENTROPY_COEF = {"reach": 0.005}
"""The entropy bonus of the shield-distilled trainers where it differs from :data:`ENTROPY_COEF`. On reach (the main
job), 0.005: mean final error alone 3.67 / 3.58 / 2.92 / 3.44 mm on 10,000 episodes at seeds 0-3 against 4.16 /
4.14 / 3.60 / 4.05 (an AVX2 CPU with the fp32 update, the 856 iterations of the main job's 13 minutes on its AVX-512
machine), the median within 0.08 mm, but 18 inter-arm contacts in the 40,000 episodes against 11 (not shown to be a
difference; docs/results/reach.md "More exploration on the reach task"). At the 13-minute limit of the
AVX2 CPU (520 iterations, one seed) a trade: the mean lower (4.02 against 4.40 mm), the median higher (1.14 against
0.92). The other trainers' reach configs keep 0.002: unmeasured there."""


DISTILLED_OBSERVATION = {"reach": {"observe_joint_motion": True}}
"""Observation options of the shield-distilled trainers per task (env fields; the others keep the default layout).
On reach (the main job), both arms' joint velocities over the last step (``observe_joint_motion``, 14 more slots):
mean final error alone 2.68 / 3.13 mm on 10,000 episodes at seeds 0 / 1 against 3.67 / 3.58, median 0.65 / 0.70
against 0.76 / 0.72 mm, 98.4 / 98.1 % within 10 mm against 97.6 / 97.8, 4 + 3 inter-arm contacts against 2 + 2
(an AVX2 CPU with the fp32 update, the main job's 856 iterations; docs/results/reach.md "Joint velocities in the
observation and a coarse pull"); at seeds 2 / 3 3.15 / 2.45 mm against 2.92 / 3.44 ("The joint-velocity default at
four seeds"). The other trainers are unmeasured with it."""


CLOSE_START_CLEARANCE = 0.1
"""The largest inter-arm clearance (m) of a close start (``close_start_clearance``) where no trainer sets its own."""

DISTILLED_CLOSE_START_CLEARANCE = {"reach": 0.04}
"""``close_start_clearance`` of the shield-distilled trainers per task (m; only reach has close starts). On reach (the
main job) the 30 % close starts all begin within 20 mm of D instead of 80 mm: on 10,000 episodes each at seeds 0-3
(an AVX2 CPU with the fp32 update, 382-494 iterations in the 13 minutes), 6 + 3 episodes with an inter-arm + self
contact of the policy alone in 40,000 against 19 + 4, mean final error 3.45 / 3.18 / 2.85 / 3.09 mm against 2.94 /
3.51 / 3.87 / 3.87, share within 1 and 10 mm level (docs/results/reach.md "The contacts: starts next to D in
training"). Within 10 mm of D (0.03) took out more contacts with the other arm at three seeds but cost the fine
accuracy and 15 % of the iterations. On an AVX-512 CPU with native bf16 (833-903 iterations) level with 0.1 at
seeds 0 and 1: 3 + 1 contacts in 20,000 episodes against 4 + 3, mean 2.53 / 3.08 mm against 2.45 / 3.21 (docs/results/
reach.md "On an AVX-512 machine with native bf16"). The other trainers keep 0.1: unmeasured there."""


def env_options(trainer: str, task: str) -> dict[str, Any]:
    """Env fields that ``trainer`` sets on ``task`` beyond the task's budget and reward (see
    :data:`DISTILLED_OBSERVATION`)."""
    return dict(DISTILLED_OBSERVATION.get(task, {})) if trainer in DISTILLED else {}


def close_start_clearance(trainer: str, task: str) -> float:
    """The largest start clearance of a close start for ``trainer`` on ``task`` (m)."""
    if trainer in DISTILLED:
        return DISTILLED_CLOSE_START_CLEARANCE.get(task, CLOSE_START_CLEARANCE)
    return CLOSE_START_CLEARANCE


def entropy_coef(trainer: str, task: str) -> float:
    """PPO's entropy bonus for ``trainer`` on ``task``."""
    if trainer in DISTILLED:
        return DISTILLED_ENTROPY_COEF.get(task, ENTROPY_COEF[task])
    return ENTROPY_COEF[task]


NO_FILTER = {"train_safety_filter": False, "safety_filter_weight": 0.0}
SAFETY_FILTER_TRAINING = {"reach": {"train_safety_filter": True, "safety_filter_weight": -5.0}, "cross": NO_FILTER,
                          "track": NO_FILTER}
"""Shielded training (reach): the safety filter in the training loop, a penalty of 5 per unit of motion it takes
away. The track task has not been tuned with it, so it trains without; the cross task trains without it so that the
policy itself must learn to pass the other arm; ``mappo_lagrangian`` always trains without it (the cost is its
safety)."""


TORCH_COMPILE_MODE = "max-autotune-no-cudagraphs"
"""The speed levers of ``scripts/bench_train.py`` (with ``use_mixed_precision``, rsl-rl's bf16 autocast of the
update, and ``compile_env``): ``torch.compile`` of the actor and critic (rsl-rl's ``torch_compile_mode``)."""


def _model(stochastic: bool) -> dict[str, Any]:
    model: dict[str, Any] = {"class_name": "MLPModel", "hidden_dims": list(HIDDEN_DIMS), "activation": "elu",
                             "obs_normalization": True}
    if stochastic:
        model["distribution_cfg"] = {"class_name": "GaussianDistribution", "init_std": 0.6, "std_type": "log"}
    return model


def default_runner(trainer: str, task: str = "reach") -> dict[str, Any]:
    """rsl-rl-lib's train config for ``trainer`` on ``task``."""
    runner = {
        "num_steps_per_env": 24,
        "save_interval": 25,
        "obs_groups": copy.deepcopy(OBS_GROUPS[trainer]),
        "logger": "tensorboard",
        "check_for_nan": True,
        "torch_compile_mode": TORCH_COMPILE_MODE,
        "algorithm": {
            "class_name": "trainers.ppo:PPO",
            "num_learning_epochs": 5,
            "num_mini_batches": 4,
            "clip_param": 0.2,
            "gamma": 0.99,
            "lam": 0.95,
            "value_loss_coef": 1.0,
            "entropy_coef": entropy_coef(trainer, task),
            "learning_rate": 0.001,
            "max_grad_norm": 1.0,
            "schedule": "adaptive",
            "desired_kl": 0.01,
            "use_mixed_precision": True,
        },
        "actor": _model(stochastic=True),
        "critic": _model(stochastic=False),
    }
    if trainer in CONSTRAINED:
        runner["algorithm"].update(LAGRANGIAN)
    if trainer in DISTILLED:
        runner["algorithm"].update(SHIELD_DISTILLATION, shield_margin=SHIELD_MARGIN[task],
                                   shield_margin_fast=SHIELD_MARGIN_FAST[task])
    return runner


def filter_training(trainer: str, task: str) -> dict[str, Any]:
    """Whether ``trainer`` trains with the safety filter in the loop on ``task``, and its penalty weight."""
    if trainer in CONSTRAINED:
        return dict(NO_FILTER)
    return dict(SAFETY_FILTER_TRAINING["reach"] if trainer in DISTILLED else SAFETY_FILTER_TRAINING[task])


def default_config(trainer: str = "mappo", task: str = "reach") -> dict[str, Any]:
    """The full default train config for ``trainer`` on ``task`` (a plain dict, see :class:`TrainConfig`)."""
    env = EnvConfig(task=task, max_steps=TASK_BUDGETS[task]["max_steps"], rewards=task_rewards(task),
                    **env_options(trainer, task)).to_dict()
    return {
        "trainer": trainer,
        "seed": 0,
        "device": "cpu",
        "num_envs": 1024,
        "iterations": TASK_BUDGETS[task]["iterations"],
        "time_limit_minutes": 13.0,
        "collision_backend": "torch",
        "compile_env": True,
        "torch_threads": 0,
        "close_start_share": CLOSE_START_SHARE[task],
        "close_start_clearance": close_start_clearance(trainer, task),
        "residual_base": None,
        "residual_scale": 0.5,
        "residual_zero_init": False,
        "bf16_fallback": True,
        "eval_episodes": 1000,
        "eval_seed": 10_000,
        **filter_training(trainer, task),
        "safety_filter_margin": 0.003,
        "eval_safety_filter": True,
        "env": env,
        "runner": default_runner(trainer, task),
    }
