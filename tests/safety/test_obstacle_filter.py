"""The safety filter with obstacles: every arm stays ``D + margin`` from static obstacles, and from moving ones wherever
they go within a step; the evaluation filter reads them from the state and chooses as the batched shield does."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from marl_arms.config import EnvConfig
from marl_arms.envs.batched_actions import ActionMap
from marl_arms.envs.batched_shield import BatchedShield
from marl_arms.envs.layout_spec import STATE_JOINTS, observation_dim, obstacle_slots, state_dim
from marl_arms.robot.geometry import DualArmGeometry
from marl_arms.robot.kinematics import JOINT_LOWER, JOINT_UPPER, forward_kinematics
from marl_arms.robot.obstacle_distance import (
    arm_obstacle_clearance,
    coal_link_obstacle_distances,
    link_obstacle_contacts,
    link_obstacle_distances,
    link_segments,
)
from marl_arms.robot.obstacles import CAPSULE, SPHERE, ObstacleBatch
from marl_arms.safety.filter import FilteredController, SafetyFilter
from marl_arms.safety.obstacle_margin import (
    DEFAULT_LOOKAHEAD_S,
    ObstacleClearance,
    check_obstacle_speed,
    inflate_moving,
)
from marl_arms.safety.safe_motion import TOLERANCE, safe_step, speed_pairs

MARGIN = 0.003
STATIC = (SPHERE, SPHERE, CAPSULE)
MOVING = (SPHERE, CAPSULE)


def _config(action_mode: str = "delta", static: tuple[str, ...] = STATIC, moving: tuple[str, ...] = MOVING
            ) -> EnvConfig:
    motions = ["pass", "periodic"][: len(moving)]
    return EnvConfig(action_mode=action_mode, obstacles={"static_kinds": list(static), "moving_kinds": list(moving),
                                                         "moving_motions": motions})


def _shield(config: EnvConfig, n: int) -> BatchedShield:
    arms = DualArmGeometry.from_config(config, torch.float64)
    return BatchedShield(arms, ActionMap(config, n, arms.fk, torch.float64, torch.device("cpu")),
                         config.collision_threshold)


def _free_starts(config: EnvConfig, n: int, seed: int, max_clearance: float = float("inf")) -> torch.Tensor:
    """Uniform joint angles whose inter-arm clearance and self distances are at least D + margin. Shape: (n, 2, 7)."""
    g, arms = torch.Generator().manual_seed(seed), DualArmGeometry.from_config(config, torch.float64)
    lo, hi = torch.as_tensor(JOINT_LOWER), torch.as_tensor(JOINT_UPPER)
    kept = []
    while sum(len(k) for k in kept) < n:
        q = lo + (hi - lo) * torch.rand(4096, 2, 7, generator=g, dtype=torch.float64)
        _, clearance, self_d = arms(q)
        need = config.collision_threshold + MARGIN
        kept.append(q[(clearance >= need) & (clearance <= max_clearance) & (self_d >= need).all(-1)])
    return torch.cat(kept)[:n]


def _unit(shape: tuple[int, ...], g: torch.Generator) -> torch.Tensor:
    v = torch.randn(*shape, 3, generator=g, dtype=torch.float64)
    return v / v.norm(dim=-1, keepdim=True)


def _near_obstacles(config: EnvConfig, q: torch.Tensor, kinds: tuple[str, ...], seed: int, gap: float = 0.02,
                    extra: float = 0.0) -> ObstacleBatch:
    """Per row, obstacles between D + margin + ``extra`` and ``gap`` farther from a random point of a random link
    (spheres, and capsules across the direction to it), where a full-speed step can reach them; other links may be
    closer."""
    g, e, n = torch.Generator().manual_seed(seed), len(q), len(kinds)
    arms = DualArmGeometry.from_config(config, torch.float64)
    starts, ends = link_segments(arms.fk, q)  # (E, 2, 3, 3)
    rows = torch.arange(e)[:, None]
    arm, link = torch.randint(2, (e, n), generator=g), torch.randint(3, (e, n), generator=g)
    t = torch.rand(e, n, 1, generator=g, dtype=torch.float64)
    point = starts[rows, arm, link] + t * (ends[rows, arm, link] - starts[rows, arm, link])  # (E, n, 3)
    radii = 0.03 + 0.03 * torch.rand(e, n, generator=g, dtype=torch.float64)
    link_r = torch.as_tensor(config.link_radii, dtype=torch.float64)[link]
    axis = ends[rows, arm, link] - starts[rows, arm, link]
    away = torch.linalg.cross(axis, _unit((e, n), g))  # across the link: `point` is its closest point
    away = away / away.norm(dim=-1, keepdim=True)
    reach = link_r + radii + config.collision_threshold + MARGIN + extra + gap * torch.rand(e, n, generator=g).double()
    centre = point + reach[..., None] * away
    axis = torch.linalg.cross(away, _unit((e, n), g))
    axis = axis / axis.norm(dim=-1, keepdim=True) * (0.05 + 0.1 * torch.rand(e, n, 1, generator=g).double())
    capsule = torch.tensor([kind == CAPSULE for kind in kinds])[:, None]
    half = torch.where(capsule, axis, 0.0)
    return ObstacleBatch(kinds, centre - half, centre + half, radii)


def _clearance(config: EnvConfig, q: torch.Tensor, obstacles: ObstacleBatch) -> torch.Tensor:
    """Each arm's obstacle clearance, the torch kernels directly. Shape: (E, 2)."""
    arms = DualArmGeometry.from_config(config, torch.float64)
    return arm_obstacle_clearance(link_obstacle_distances(*link_segments(arms.fk, q), config.link_radii, obstacles))


def _stepped(shield: BatchedShield, q: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    return shield.action_map.next_q(q.permute(2, 1, 0), actions)[0].permute(2, 1, 0)


def _filtered(shield: BatchedShield, q: torch.Tensor, actions: torch.Tensor, obstacles: ObstacleBatch | None
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """The configuration the shield's actions step to, and whether it changed them."""
    safe, _, changed = shield.filter_actions(q.permute(2, 1, 0), shield.geometry(q)[1:], actions, MARGIN, obstacles)
    return _stepped(shield, q, safe), changed


def _bang_bang(n: int, seed: int) -> torch.Tensor:
    return torch.sign(torch.randn(n, 2, 7, generator=torch.Generator().manual_seed(seed), dtype=torch.float64))


@pytest.mark.parametrize("action_mode", ["delta", "absolute"])
def test_static_obstacles_stay_beyond_the_margin(action_mode: str) -> None:
    config = _config(action_mode, STATIC, ())
    need = config.collision_threshold + MARGIN
    q = _free_starts(config, 256, seed=0)
    obstacles = _near_obstacles(config, q, STATIC, seed=1)
    shield, actions = _shield(config, len(q)), _bang_bang(len(q), 2)
    q_safe, changed = _filtered(shield, q, actions, obstacles)
    clear = _clearance(config, q, obstacles).amin(-1) >= need  # rows that start clear (most)
    frames = forward_kinematics(q_safe, torch.as_tensor(config.resolved_base_poses())).numpy()
    coal = coal_link_obstacle_distances(frames, config.link_radii, obstacles).reshape(len(q), -1).min(-1)
    assert clear.sum() >= 120 and (coal[clear.numpy()] >= need - 1e-6).all()  # coal, the referee
    _, inter, self_d = shield.geometry(q_safe)
    assert (inter >= need).all() and (self_d >= need).all()  # the arms stay apart too
    plain = _clearance(config, _stepped(shield, q, actions), obstacles).amin(-1)
    assert int((plain[clear] < need).sum()) >= 20 and changed[clear & (plain < need)].all()  # the test has teeth


def _worst_moves(config: EnvConfig, q: torch.Tensor, obstacles: ObstacleBatch, reach: float, arm: int
                 ) -> ObstacleBatch:
    """Every obstacle moved by ``reach`` straight at arm ``arm``'s nearest link: the worst case for that arm."""
    arms = DualArmGeometry.from_config(config, torch.float64)
    contacts = link_obstacle_contacts(*link_segments(arms.fk, q), config.link_radii, obstacles)
    nearest = contacts.distance[:, arm].argmin(1)  # (E, n): the link
    normal = torch.gather(contacts.normal[:, arm], 1, nearest[:, None, :, None].expand(-1, 1, -1, 3))[:, 0]
    return obstacles.translated(-reach * normal)


def test_moving_obstacles_stay_beyond_the_margin_wherever_they_go_within_a_step() -> None:
    config = _config("delta", (), MOVING)
    need, reach = config.collision_threshold + MARGIN, config.scenario().max_speed * config.dt
    q = _free_starts(config, 256, seed=3)
    now = _near_obstacles(config, q, MOVING, seed=4, extra=reach)
    grown = inflate_moving(now, torch.ones(len(MOVING), dtype=torch.bool), config.scenario().max_speed, config.dt)
    clear = _clearance(config, q, grown).amin(-1) >= need  # clear of everywhere the obstacles can be next
    shield, actions = _shield(config, len(q)), _bang_bang(len(q), 5)
    q_safe, _ = _filtered(shield, q, actions, grown)
    g = torch.Generator().manual_seed(6)
    for _ in range(16):  # random moves of at most `reach`, each slot its own
        move = _unit((len(q), len(MOVING)), g) * reach * torch.rand(len(q), len(MOVING), 1, generator=g).double()
        assert (_clearance(config, q_safe, now.translated(move))[clear] >= need - 1e-9).all()
    for arm in (0, 1):
        worst = _clearance(config, q_safe, _worst_moves(config, q_safe, now, reach, arm))[:, arm]
        assert clear.sum() >= 100 and (worst[clear] >= need - 1e-9).all()
    # the teeth: a filter that ignores the motion (obstacles where they are now) is caught by the worst move
    q_static, _ = _filtered(shield, q, actions, now)
    caught = sum(int((_clearance(config, q_static, _worst_moves(config, q_static, now, reach, arm))[clear, arm]
                      < need - 1e-9).sum()) for arm in (0, 1))
    assert caught >= 10


def _state(config: EnvConfig, q: torch.Tensor, obstacles: ObstacleBatch, velocities: torch.Tensor) -> np.ndarray:
    """Global states built by hand (only the slots the filter reads: joints and obstacles; the rest zero)."""
    state = np.zeros((len(q), state_dim(config)), dtype=np.float32)
    state[:, STATE_JOINTS:STATE_JOINTS + 14] = q.reshape(len(q), 14).numpy()
    block = torch.cat([obstacles.starts, obstacles.ends, obstacles.radii[..., None], velocities], -1)  # (E, n, 10)
    start = obstacle_slots(config)[1]
    state[:, start:start + block[0].numel()] = block.reshape(len(q), -1).numpy()
    return state


@pytest.mark.parametrize("action_mode", ["delta", "absolute"])
def test_the_evaluation_filter_reads_the_state_and_chooses_as_the_batched_shield(action_mode: str) -> None:
    config = _config(action_mode)
    kinds, moving = STATIC + MOVING, torch.tensor([False] * len(STATIC) + [True] * len(MOVING))
    q = _free_starts(config, 128, seed=7)
    now = _near_obstacles(config, q, kinds, seed=8)
    g = torch.Generator().manual_seed(9)
    speed = config.scenario().max_speed * torch.rand(len(q), len(kinds), 1, generator=g).double()
    velocities = torch.where(moving[:, None], _unit((len(q), len(kinds)), g) * speed, 0.0)
    state = _state(config, q, now, velocities)  # float32, as an env's state
    now = ObstacleBatch(kinds, *(torch.as_tensor(v, dtype=torch.float32).double()
                                 for v in (now.starts, now.ends, now.radii)))  # the state's rounding
    q = torch.as_tensor(state[:, :14], dtype=torch.float64).reshape(-1, 2, 7)
    velocities = torch.as_tensor(velocities, dtype=torch.float32).double()  # the state's rounding
    expected = inflate_moving(now, moving, config.scenario().max_speed, config.dt, velocities, DEFAULT_LOOKAHEAD_S)
    evaluation = SafetyFilter(config, margin=MARGIN)
    read = evaluation.obstacles(state)
    assert read.kinds == expected.kinds == STATIC + (CAPSULE,) * len(MOVING)  # the moving slots swept ahead
    torch.testing.assert_close(read.starts, expected.starts, rtol=0.0, atol=1e-15)
    torch.testing.assert_close(read.ends, expected.ends, rtol=0.0, atol=1e-15)
    torch.testing.assert_close(read.radii, expected.radii, rtol=0.0, atol=1e-15)
    actions = _bang_bang(len(q), 10)
    out, intervened = evaluation(q.numpy(), actions.numpy(), read)
    shield = _shield(config, len(q))
    safe, _, changed = shield.filter_actions(q.permute(2, 1, 0), shield.geometry(q)[1:], actions, MARGIN, expected)
    assert intervened.tolist() == changed.tolist() and intervened.sum() >= 20
    np.testing.assert_allclose(out, safe.numpy(), rtol=0.0, atol=1e-9)
    controller = FilteredController(lambda obs, s: actions.numpy(), config, MARGIN)  # it sees (obs, state)
    np.testing.assert_array_equal(controller(np.zeros((len(q), 2, observation_dim(config))), state), out)
    assert controller.interventions == int(intervened.sum())


def test_without_obstacles_or_with_far_ones_the_choice_is_unchanged() -> None:
    config = EnvConfig()
    q = _free_starts(config, 256, seed=11, max_clearance=config.collision_threshold + 0.03)  # close arms
    shield, actions = _shield(config, len(q)), _bang_bang(len(q), 12)
    qj, current = q.permute(2, 1, 0), shield.geometry(q)[1:]
    far = ObstacleBatch.spheres(torch.full((len(q), 2, 3), 100.0, dtype=torch.float64),
                                torch.full((len(q), 2), 0.05, dtype=torch.float64))
    plain = shield.filter_actions(qj, current, actions, MARGIN)
    assert int(plain[2].sum()) >= 20  # the inter-arm filter steps in: the slide and the other candidates are used
    for other in (shield.filter_actions(qj, current, actions, MARGIN, None),
                  shield.filter_actions(qj, current, actions, MARGIN, far)):
        assert all(torch.equal(a, b) for a, b in zip(plain, other))  # bit for bit
    out, intervened = SafetyFilter(config, MARGIN)(q.numpy(), actions.numpy())
    assert intervened.tolist() == plain[2].tolist()
    assert SafetyFilter(config).obstacles(np.zeros((3, state_dim(config)))) is None


LIMITS = (torch.full((7,), -3.0, dtype=torch.float64), torch.full((7,), 3.0, dtype=torch.float64))
FAR = lambda q: (torch.ones(len(q), dtype=q.dtype), torch.ones(len(q), 2, dtype=q.dtype))  # noqa: E731


def _toy_obstacle(clearance):
    """An obstacle clearance ``(K, R, 2, 7) -> (K, R, 2)`` from a function of arm 0's joints (arm 1 far)."""
    return lambda q, rows: torch.stack([clearance(q[..., 0, :]), torch.ones(q.shape[:2], dtype=q.dtype)], -1)


def test_an_arm_already_within_the_margin_of_an_obstacle_is_not_brought_closer() -> None:
    # obstacle clearance of arm 0 = 0.51 + q[arm 0, joint 1]: with D = 0.5 and a margin of 0.02 it is closer now
    obstacle = _toy_obstacle(lambda j: 0.51 + j[..., 1])
    q, step = torch.zeros(1, 2, 7, dtype=torch.float64), torch.zeros(1, 2, 7, dtype=torch.float64)
    step[0, 0, :2] = torch.tensor([0.1, -0.1])  # along the obstacle and into it
    q_next, alpha, changed = safe_step(q, step, FAR(q), FAR, speed_pairs(), LIMITS, 0.5, 0.02, obstacle)
    assert changed[0] and q_next[0, 0, 0] == pytest.approx(0.1)  # the motion along it stays...
    assert q_next[0, 0, 1] == pytest.approx(5e-4)  # ...the approach goes (the slide's buffer away instead)
    step[0, 0, 1] = 0.0  # along it only: safe as asked
    q_next, alpha, changed = safe_step(q, step, FAR(q), FAR, speed_pairs(), LIMITS, 0.5, 0.02, obstacle)
    assert not changed[0] and torch.equal(q_next, step)


def test_where_no_candidate_is_clear_of_a_moving_obstacle_the_farthest_one_that_keeps_the_arms_apart_wins() -> None:
    # arm 0's obstacle clearance = 0.4 + q[arm 0, joint 0], below D = 0.5 already (the grown obstacle came close);
    # one step reaches 0.05 rad at most, so nothing gets back to D: standing still is not safe either
    obstacle = _toy_obstacle(lambda j: 0.4 + j[..., 0])
    q, step = torch.zeros(1, 2, 7, dtype=torch.float64), torch.zeros(1, 2, 7, dtype=torch.float64)
    step[0, 0, 0] = -0.05  # the policy walks into it
    box = (q - 0.05, q + 0.05)
    q_next, alpha, changed = safe_step(q, step, FAR(q), FAR, speed_pairs(), box, 0.5, 0.0, obstacle)
    assert changed[0] and q_next[0, 0, 0] == pytest.approx(0.05)  # the slide, clipped: the farthest it can get
    assert alpha[0].tolist() == pytest.approx([-1.0, 1.0])
    # a wall between the arms beyond q[arm 0, joint 0] = 0.015, which the slide's linearisation does not see, rules
    # out the slide and half of it: the back-off by a quarter of the step (0.4125 from the obstacle) is the farthest
    # candidate that keeps the arms apart
    arms = lambda q: (0.52 - 10.0 * (q[:, 0, 0] - 0.015).clamp_min(0.0), torch.ones(len(q), 2, dtype=q.dtype))  # noqa
    q_next, alpha, changed = safe_step(q, step, arms(q), arms, speed_pairs(), box, 0.5, 0.0, obstacle)
    assert q_next[0, 0, 0] == pytest.approx(0.0125) and alpha[0].tolist() == [-0.25, 1.0]
    assert arms(q_next)[0] >= 0.5
    assert obstacle(q_next[None], torch.zeros(1, dtype=torch.long))[0, 0, 0] < 0.5 + TOLERANCE  # the best, not safe


def test_inflate_moving_grows_only_the_moving_slots() -> None:
    centres = torch.rand(4, 3, 3, generator=torch.Generator().manual_seed(13), dtype=torch.float64)
    obstacles = ObstacleBatch.spheres(centres, torch.full((4, 3), 0.05, dtype=torch.float64))
    grown = inflate_moving(obstacles, torch.tensor([False, True, True]), 0.3, 0.05)
    assert grown.kinds == obstacles.kinds and grown.starts is obstacles.starts and grown.ends is obstacles.ends
    torch.testing.assert_close(grown.radii, torch.tensor([[0.05, 0.065, 0.065]] * 4, dtype=torch.float64))
    clearance = ObstacleClearance(DualArmGeometry.from_config(EnvConfig()).fk, EnvConfig().link_radii, grown)
    q = torch.zeros(2, 4, 2, 7, dtype=torch.float64)  # K = 2 candidates of R = 4 rows
    rows = torch.tensor([3, 2, 1, 0])
    torch.testing.assert_close(clearance(q, rows)[1], _clearance(EnvConfig(), q[0], grown)[rows])


def _point_segment(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distance of points ``p`` to segments ``[a, b]`` (all (..., 3)). Shape: (...,)."""
    d = b - a
    t = (((p - a) * d).sum(-1) / (d * d).sum(-1).clamp_min(1e-300)).clamp(0.0, 1.0)
    return (a + t[..., None] * d - p).norm(dim=-1)


def test_a_swept_moving_obstacle_holds_its_pass_and_its_one_step_reach() -> None:
    g = torch.Generator().manual_seed(21)
    e, kinds, moving = 64, (SPHERE, SPHERE, CAPSULE), torch.tensor([False, True, True])
    centres = 0.5 * torch.rand(e, 3, 3, generator=g, dtype=torch.float64)
    half = 0.1 * _unit((e, 3), g) * torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)[:, None]
    obstacles = ObstacleBatch(kinds, centres - half, centres + half, torch.full((e, 3), 0.04, dtype=torch.float64))
    velocities = torch.where(moving[:, None], _unit((e, 3), g) * 0.3, 0.0)
    max_speed, dt, lookahead = 0.3, 0.05, 1.0
    swept = inflate_moving(obstacles, moving, max_speed, dt, velocities, lookahead)
    assert swept.kinds == (SPHERE, CAPSULE, CAPSULE)  # the moving sphere is swept into a capsule
    for name in ("starts", "ends", "radii"):  # the static slot as it was
        assert torch.equal(getattr(swept, name)[:, 0], getattr(obstacles, name)[:, 0])
    grown = obstacles.radii + max_speed * dt
    for tau in torch.linspace(0.0, lookahead, 11):  # the pass: every place it takes over the lookahead is inside
        for s in torch.linspace(0.0, 1.0, 5):  # points along the moved axis (a sphere's is its centre)
            point = obstacles.starts + s * (obstacles.ends - obstacles.starts) + velocities * tau
            gap = _point_segment(point, swept.starts, swept.ends)[:, 1:]
            assert (gap + grown[:, 1:] <= swept.radii[:, 1:] + 1e-12).all()
    for _ in range(8):  # any motion within one step stays inside too: the swept slot contains the grown one
        move = _unit((e, 3), g) * max_speed * dt
        ends = [obstacles.starts + move, obstacles.ends + move]
        gap = torch.stack([_point_segment(p, swept.starts, swept.ends) for p in ends]).amax(0)[:, 1:]
        assert (gap + obstacles.radii[:, 1:] <= swept.radii[:, 1:] + 1e-12).all()
    unswept = inflate_moving(obstacles, moving, max_speed, dt, velocities, 0.0)
    assert unswept.kinds == kinds and torch.equal(unswept.radii, inflate_moving(obstacles, moving, max_speed, dt).radii)
    with pytest.raises(ValueError, match=r"lookahead_s=1.0 sweeps the moving obstacles along their velocities"):
        inflate_moving(obstacles, moving, max_speed, dt, None, 1.0)
    with pytest.raises(ValueError, match=r"lookahead_s must be a finite number >= 0 \(s\), got -0.5"):
        SafetyFilter(_config(), lookahead_s=-0.5)


def test_a_moving_obstacle_faster_than_the_filter_covers_is_refused() -> None:
    with pytest.raises(ValueError, match=r"max_speed=0.4 m/s: a moving obstacle with a speed above what the safety "
                                         r"filter's margin covers \(0.3 m/s"):
        check_obstacle_speed(0.4, 0.3)
    check_obstacle_speed(0.3, 0.3)
    config = _config()
    with pytest.raises(ValueError, match=r"obstacles.max_speed=0.3 m/s: a moving obstacle .* covers \(0.2 m/s"):
        SafetyFilter(config, obstacle_speed=0.2)
    with pytest.raises(ValueError, match=r"obstacle_speed must be a finite number >= 0 \(m/s\), got -1.0"):
        SafetyFilter(config, obstacle_speed=-1.0)
    assert SafetyFilter(config, obstacle_speed=0.5).obstacle_speed == 0.5  # more than needed is fine
    SafetyFilter(_config("delta", STATIC, ()), obstacle_speed=0.1)  # static obstacles only: no speed to cover
    kinds = STATIC + MOVING
    q = _free_starts(config, 2, seed=14)
    velocities = torch.zeros(2, len(kinds), 3, dtype=torch.float64)
    velocities[1, -1, 0] = 0.5  # row 1's moving capsule at 0.5 m/s
    state = _state(config, q, _near_obstacles(config, q, kinds, seed=15), velocities)
    with pytest.raises(ValueError, match=r"moving obstacle speed=0.5 m/s: a moving obstacle with a speed above"):
        SafetyFilter(config).obstacles(state)


def test_an_obstacle_filter_needs_the_obstacles() -> None:
    config, q = _config(), np.zeros((2, 2, 7))
    with pytest.raises(ValueError, match=r"pass each row's obstacles \(SafetyFilter.obstacles\(state\)\), got None"):
        SafetyFilter(config)(q, q)
    with pytest.raises(ValueError, match=rf"state must have shape \(E, {state_dim(config)}\)"):
        SafetyFilter(config).obstacles(np.zeros((2, 37)))
    far = ObstacleBatch.spheres(torch.full((2, 1, 3), 100.0, dtype=torch.float64),
                                torch.full((2, 1), 0.05, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"obstacles must have the slots \['sphere', 'sphere', 'capsule', 'capsule', "
                                         r"'capsule'\] for each of the 2 rows \(as SafetyFilter.obstacles\(state\) "
                                         r"returns them.*got \['sphere'\] for 2"):
        SafetyFilter(config)(q, q, far)
    with pytest.raises(ValueError, match=r"the env has no obstacles"):
        SafetyFilter(EnvConfig())(q, q, far)
