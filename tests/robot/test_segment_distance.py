"""The torch capsule distances against coal, the reference, on random and degenerate link pairs."""

from __future__ import annotations

import coal
import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.robot.collision import CoalCollisionChecker
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics
from marl_arms.robot.segment_distance import capsule_distances, capsule_pair_distances, segment_distance

R1, R2 = 0.04, 0.03
PER_CASE = 2500


def _coal_capsule(p: np.ndarray, q: np.ndarray, radius: float) -> tuple[coal.Capsule, coal.Transform3s]:
    """A coal capsule around segment [p, q]: axis = local z, centred on the midpoint."""
    length = float(np.linalg.norm(q - p))
    z = (q - p) / length
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return coal.Capsule(radius, length), coal.Transform3s(np.stack([x, np.cross(z, x), z], 1), 0.5 * (p + q))


def _coal_distances(p1, q1, p2, q2) -> np.ndarray:
    request, result, out = coal.DistanceRequest(), coal.DistanceResult(), np.empty(len(p1))
    for k in range(len(p1)):
        g1, t1 = _coal_capsule(p1[k], q1[k], R1)
        g2, t2 = _coal_capsule(p2[k], q2[k], R2)
        result.clear()
        out[k] = coal.distance(g1, t1, g2, t2, request, result)
    return out


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _perpendicular(d: np.ndarray) -> np.ndarray:
    n = np.cross(d, [0.0, 0.0, 1.0])
    n[np.linalg.norm(n, axis=1) < 1e-6] = [1.0, 0.0, 0.0]
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _cases(rng: np.random.Generator) -> dict[str, tuple[np.ndarray, ...]]:
    """Segment pairs ``(p1, q1, p2, q2)`` of each kind, link-sized (0.1-0.3 m), PER_CASE of each."""
    n = PER_CASE
    p1, d1 = rng.normal(scale=0.2, size=(n, 3)), _unit(rng, n) * rng.uniform(0.1, 0.3, (n, 1))
    cases = {"random": (p1, p1 + d1, rng.normal(scale=0.2, size=(n, 3)), None)}
    cases["random"] = (*cases["random"][:3], cases["random"][2] + _unit(rng, n) * 0.2)
    offset = _perpendicular(d1) * rng.uniform(0.0, 0.15, (n, 1))
    p2 = p1 + offset + d1 * rng.uniform(-1.5, 1.5, (n, 1))
    cases["parallel"] = (p1, p1 + d1, p2, p2 + d1 * rng.uniform(-1.5, 1.5, (n, 1)))
    p2 = p1 + d1 * rng.uniform(-2.0, 2.0, (n, 1))
    cases["collinear"] = (p1, p1 + d1, p2, p2 + d1 * rng.uniform(-1.5, 1.5, (n, 1)))
    # touching: the second segment's closest point lies exactly r1 + r2 from the first's, perpendicular to both
    normal = _perpendicular(d1)
    d2 = np.cross(normal, d1)
    d2 = d2 / np.linalg.norm(d2, axis=1, keepdims=True) * 0.2
    mid = p1 + d1 * rng.uniform(0.0, 1.0, (n, 1)) + normal * (R1 + R2)
    cases["touching"] = (p1, p1 + d1, mid - 0.5 * d2, mid + 0.5 * d2)
    mid = p1 + d1 * rng.uniform(0.0, 1.0, (n, 1)) + normal * rng.uniform(0.0, R1 + R2, (n, 1))
    d2 = _unit(rng, n) * 0.2
    cases["penetrating"] = (p1, p1 + d1, mid - 0.5 * d2, mid + 0.5 * d2)
    return cases


CASES = _cases(np.random.default_rng(0))


@pytest.mark.parametrize("kind", sorted(CASES))
def test_segment_distance_matches_coal(kind: str) -> None:
    p1, q1, p2, q2 = CASES[kind]
    reference = _coal_distances(p1, q1, p2, q2)
    ours = segment_distance(*(torch.as_tensor(v) for v in (p1, q1, p2, q2))).numpy() - R1 - R2
    np.testing.assert_allclose(ours, reference, atol=1e-6, rtol=0)
    if kind == "touching":
        np.testing.assert_allclose(ours, 0.0, atol=1e-9)
    if kind == "penetrating":
        assert (reference < 0).all() and (ours < 0).all()


def test_float32_is_close() -> None:
    p1, q1, p2, q2 = CASES["parallel"]
    d64 = segment_distance(*(torch.as_tensor(v) for v in (p1, q1, p2, q2)))
    d32 = segment_distance(*(torch.as_tensor(v, dtype=torch.float32) for v in (p1, q1, p2, q2)))
    assert d32.dtype == torch.float32
    np.testing.assert_allclose(d32.double().numpy(), d64.numpy(), atol=1e-5)


def test_point_segments_are_guarded() -> None:
    p = torch.tensor([[0.0, 0.0, 0.0]], dtype=torch.float64)
    d = segment_distance(p, p, p + torch.tensor([0.0, 1.0, 0.0]), p + torch.tensor([1.0, 1.0, 0.0]))
    assert torch.isfinite(d).all() and d.item() == pytest.approx(1.0)


def test_capsule_distances_match_coal_on_10000_arm_configurations() -> None:
    config = EnvConfig()
    rng = np.random.default_rng(1)
    q = JOINT_LOWER + rng.random((10_000, 2, 7)) * (JOINT_UPPER - JOINT_LOWER)
    frames = forward_kinematics(q, config.resolved_base_poses())
    checker = CoalCollisionChecker(config.link_radii)
    reference = [checker.distances(f) for f in frames]
    clearance, self_d = capsule_distances(torch.as_tensor(frames), config.link_radii)
    pairs, _ = capsule_pair_distances(torch.as_tensor(frames), config.link_radii)
    assert clearance.shape == (10_000,) and self_d.shape == (10_000, 2) and pairs.shape == (10_000, 3, 3)
    np.testing.assert_allclose(clearance.numpy(), [r.clearance for r in reference], atol=1e-6, rtol=0)
    np.testing.assert_allclose(self_d.numpy(), [r.self_distance for r in reference], atol=1e-6, rtol=0)
    np.testing.assert_allclose(pairs.numpy(), [r.pairs for r in reference], atol=1e-6, rtol=0)
    assert (clearance < 0).any() and (clearance > 0).any()  # penetrating and free configurations both occur


def test_capsule_distances_keep_batch_shape() -> None:
    frames = forward_kinematics(torch.zeros(4, 5, 2, 7, dtype=torch.float64), torch.eye(4, dtype=torch.float64))
    clearance, self_d = capsule_distances(frames, (0.04, 0.035, 0.03))
    assert clearance.shape == (4, 5) and self_d.shape == (4, 5, 2)
