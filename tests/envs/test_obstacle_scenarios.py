"""Obstacle scenarios: static and moving obstacles clear of the starts and targets, near the straight paths, within
the speed limit, reproducible from the generator."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.batched_sampler import EpisodeSampler
from marl_arms.envs.obstacle_scenarios import (
    PASS,
    PERIODIC,
    ObstacleScenario,
    configuration_clearance,
    sample_episode_obstacles,
    sample_moving_obstacles,
    sample_static_obstacles,
    straight_motion,
    straight_path,
)
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.kinematics import forward_kinematics
from marl_arms.robot.obstacle_distance import CoalObstacleChecker, link_obstacle_distances, link_segments
from marl_arms.robot.obstacles import CAPSULE, SPHERE, ObstacleBatch

CONFIG = EnvConfig()
D = CONFIG.collision_threshold
EPISODES = 1000
PATH_POINTS = 25
"""Evenly spaced configurations checked on each straight joint-space path (as ``bench_env``'s naive motion)."""
SCENARIO = ObstacleScenario(static_kinds=(SPHERE, SPHERE, CAPSULE), moving_kinds=(SPHERE, CAPSULE, SPHERE),
                            moving_motions=(PASS, PASS, PERIODIC))
TIMES = torch.arange(CONFIG.max_steps + 1, dtype=torch.float64) * CONFIG.dt
MIN_NEAR_SHARE = 0.5
"""Least share of straight paths that must come within D of an obstacle (the issue asks >= 30 % of the episodes to
collide with an obstacle or the other arm)."""


def _episodes(n: int, dtype: torch.dtype = torch.float64, seed: int = 0) -> tuple[DualArmGeometry, torch.Tensor,
                                                                                      torch.Tensor]:
    geometry = DualArmGeometry.from_config(CONFIG, dtype=dtype)
    sampler = EpisodeSampler(CONFIG, geometry)
    sampler.generator.manual_seed(seed)
    q0, _, target_q = sampler.sample(n)
    return geometry, q0, target_q[:, 0]


def _draw(geometry: DualArmGeometry, q0: torch.Tensor, q1: torch.Tensor, seed: int = 1,
          scenario: ObstacleScenario = SCENARIO):
    generator = torch.Generator().manual_seed(seed)
    return sample_episode_obstacles(generator, scenario, geometry.fk, CONFIG.link_radii, D, q0, q1,
                                    CONFIG.max_steps * CONFIG.dt, CONFIG.max_joint_speed)


@pytest.fixture(scope="module")
def drawn():
    geometry, q0, q1 = _episodes(EPISODES)
    return geometry, q0, q1, _draw(geometry, q0, q1)


def _repeat(batch: ObstacleBatch, times: int) -> ObstacleBatch:
    """Each episode's obstacles repeated ``times`` times, episode-major."""
    return ObstacleBatch(batch.kinds, *(v.repeat_interleave(times, 0) for v in (batch.starts, batch.ends, batch.radii)))


def test_static_obstacles_clear_the_start_and_the_target(drawn) -> None:
    geometry, q0, q1, obstacles = drawn
    for q in (q0, q1):
        clearance = configuration_clearance(geometry.fk, q, CONFIG.link_radii, obstacles.static)
        assert clearance.shape == (EPISODES, 3)
        assert clearance.min() >= D + SCENARIO.margin
    # the referee agrees on a sample
    checker = CoalObstacleChecker(CONFIG.link_radii)
    frames = forward_kinematics(q0[:100].numpy(), CONFIG.resolved_base_poses())
    for e in range(100):
        checker.set_obstacles(obstacles.static.episode(e))
        assert checker.distances(frames[e]).min() >= D + SCENARIO.margin - 1e-9


def test_static_obstacles_have_the_scenario_shapes(drawn) -> None:
    _, _, _, obstacles = drawn
    static = obstacles.static
    assert static.kinds == SCENARIO.static_kinds and static.starts.shape == (EPISODES, 3, 3)
    lo, hi = SCENARIO.radius_range
    assert ((static.radii >= lo) & (static.radii <= hi)).all()
    length = (static.ends - static.starts).norm(dim=-1)
    assert (length[:, :2] == 0).all()  # spheres
    lo, hi = SCENARIO.capsule_length_range
    assert ((length[:, 2] >= lo - 1e-12) & (length[:, 2] <= hi + 1e-12)).all()


def _straight_path_distances(geometry: DualArmGeometry, q0: torch.Tensor, q1: torch.Tensor,
                             obstacles: ObstacleBatch) -> torch.Tensor:
    """Distances along the straight joint-space paths. Shape: (E, PATH_POINTS, 2, 3, n)."""
    fraction = torch.linspace(0.0, 1.0, PATH_POINTS, dtype=q0.dtype).expand(len(q0), -1)
    q = straight_path(q0[:, None], q1[:, None], fraction).reshape(-1, 2, 7)
    d = link_obstacle_distances(*link_segments(geometry.fk, q), CONFIG.link_radii, _repeat(obstacles, PATH_POINTS))
    return d.reshape(len(q0), PATH_POINTS, 2, 3, -1)


def test_static_obstacles_lie_on_many_straight_paths(drawn) -> None:
    geometry, q0, q1, obstacles = drawn
    near = _straight_path_distances(geometry, q0, q1, obstacles.static).amin((1, 2, 3)) < D  # (E, n)
    share, per_slot = near.any(1).double().mean().item(), near.double().mean(0).tolist()
    print(f"straight joint-space paths within D of a static obstacle: {share:.1%} of {EPISODES} episodes "
          f"(per obstacle: {', '.join(f'{s:.1%}' for s in per_slot)})")
    assert share >= MIN_NEAR_SHARE
    assert not near.all()  # and not every obstacle blocks every path: some slots leave a straight path free


def test_moving_obstacles_respect_the_speed_limit(drawn) -> None:
    _, _, _, obstacles = drawn
    motion = obstacles.moving.motion
    positions = motion.positions(TIMES)
    assert positions.shape == (EPISODES, len(TIMES), 3, 3)
    assert (motion.speed_bound() <= SCENARIO.max_speed * (1 + 1e-12)).all()
    step = positions.diff(dim=1).norm(dim=-1) / CONFIG.dt
    print(f"fastest moving obstacle: {step.max().item():.4f} m/s over a step, bound {SCENARIO.max_speed} m/s")
    assert step.max() <= SCENARIO.max_speed * (1 + 1e-12)
    speed = motion.velocities(TIMES).norm(dim=-1)
    assert speed.max() <= SCENARIO.max_speed * (1 + 1e-12)
    # velocities are the derivative of positions (central differences over a small step)
    h = 1e-6
    numeric = (motion.positions(TIMES + h) - motion.positions(TIMES - h)) / (2 * h)
    torch.testing.assert_close(numeric, motion.velocities(TIMES), atol=1e-7, rtol=0)


def test_passes_are_straight_and_periodic_paths_bounded(drawn) -> None:
    _, _, _, obstacles = drawn
    motion = obstacles.moving.motion
    passes, periodic = [0, 1], [2]
    assert (motion.amplitude[:, passes] == 0).all() and (motion.velocity[:, periodic] == 0).all()
    low = SCENARIO.min_speed_share * SCENARIO.max_speed
    assert (motion.velocity[:, passes].norm(dim=-1) >= low - 1e-12).all()
    assert (motion.amplitude[:, periodic].abs() <= SCENARIO.max_amplitude + 1e-12).all()
    few = 50
    at_meet = motion.positions(motion.t_meet[:few, 2])  # each of `few` episodes at each one's meeting time
    diagonal = at_meet[torch.arange(few), torch.arange(few), 2]
    torch.testing.assert_close(diagonal, motion.centre[:few, 2])  # a periodic path is at its anchor at t_meet


def test_moving_obstacles_clear_the_start_at_0_and_the_target_at_the_end(drawn) -> None:
    geometry, q0, q1, obstacles = drawn
    positions = obstacles.moving.motion.positions(TIMES)
    for q, k in ((q0, 0), (q1, -1)):
        clearance = configuration_clearance(geometry.fk, q, CONFIG.link_radii, obstacles.moving.at(positions[:, k]))
        assert clearance.min() >= D + SCENARIO.margin


def test_moving_obstacles_meet_the_straight_motions(drawn) -> None:
    geometry, q0, q1, obstacles = drawn
    q = straight_motion(q0, q1, TIMES, CONFIG.max_joint_speed)  # (E, T + 1, 2, 7)
    steps = len(TIMES)
    positions = obstacles.moving.motion.positions(TIMES).flatten(0, 1)  # (E (T + 1), n, 3), episode-major
    moving = _repeat(obstacles.moving.shapes, steps).translated(positions)
    d = link_obstacle_distances(*link_segments(geometry.fk, q.reshape(-1, 2, 7)), CONFIG.link_radii, moving)
    near = d.reshape(EPISODES, steps, -1, 3).amin((1, 2)) < D  # (E, n)
    share, per_slot = near.any(1).double().mean().item(), near.double().mean(0).tolist()
    print(f"straight motions at the joint speed limit within D of a moving obstacle: {share:.1%} of {EPISODES} "
          f"episodes (per obstacle: {', '.join(f'{s:.1%}' for s in per_slot)})")
    assert share >= MIN_NEAR_SHARE


def test_the_generator_makes_it_reproducible() -> None:
    geometry, q0, q1 = _episodes(64)
    a, b, c = _draw(geometry, q0, q1, seed=3), _draw(geometry, q0, q1, seed=3), _draw(geometry, q0, q1, seed=4)
    assert torch.equal(a.static.starts, b.static.starts) and torch.equal(a.moving.motion.velocity,
                                                                          b.moving.motion.velocity)
    assert not torch.equal(a.static.starts, c.static.starts)


def test_float32_episodes_give_float32_obstacles() -> None:
    geometry, q0, q1 = _episodes(64, torch.float32)
    out = _draw(geometry, q0, q1)
    assert out.static.starts.dtype == out.moving.motion.omega.dtype == torch.float32
    assert configuration_clearance(geometry.fk, q0, CONFIG.link_radii, out.static).min() >= D + SCENARIO.margin


def test_a_scenario_without_obstacles_has_no_slots() -> None:
    geometry, q0, q1 = _episodes(8)
    out = _draw(geometry, q0, q1, scenario=ObstacleScenario(static_kinds=()))
    assert out.static.starts.shape == (8, 0, 3) and out.moving.motion.positions(TIMES).shape == (8, len(TIMES), 0, 3)


def test_an_impossible_margin_is_a_clear_error() -> None:
    geometry, q0, q1 = _episodes(4)
    generator = torch.Generator().manual_seed(0)
    scenario = ObstacleScenario(margin=2.0, max_rounds=2)
    with pytest.raises(RuntimeError, match=r"no static obstacle clear of the start and target configurations"):
        sample_static_obstacles(generator, scenario, geometry.fk, CONFIG.link_radii, D, q0, q1)
    with pytest.raises(RuntimeError, match=r"no moving obstacle"):
        sample_moving_obstacles(generator, ObstacleScenario(static_kinds=(), moving_kinds=(SPHERE,),
                                                            moving_motions=(PASS,), margin=2.0, max_rounds=2),
                                geometry.fk, CONFIG.link_radii, D, q0, q1, 5.0, 1.0)


@pytest.mark.parametrize(("change", "match"), [
    ({"static_kinds": ("sphere", "box")}, r"static_kinds\[1\] must be one of \['sphere', 'capsule'\], got 'box'"),
    ({"moving_kinds": ("sphere",), "moving_motions": ("orbit",)},
     r"moving_motions\[0\] must be one of \['pass', 'periodic'\], got 'orbit'"),
    ({"moving_kinds": ("sphere",)}, r"moving_motions needs one motion per moving obstacle \(1\), got \[\]"),
    ({"radius_range": (-0.01, 0.05)}, r"radius_range must be finite with 0.0 < lo <= hi, got \(-0.01, 0.05\)"),
    ({"radius_range": (0.05, 0.01)}, r"radius_range must be finite"),
    ({"path_fraction_range": (0.2, 1.5)}, r"path_fraction_range must lie in \[0, 1\]"),
    ({"max_speed": 0.0}, r"max_speed must be a finite number > 0, got 0.0"),
    ({"max_speed": math.inf}, r"max_speed must be a finite number > 0, got inf"),
    ({"margin": -0.01}, r"margin must be a finite number >= 0, got -0.01"),
    ({"min_speed_share": 1.5}, r"min_speed_share must be a number in \[0, 1\], got 1.5"),
    ({"candidates": 0}, r"candidates must be an integer >= 1, got 0"),
])
def test_bad_scenarios_are_refused(change: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ObstacleScenario(**change)


def test_obstacles_are_drawn_where_the_arms_move(drawn) -> None:
    """Every obstacle lies within reach of the shoulders (the shared workspace), not far outside it."""
    _, _, _, obstacles = drawn
    shoulders = torch.as_tensor(np.asarray(CONFIG.resolved_base_poses())[:, :3, 3])
    reach = 0.65 + SCENARIO.offset_max * 2  # arm length plus the widest offset of the first rounds
    distance = (obstacles.static.centres[:, :, None] - shoulders).norm(dim=-1).amin(-1)
    assert distance.max() <= reach


def test_with_the_env_steps_moving_obstacles_never_cross_a_shoulder() -> None:
    """A shoulder cannot move out of the way: with ``num_steps`` no moving obstacle comes within D + margin of the
    upper arm's capsule around either shoulder point at any step (without it, some do)."""
    geometry, q0, q1 = _episodes(300, seed=5)
    shoulders = link_segments(geometry.fk, q0)[0][:, :, 0]  # (E, 2, 3)

    def closest(num_steps):
        generator = torch.Generator().manual_seed(2)
        moving = sample_episode_obstacles(generator, SCENARIO, geometry.fk, CONFIG.link_radii, D, q0, q1,
                                          CONFIG.max_steps * CONFIG.dt, CONFIG.max_joint_speed, num_steps).moving
        x = moving.motion.positions(TIMES)  # (E, T + 1, n, 3)
        a, b = moving.shapes.starts[:, None] + x, moving.shapes.ends[:, None] + x
        gaps = []
        for arm in range(2):
            p = shoulders[:, None, None, arm]
            d = b - a
            t = (((p - a) * d).sum(-1) / (d * d).sum(-1).clamp_min(1e-300)).clamp(0, 1)
            gaps.append((a + t[..., None] * d - p).norm(dim=-1) - moving.shapes.radii[:, None] - CONFIG.link_radii[0])
        return torch.stack(gaps).amin()

    assert closest(CONFIG.max_steps) >= D + SCENARIO.margin - 1e-12
    assert closest(None) < D  # the check is what keeps them off
