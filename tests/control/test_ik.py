"""Tests of the damped-least-squares IK reference (:mod:`marl_arms.control.ik`)."""

from __future__ import annotations

import torch

from marl_arms.config import EnvConfig
from marl_arms.control.ik import (
    collision_share,
    position_jacobian,
    random_configs,
    solve_ik,
    solve_ik_pair,
)
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, end_effector_position, forward_kinematics

CONFIG = EnvConfig()
BASES = torch.as_tensor(CONFIG.resolved_base_poses())


def _targets(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Reachable targets of both arms from random joint angles: (q (n, 2, 7), targets (n, 2, 3))."""
    q = random_configs((n, 2), torch.Generator().manual_seed(seed), BASES)
    return q, end_effector_position(q, BASES)


def _within_limits(q: torch.Tensor) -> bool:
    lo, hi = torch.as_tensor(JOINT_LOWER), torch.as_tensor(JOINT_UPPER)
    return bool(((q >= lo) & (q <= hi)).all())


def test_analytic_jacobian_matches_autograd() -> None:
    q = random_configs((5,), torch.Generator().manual_seed(0), BASES)
    jac = position_jacobian(forward_kinematics(q, BASES[0]))
    for k in range(5):
        auto = torch.autograd.functional.jacobian(lambda x: end_effector_position(x, BASES[0]), q[k])
        torch.testing.assert_close(jac[k], auto, atol=1e-10, rtol=0)


def test_reachable_target_solved_below_a_tenth_of_a_mm() -> None:
    _, targets = _targets(32, seed=1)
    result = solve_ik(targets, BASES)
    assert result.q.shape == (32, 2, 7) and result.error.shape == (32, 2)
    assert result.error.max() < 1e-4
    achieved = end_effector_position(result.q, BASES)
    torch.testing.assert_close((achieved - targets).norm(dim=-1), result.error)


def test_single_arm_targets_in_base_frame() -> None:
    q = random_configs((8,), torch.Generator().manual_seed(2), BASES)
    result = solve_ik(end_effector_position(q), None)
    assert result.q.shape == (8, 7) and result.error.max() < 1e-4


def test_limits_never_exceeded_even_for_unreachable_targets() -> None:
    far = torch.tensor([[[2.0, 0.0, 0.0], [0.0, 0.0, -3.0]], [[0.0, 5.0, 1.0], [0.1, 0.1, 0.1]]])
    result = solve_ik(far, BASES, iterations=30, restarts=3)
    assert _within_limits(result.q)
    assert result.error[0, 0] > 1.0  # out of reach: reported, not hidden
    _, targets = _targets(16, seed=3)
    assert _within_limits(solve_ik(targets, BASES, iterations=20).q)


def test_collision_aware_variant_keeps_accuracy_and_reduces_collisions() -> None:
    _, targets = _targets(64, seed=4)
    radii, d = CONFIG.link_radii, CONFIG.collision_threshold
    plain = solve_ik_pair(targets, BASES, radii, d, iterations=60)
    aware = solve_ik_pair(targets, BASES, radii, d, collision_aware=True, iterations=60)
    assert _within_limits(aware.q)
    assert aware.error.median() < 1e-4
    assert collision_share(aware.q, BASES, radii, d) <= collision_share(plain.q, BASES, radii, d)


def test_the_ik_reference_drives_torque_driven_arms_to_its_goals() -> None:
    """``dynamics="torque"``: the same controller's joint targets, followed by the drives (docs/dynamics.md)."""
    from marl_arms.control.controllers import reference_controller
    from marl_arms.evaluation.episodes import evaluate

    loaded = reference_controller("ik", dynamics="torque")
    assert loaded.env_config.dynamics == "torque" and loaded.env_config.observe_joint_motion
    metrics = evaluate(loaded.controller, loaded.env_config, episodes=3)
    assert metrics["pos_error_mm_mean"] < 1.0
