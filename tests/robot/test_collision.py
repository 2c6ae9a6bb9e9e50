"""coal clearance against an independent geometric computation, on random and touching configurations."""

from __future__ import annotations

import numpy as np
import pytest

from marl_arms.config import EnvConfig
from marl_arms.robot.collision import INTER_PAIRS, CoalCollisionChecker, capsule_poses, link_segments
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics

RADII = (0.04, 0.035, 0.03)


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact distance of points p to segments a-b (broadcast over leading axes)."""
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def segment_distance(p0, p1, q0, q1, iterations: int = 60) -> np.ndarray:
    """Segment-segment distance by golden-section search over the first segment (the distance is convex in s)."""
    lo, hi = np.zeros(p0.shape[:-1]), np.ones(p0.shape[:-1])
    g = (np.sqrt(5) - 1) / 2
    for _ in range(iterations):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1 = point_segment_distance(p0 + (p1 - p0) * m1[..., None], q0, q1)
        f2 = point_segment_distance(p0 + (p1 - p0) * m2[..., None], q0, q1)
        left = f1 < f2
        hi, lo = np.where(left, m2, hi), np.where(left, lo, m1)
    s = 0.5 * (lo + hi)
    return point_segment_distance(p0 + (p1 - p0) * s[..., None], q0, q1)


def reference_clearance(frames: np.ndarray) -> tuple[float, np.ndarray]:
    starts, ends = link_segments(frames)
    i, j = np.array(INTER_PAIRS).T  # all pairs in one broadcast search
    pairs = segment_distance(starts[0, i], ends[0, i], starts[1, j], ends[1, j]) - np.take(RADII, i) - np.take(RADII, j)
    return pairs.min(), pairs


def world_frames(q: np.ndarray, base: np.ndarray) -> np.ndarray:
    return np.stack([forward_kinematics(q[k], base[k]) for k in range(2)])


def test_clearance_matches_independent_geometry_on_random_configs():
    checker = CoalCollisionChecker(RADII)
    base = EnvConfig().resolved_base_poses()
    rng = np.random.default_rng(0)
    for _ in range(200):
        frames = world_frames(rng.uniform(JOINT_LOWER, JOINT_UPPER, (2, 7)), base)
        d = checker.distances(frames)
        clearance, pairs = reference_clearance(frames)
        np.testing.assert_allclose(d.pairs.reshape(-1), pairs, atol=1e-7)
        assert abs(d.clearance - clearance) < 1e-7


def shifted_frames(q: np.ndarray, base: np.ndarray, direction: np.ndarray, shift: float) -> np.ndarray:
    moved = base.copy()
    moved[1, :3, 3] += shift * direction
    return world_frames(q, moved)


def test_touching_and_penetrating_configs():
    """Arm 1 is shifted towards arm 0 until the surfaces just touch, then 1 cm further."""
    checker = CoalCollisionChecker(RADII)
    base = EnvConfig().resolved_base_poses()
    rng = np.random.default_rng(1)
    checked = 0
    while checked < 6:
        q = rng.uniform(JOINT_LOWER, JOINT_UPPER, (2, 7))
        direction = base[0, :3, 3] - base[1, :3, 3]
        direction /= np.linalg.norm(direction)
        gap = lambda shift, q=q, d=direction: reference_clearance(shifted_frames(q, base, d, shift))[0]  # noqa: E731
        if gap(0.0) <= 0:
            continue
        hi = next((s for s in np.arange(0.03, 1.5, 0.03) if gap(s) < 0), None)
        if hi is None:
            continue
        lo = hi - 0.03
        for _ in range(32):  # bisection on the first sign change
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if gap(mid) > 0 else (lo, mid)
        touching = shifted_frames(q, base, direction, lo)
        assert abs(checker.distances(touching).clearance) < 1e-6
        deep = shifted_frames(q, base, direction, lo + 0.005)
        assert checker.distances(deep).clearance < 0  # signed: penetration is negative
        np.testing.assert_allclose(checker.distances(deep).clearance, reference_clearance(deep)[0], atol=1e-7)
        checked += 1


def test_separation_direction_is_the_clearance_gradient():
    """Moving arm 1 by ε along the direction opens the clearance by ε; a sideways move changes it only to 2nd order."""
    checker = CoalCollisionChecker(RADII)
    base = EnvConfig().resolved_base_poses()
    rng = np.random.default_rng(3)
    eps = 1e-5
    for _ in range(60):
        q = rng.uniform(JOINT_LOWER, JOINT_UPPER, (2, 7))
        frames = world_frames(q, base)
        checker.set_poses(*capsule_poses(frames))
        clearance, s0, s1, direction = checker.clearance_self_and_direction()
        assert (clearance, s0, s1) == checker.clearance_and_self()
        assert abs(np.linalg.norm(direction) - 1.0) < 1e-9
        along = checker.distances(shifted_frames(q, base, direction, eps)).clearance
        assert abs((along - clearance) / eps - 1.0) < 1e-3
        side = np.cross(direction, rng.normal(size=3))
        sideways = checker.distances(shifted_frames(q, base, side / np.linalg.norm(side), eps)).clearance
        assert abs(sideways - clearance) / eps < 1e-2


def test_self_distance_matches_geometry():
    checker = CoalCollisionChecker(RADII)
    base = EnvConfig().resolved_base_poses()
    rng = np.random.default_rng(2)
    for _ in range(100):
        frames = world_frames(rng.uniform(JOINT_LOWER, JOINT_UPPER, (2, 7)), base)
        starts, ends = link_segments(frames)
        expected = segment_distance(starts[:, 0], ends[:, 0], starts[:, 2], ends[:, 2]) - RADII[0] - RADII[2]
        np.testing.assert_allclose(checker.distances(frames).self_distance, expected, atol=1e-7)


def test_checker_survives_pickling():
    import pickle

    checker = pickle.loads(pickle.dumps(CoalCollisionChecker(RADII)))
    frames = world_frames(np.zeros((2, 7)), EnvConfig().resolved_base_poses())
    assert np.isfinite(checker.distances(frames).clearance)


@pytest.mark.parametrize("radius", [0.01, 0.05])
def test_radii_shift_distance(radius):
    base = EnvConfig().resolved_base_poses()
    frames = world_frames(np.zeros((2, 7)), base)
    small = CoalCollisionChecker((radius,) * 3).distances(frames).pairs
    zero = CoalCollisionChecker((1e-9,) * 3).distances(frames).pairs
    np.testing.assert_allclose(small, zero - 2 * radius, atol=1e-7)
