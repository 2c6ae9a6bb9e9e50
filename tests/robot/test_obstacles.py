"""Obstacles: validation, and the torch link-obstacle distances against coal (the reference) on random arm
configurations with random, touching, penetrating, parallel and degenerate obstacles, in float64 and float32."""

from __future__ import annotations

import gc
import math
import pickle

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.robot.collision import link_segments as frame_link_segments
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics
from marl_arms.robot.obstacle_distance import (
    CoalObstacleChecker,
    arm_obstacle_clearance,
    coal_link_obstacle_distances,
    link_obstacle_contacts,
    link_obstacle_distances,
    link_segments,
)
from marl_arms.robot.obstacles import (
    CAPSULE,
    SPHERE,
    MovingObstacles,
    Obstacle,
    ObstacleBatch,
    ObstacleMotion,
)
from marl_arms.robot.torch_fk import TorchDualArmFK

CONFIG = EnvConfig()
RADII = CONFIG.link_radii
EPISODES = 1500
"""Episodes per case: each has 4 obstacles, so 1500 x 2 arms x 3 links x 4 = 36,000 pairs."""
KINDS = (SPHERE, CAPSULE, SPHERE, CAPSULE)
FLOAT64_TOL = 1e-6
FLOAT32_TOL = 1e-6
"""float32 against coal on the same (float32-rounded) link and obstacle coordinates. The inputs are within ~1 m of
the origin, where float32's spacing is 6e-8 m (unit roundoff u = 2^-24); a gap is a few dozen roundings of terms of
that size (sums, dot products, one division, a clamp and a reprojection), so its error is some 1e-7 m, and the
sqrt and the radius subtraction add ~1 ulp. Measured max: printed by the tests (1.5e-7 to 2.2e-7 m here), so 1e-6 m
holds with a factor 4 to spare."""


def _unit(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    v = rng.normal(size=(*shape, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _perpendicular(d: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A unit vector perpendicular to each row of ``d`` (..., 3)."""
    n = np.cross(d, _unit(rng, d.shape[:-1]))
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _frames(rng: np.random.Generator, n: int) -> np.ndarray:
    q = JOINT_LOWER + rng.random((n, 2, 7)) * (JOINT_UPPER - JOINT_LOWER)
    return forward_kinematics(q, CONFIG.resolved_base_poses())


def _link_axes(frames: np.ndarray, rng: np.random.Generator, shape: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """For each obstacle slot a random link of the episode: its start, direction (unit), length and radius."""
    starts, ends = frame_link_segments(frames)  # (E, 2, 3, 3)
    e = np.arange(len(frames))[:, None]
    arm, link = rng.integers(0, 2, shape), rng.integers(0, 3, shape)
    p, q = starts[e, arm, link], ends[e, arm, link]
    length = np.linalg.norm(q - p, axis=-1, keepdims=True)
    return p, (q - p) / length, length, np.asarray(RADII)[link]


def _obstacles(frames: np.ndarray, rng: np.random.Generator, case: str) -> ObstacleBatch:
    """Four obstacles per episode (sphere, capsule, sphere, capsule) placed relative to a random link."""
    e = len(frames)
    shape = (e, len(KINDS))
    p, d, length, r_link = _link_axes(frames, rng, shape)
    radius = rng.uniform(0.02, 0.08, shape)
    along = p + d * (length * rng.uniform(-0.2, 1.2, (*shape, 1)))
    normal = _perpendicular(d, rng)
    if case == "random":
        centre, axis = along + rng.normal(scale=0.1, size=(*shape, 3)), _unit(rng, shape)
    elif case == "touching":  # centre exactly r_link + r_obstacle from an interior axis point, perpendicular to it
        along = p + d * (length * rng.uniform(0.05, 0.95, (*shape, 1)))
        centre, axis = along + normal * (r_link + radius)[..., None], np.cross(normal, d)
    elif case == "penetrating":
        along = p + d * (length * rng.uniform(0.0, 1.0, (*shape, 1)))
        centre = along + normal * (rng.uniform(0.0, 0.95, shape) * (r_link + radius))[..., None]
        axis = _unit(rng, shape)
    elif case == "parallel":  # capsule axes parallel to the link, overlapping it or beyond its ends
        centre, axis = along + normal * rng.uniform(0.0, 0.2, (*shape, 1)), d
    elif case == "zero_length":
        centre, axis = along + rng.normal(scale=0.08, size=(*shape, 3)), np.zeros((*shape, 3))
    else:
        raise AssertionError(case)
    half = 0.5 * rng.uniform(0.05, 0.3, (*shape, 1)) * axis * np.array([k == CAPSULE for k in KINDS])[:, None]
    t = lambda v: torch.as_tensor(v, dtype=torch.float64)  # noqa: E731
    return ObstacleBatch(KINDS, t(centre - half), t(centre + half), t(radius))


CASES = ("random", "touching", "penetrating", "parallel", "zero_length")


@pytest.fixture(scope="module")
def scenes() -> dict[str, tuple[np.ndarray, ObstacleBatch, np.ndarray]]:
    """Per case: frames (E, 2, 8, 4, 4), obstacles, coal's distances (E, 2, 3, 4)."""
    rng = np.random.default_rng(0)
    out = {}
    for case in CASES:
        frames = _frames(rng, EPISODES)
        obstacles = _obstacles(frames, rng, case)
        out[case] = frames, obstacles, coal_link_obstacle_distances(frames, RADII, obstacles)
    return out


def _torch_segments(frames: np.ndarray, dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
    starts, ends = frame_link_segments(frames)
    return torch.as_tensor(starts, dtype=dtype), torch.as_tensor(ends, dtype=dtype)


@pytest.mark.parametrize("case", CASES)
def test_torch_distances_match_coal_in_float64(scenes, case: str) -> None:
    frames, obstacles, reference = scenes[case]
    ours = link_obstacle_distances(*_torch_segments(frames), RADII, obstacles)
    assert ours.shape == (EPISODES, 2, 3, len(KINDS)) and ours.dtype == torch.float64
    error = np.abs(ours.numpy() - reference).max()
    print(f"{case}: float64 max |torch - coal| = {error:.1e} m")
    assert error <= FLOAT64_TOL
    if case == "touching":
        assert (reference.min(axis=(1, 2)) <= 1e-9).all()  # the placed obstacle touches its link
    if case == "penetrating":
        assert (reference.min(axis=(1, 2)) < 0).all() and (ours.amin((1, 2)) < 0).all()


@pytest.mark.parametrize("case", CASES)
def test_torch_distances_match_coal_in_float32(scenes, case: str) -> None:
    frames, obstacles, _ = scenes[case]
    starts, ends = _torch_segments(frames, torch.float32)
    obstacles32 = ObstacleBatch(obstacles.kinds, *(v.float() for v in (obstacles.starts, obstacles.ends,
                                                                       obstacles.radii)))
    ours = link_obstacle_distances(starts, ends, RADII, obstacles32)
    assert ours.dtype == torch.float32
    # coal on exactly the float32 inputs (widened back), so that the comparison measures the kernel's arithmetic
    rounded = frames.copy()
    rounded[..., :3, 3] = rounded[..., :3, 3].astype(np.float32).astype(np.float64)
    as64 = ObstacleBatch(obstacles.kinds, *(v.double() for v in (obstacles32.starts, obstacles32.ends,
                                                                 obstacles32.radii)))
    reference = coal_link_obstacle_distances(rounded, np.float32(RADII).astype(np.float64), as64)
    error = np.abs(ours.double().numpy() - reference).max()
    print(f"{case}: float32 max |torch - coal| = {error:.1e} m")
    assert error <= FLOAT32_TOL


def test_float32_from_joint_angles_matches_float64() -> None:
    """End to end (FK and distances in float32) against float64 (itself coal's to 1e-15 m): the seven-joint FK adds
    its own roundings to the kernel's, still within the same tolerance (measured about 2.5e-7 m)."""
    rng = np.random.default_rng(2)
    q = JOINT_LOWER + rng.random((EPISODES, 2, 7)) * (JOINT_UPPER - JOINT_LOWER)
    obstacles = _obstacles(forward_kinematics(q, CONFIG.resolved_base_poses()), rng, "random")
    q = torch.as_tensor(q)
    out = {}
    for dtype in (torch.float64, torch.float32):
        fk = TorchDualArmFK(CONFIG.resolved_base_poses(), dtype, torch.device("cpu"))
        batch = ObstacleBatch(obstacles.kinds, *(v.to(dtype) for v in (obstacles.starts, obstacles.ends,
                                                                         obstacles.radii)))
        out[dtype] = link_obstacle_distances(*link_segments(fk, q.to(dtype)), RADII, batch)
    error = (out[torch.float32].double() - out[torch.float64]).abs().max().item()
    print(f"float32 FK + distances vs float64: max {error:.1e} m")
    assert error <= FLOAT32_TOL


def test_link_segments_match_the_reference_fk() -> None:
    rng = np.random.default_rng(3)
    q = JOINT_LOWER + rng.random((50, 2, 7)) * (JOINT_UPPER - JOINT_LOWER)
    fk = TorchDualArmFK(CONFIG.resolved_base_poses(), torch.float64, torch.device("cpu"))
    starts, ends = link_segments(fk, torch.as_tensor(q))
    ref_starts, ref_ends = frame_link_segments(forward_kinematics(q, CONFIG.resolved_base_poses()))
    np.testing.assert_allclose(starts.numpy(), ref_starts, atol=1e-12)
    np.testing.assert_allclose(ends.numpy(), ref_ends, atol=1e-12)


@pytest.mark.parametrize("case", ["random", "touching", "penetrating", "zero_length"])
def test_contacts_match_coal_normals_and_nearest_points(scenes, case: str) -> None:
    frames, obstacles, reference = scenes[case]
    n = 300
    batch = ObstacleBatch(obstacles.kinds, obstacles.starts[:n], obstacles.ends[:n], obstacles.radii[:n])
    s, e = _torch_segments(frames[:n])
    contacts = link_obstacle_contacts(s, e, RADII, batch)
    np.testing.assert_array_equal(contacts.distance.numpy(), link_obstacle_distances(s, e, RADII, batch).numpy())
    checker = CoalObstacleChecker(RADII)
    for k in range(n):
        checker.set_obstacles(batch.episode(k))
        distance, normal, link_points, obstacle_points = checker.contacts(frames[k])
        np.testing.assert_allclose(contacts.distance[k].numpy(), distance, atol=FLOAT64_TOL)
        defined = contacts.normal[k].norm(dim=-1).numpy() > 0  # where the axes meet, coal's normal is arbitrary
        for ours, theirs in ((contacts.normal, normal), (contacts.link_points, link_points),
                             (contacts.obstacle_points, obstacle_points)):
            np.testing.assert_allclose(ours[k].numpy()[defined], theirs[defined], atol=1e-6)
    unit = contacts.normal.norm(dim=-1)
    assert (unit == 0).float().mean() < 1e-3  # axes meeting is rare
    torch.testing.assert_close(unit[unit > 0], torch.ones_like(unit[unit > 0]))
    # the surface points are the distance apart along the normal
    along = ((contacts.obstacle_points - contacts.link_points) * contacts.normal).sum(-1)
    torch.testing.assert_close(along[unit > 0], contacts.distance[unit > 0], atol=1e-12, rtol=0)


@pytest.mark.parametrize("case", CASES)
def test_slot_contacts_measure_the_nearest_link_with_coal(scenes, case: str) -> None:
    """The compiled prefilter picks the link coal finds nearest, so the 2 n pairs coal then measures give its own
    minimum over the links and that pair's ``distance · normal`` (also after the obstacles move)."""
    frames, obstacles, _ = scenes[case]
    checker, shift = CoalObstacleChecker(RADII), np.array([0.03, -0.02, 0.01])
    for k in range(200):
        checker.set_obstacles(batch_episode := obstacles.episode(k))
        if k % 2:  # moved: the prefilter must follow the obstacles' new centres
            checker.move_obstacles(np.array([np.add(*o.segment()) / 2 for o in batch_episode]) + shift)
        distance, normal, _, _ = checker.contacts(frames[k])
        clearance, vector = checker.slot_contacts()
        nearest = distance.argmin(1)  # (2, n)
        np.testing.assert_array_equal(clearance, distance.min(1))
        picked = np.take_along_axis(normal, nearest[:, None, :, None], 1)[:, 0]
        np.testing.assert_array_equal(vector, clearance[..., None] * picked)


def test_contacts_of_parallel_capsules_give_the_distance_and_the_normal(scenes) -> None:
    """Parallel capsules have no unique closest points; the points must still be a closest pair on both surfaces."""
    frames, obstacles, reference = scenes["parallel"]
    contacts = link_obstacle_contacts(*_torch_segments(frames), RADII, obstacles)
    np.testing.assert_allclose(contacts.distance.numpy(), reference, atol=FLOAT64_TOL)
    gap = (contacts.obstacle_points - contacts.link_points).norm(dim=-1)
    outside = contacts.distance > 0
    torch.testing.assert_close(gap[outside], contacts.distance[outside], atol=1e-12, rtol=0)


def test_arm_clearance_is_the_minimum_over_links_and_obstacles(scenes) -> None:
    frames, obstacles, reference = scenes["random"]
    clearance = arm_obstacle_clearance(link_obstacle_distances(*_torch_segments(frames), RADII, obstacles))
    assert clearance.shape == (EPISODES, 2)
    np.testing.assert_allclose(clearance.numpy(), reference.min(axis=(2, 3)), atol=FLOAT64_TOL)
    assert torch.isinf(arm_obstacle_clearance(torch.zeros(3, 2, 3, 0))).all()


def test_no_obstacles_give_empty_distances() -> None:
    empty = ObstacleBatch((), torch.zeros(5, 0, 3), torch.zeros(5, 0, 3), torch.zeros(5, 0))
    s, e = _torch_segments(_frames(np.random.default_rng(4), 5), torch.float32)
    assert link_obstacle_distances(s, e, RADII, empty).shape == (5, 2, 3, 0)


def test_slot_order_is_kept_for_mixed_kinds(scenes) -> None:
    frames, obstacles, _ = scenes["random"]
    s, e = _torch_segments(frames)
    full = link_obstacle_distances(s, e, RADII, obstacles)
    for k in range(obstacles.num_obstacles):
        one = ObstacleBatch(obstacles.kinds[k:k + 1], obstacles.starts[:, k:k + 1], obstacles.ends[:, k:k + 1],
                            obstacles.radii[:, k:k + 1])
        torch.testing.assert_close(link_obstacle_distances(s, e, RADII, one)[..., 0], full[..., k], rtol=0, atol=0)


def test_coal_checker_moves_obstacles_survives_gc_and_pickles() -> None:
    rng = np.random.default_rng(5)
    frames = _frames(rng, 1)[0]
    obstacles = [Obstacle.sphere((0.2, 0.0, 0.1), 0.05), Obstacle.capsule((0.1, -0.2, 0.0), (0.3, 0.1, 0.2), 0.04)]
    checker = CoalObstacleChecker(RADII, obstacles)
    gc.collect()  # the shapes must outlive any temporary: the functors keep references to them
    offset = np.array([0.05, -0.1, 0.02])
    expected = CoalObstacleChecker(RADII, [o.translated(offset) for o in obstacles]).distances(frames)
    centres = np.array([[0.2, 0.0, 0.1], [0.2, -0.05, 0.1]]) + offset
    checker.move_obstacles(centres)
    np.testing.assert_allclose(checker.distances(frames), expected, atol=1e-12)
    clone = pickle.loads(pickle.dumps(checker))
    np.testing.assert_allclose(clone.distances(frames), CoalObstacleChecker(RADII, obstacles).distances(frames))
    batch = ObstacleBatch.from_obstacles([obstacles])
    starts, ends = _torch_segments(frames[None])
    np.testing.assert_allclose(link_obstacle_distances(starts, ends, RADII, batch)[0].numpy(),
                               CoalObstacleChecker(RADII, obstacles).distances(frames), atol=1e-12)


def test_batch_round_trips_through_obstacle_descriptions() -> None:
    rows = [[Obstacle.sphere((0.1, 0.2, 0.3), 0.05), Obstacle.capsule((0, 0, 0), (0.1, 0, 0), 0.02)],
            [Obstacle.sphere((0.0, 0.0, 0.3), 0.07), Obstacle.capsule((0, 1, 0), (0.1, 0, 0), 0.03)]]
    batch = ObstacleBatch.from_obstacles(rows)
    assert batch.kinds == (SPHERE, CAPSULE) and batch.starts.shape == (2, 2, 3) and batch.num_episodes == 2
    assert [batch.episode(e) for e in range(2)] == rows
    torch.testing.assert_close(batch.centres[0, 1], torch.tensor([0.05, 0.0, 0.0], dtype=torch.float64))
    both = ObstacleBatch.cat([batch, ObstacleBatch.spheres(torch.zeros(2, 1, 3), torch.ones(2, 1))])
    assert both.kinds == (SPHERE, CAPSULE, SPHERE) and both.num_obstacles == 3


@pytest.mark.parametrize(("make", "match"), [
    (lambda: Obstacle("box", 0.1, centre=(0, 0, 0)), r"kind must be one of \['sphere', 'capsule'\], got 'box'"),
    (lambda: Obstacle.sphere((0, 0, 0), -0.1), r"sphere radius must be a finite number > 0 \(m\), got -0.1"),
    (lambda: Obstacle.sphere((0, 0, 0), 0.0), r"radius must be a finite number > 0 \(m\), got 0.0"),
    (lambda: Obstacle.sphere((0, 0, 0), math.nan), r"got nan"),
    (lambda: Obstacle.sphere((0, math.inf, 0), 0.1), r"sphere centre must be three finite numbers .* got \(0, inf"),
    (lambda: Obstacle.capsule((0, 0), (1, 0, 0), 0.1), r"capsule start must be three finite numbers"),
    (lambda: Obstacle(SPHERE, 0.1, centre=(0, 0, 0), end=(1, 0, 0)), r"a sphere is described by \['centre'\]"),
    (lambda: Obstacle(CAPSULE, 0.1, start=(0, 0, 0)), r"capsule end must be three finite numbers .* got None"),
])
def test_bad_obstacles_are_refused(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


def _batch(**change) -> ObstacleBatch:
    fields = {"kinds": (SPHERE, CAPSULE), "starts": torch.zeros(3, 2, 3), "ends": torch.zeros(3, 2, 3),
              "radii": torch.full((3, 2), 0.05)}
    fields["ends"][:, 1, 0] = 0.2
    return ObstacleBatch(**{**fields, **change})


@pytest.mark.parametrize(("change", "match"), [
    ({"kinds": ("sphere", "cube")}, r"kinds\[1\] must be one of \['sphere', 'capsule'\], got 'cube'"),
    ({"radii": torch.tensor([[0.05, 0.05], [0.05, -0.01], [0.05, 0.05]])},
     r"radii\[1, 1\] \(capsule\) must be > 0 \(m\), got -0.01$"),
    ({"radii": torch.zeros(3, 2)}, r"radii\[0, 0\] \(sphere\) must be > 0"),
    ({"starts": torch.tensor([[[0.0, 0, 0], [0, 0, 0]]] * 2 + [[[0.0, math.nan, 0], [0, 0, 0]]])},
     r"starts\[2, 0, 1\] must be finite, got nan"),
    ({"starts": torch.zeros(3, 3, 3)}, r"starts must have shape \('E', 2, 3\) for 2 slot\(s\), got \(3, 3, 3\)"),
    ({"radii": torch.ones(3, 2, dtype=torch.float64)}, r"must share one dtype"),
    ({"radii": torch.ones(3, 2, dtype=torch.int64)}, r"radii must be a floating-point torch tensor"),
    ({"ends": torch.ones(3, 2, 3)}, r"sphere slot 0 of episode 0 needs starts == ends"),
])
def test_bad_batches_are_refused(change: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _batch(**change)


def test_episodes_must_agree_on_slot_kinds() -> None:
    rows = [[Obstacle.sphere((0, 0, 0), 0.1)], [Obstacle.capsule((0, 0, 0), (1, 0, 0), 0.1)]]
    with pytest.raises(ValueError, match=r"every episode needs the slot kinds \['sphere'\], episode 1 has"):
        ObstacleBatch.from_obstacles(rows)


def test_moving_obstacles_check_their_motion() -> None:
    shapes = _batch()
    z = torch.zeros(3, 2, 3)
    motion = ObstacleMotion(z, z, torch.zeros(3, 2), z, z, z)
    assert MovingObstacles(shapes, motion).at(torch.ones(3, 2, 3)).starts.eq(1.0).all()
    with pytest.raises(ValueError, match=r"velocity must have shape \(3, 2, 3\)"):
        ObstacleMotion(z, torch.zeros(3, 1, 3), torch.zeros(3, 2), z, z, z)
    with pytest.raises(ValueError, match=r"omega must be finite"):
        ObstacleMotion(z, z, torch.zeros(3, 2), z, torch.full((3, 2, 3), math.inf), z)
    with pytest.raises(ValueError, match=r"one path per obstacle slot \(3, 2\), got \(3, 1\)"):
        MovingObstacles(shapes, ObstacleMotion(*(v[:, :1] for v in (z, z, torch.zeros(3, 2), z, z, z))))
