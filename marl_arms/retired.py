"""Options that were measured and not adopted, and then removed: the one place that still knows their names.

Committed run records, releases and ``policy.onnx`` metadata were written with these keys. Reading such a config
accepts a retired key at its off-value (the value every default ran with) and drops it, so old files keep loading
to the same behaviour; any other value is refused with an error that says where the finding is documented,
because the code that gave it a meaning is gone. The findings: ``docs/not-adopted.md``.
"""

from __future__ import annotations

from typing import Any

NOT_ADOPTED = "docs/not-adopted.md"

RETIRED_TRAIN = {
    "close_target_share": 0.0, "close_target_clearance": 0.08, "cross_share": 0.0, "replay_share": 0.0,
    "replay_capacity": 4096, "unfiltered_share": 0.0,
}
"""Retired top-level train config keys -> their off-value."""

RETIRED_ENV = {"observe_target_motion": False, "task_limit_gain": 0.0, "cost_shape": "indicator", "local_ratio": 1.0,
               "observe_joint_goal": False}
"""Retired ``env`` keys -> their off-value."""

RETIRED_ALGORITHM = {
    "stall_error": None, "stall_progress": 0.001, "stall_clearance": 0.07, "guide_coef": 3.0,
    "entropy_coef_final": None, "entropy_decay_updates": 0,
}
"""Retired ``runner.algorithm`` keys -> their off-value."""

COMPANIONS = {"close_target_clearance": "close_target_share", "replay_capacity": "replay_share",
              "stall_progress": "stall_error", "stall_clearance": "stall_error", "guide_coef": "stall_error",
              "entropy_decay_updates": "entropy_coef_final"}
"""Retired settings of a retired switch: any value was inert while the switch was off, so any value is accepted
then."""

RETIRED_REWARD_TERMS = ("partner_position_error_l2", "partner_position_error_tanh", "joint_goal_progress")
"""Retired reward terms (their off-value is their absence, or a weight of 0)."""


RETIRED_RESIDUAL_BASES = ("joint_goal",)
"""Retired values of ``residual.base`` (a residual on them cannot be rebuilt: refused)."""


def check_retired_residual_base(base: Any) -> None:
    """Raises ``ValueError`` naming a retired ``residual.base`` and where the finding is."""
    if base in RETIRED_RESIDUAL_BASES:
        raise ValueError(f"residual.base={base!r}: this option was retired (measured and not adopted, see "
                         f"{NOT_ADOPTED})")


def drop_retired(values: dict[str, Any], retired: dict[str, Any], where: str) -> dict[str, Any]:
    """A copy of ``values`` without the ``retired`` keys that hold their off-value.

    Args:
        values: A config mapping (not changed).
        retired: Retired key -> off-value.
        where: The mapping's place in the config, for the error (e.g. ``"env."``).

    Raises:
        ValueError: naming the key and its value when a retired key holds another value.
    """
    out = dict(values)
    switch_off = {key: retired.get(key) == out.get(key, retired.get(key)) for key in set(COMPANIONS.values())}
    for key, off in retired.items():
        if key not in out:
            continue
        value = out.pop(key)
        if switch_off.get(COMPANIONS.get(key, ""), False):
            continue  # a setting of a switch that is off: inert
        if value != off or isinstance(value, bool) != isinstance(off, bool):
            raise ValueError(f"{where}{key}={value!r}: this option was retired (measured and not adopted, see "
                             f"{NOT_ADOPTED}); only its off-value {off!r} is still accepted")
    return out


def drop_retired_rewards(rewards: dict[str, Any]) -> dict[str, Any]:
    """A copy of the reward-term mapping without retired terms of weight 0; any other weight is refused."""
    out = dict(rewards)
    for name in RETIRED_REWARD_TERMS:
        if name in out:
            spec = out.pop(name)
            weight = spec.get("weight") if isinstance(spec, dict) else None
            if isinstance(weight, bool) or not isinstance(weight, (int, float)) or weight != 0:
                raise ValueError(f"env.rewards.{name}={spec!r}: this reward term was retired (measured and not "
                                 f"adopted, see {NOT_ADOPTED}); only a weight of 0 is still accepted")
    return out


def drop_retired_env(env: dict[str, Any]) -> dict[str, Any]:
    """An ``env`` mapping without its retired keys and reward terms (see :func:`drop_retired`)."""
    out = drop_retired(env, RETIRED_ENV, "env.")
    if isinstance(out.get("rewards"), dict):
        out["rewards"] = drop_retired_rewards(out["rewards"])
    return out
