"""The renderer's obstacles: drawn in their colours (a moving one with its path), nothing new without obstacles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from marl_arms import parallel_env
from marl_arms.envs.obstacle_episode import ObstaclePath
from marl_arms.evaluation.gif import write_gif
from marl_arms.evaluation.rendering import OBSTACLE_COLOURS, capsule_surface


def hex_rgb(colour: str) -> np.ndarray:
    """``#rrggbb`` as three floats in 0..255. Shape: (3,)."""
    return np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)], dtype=float)


def tinted(image: np.ndarray, colour: str, tol: float = 10.0) -> np.ndarray:
    """Which pixels are ``colour`` blended over white at an opacity of 0.2 or more (within ``tol``). Shape: (H, W)."""
    white, c = np.full(3, 255.0), hex_rgb(colour)
    x, d = image.astype(float), c - white
    s = np.clip((x - white) @ d / (d @ d), 0.0, 1.0)  # the opacity of the nearest blend
    return (np.linalg.norm(x - (white + s[..., None] * d), axis=-1) < tol) & (s > 0.2)


def obstacle_path(frames: np.ndarray, steps: int, dt: float) -> ObstaclePath:
    """A static sphere beside arm_0's elbow and a capsule moving straight along -y (steps 0..``steps``)."""
    sphere = np.broadcast_to(frames[0, 3, :3, 3] + [0.0, 0.15, 0.0], (steps + 1, 3))
    velocity = np.array([0.0, -0.1, 0.0]) / dt
    mid = np.array([0.0, 0.3, 0.2]) + np.arange(steps + 1)[:, None] * velocity * dt
    half = np.array([0.1, 0.0, 0.05])
    velocities = np.zeros((steps + 1, 2, 3))
    velocities[:, 1] = velocity
    return ObstaclePath(("sphere", "capsule"), np.stack([sphere, mid - half], 1), np.stack([sphere, mid + half], 1),
                        np.array([0.08, 0.05]), velocities, np.array([False, True]))


@pytest.fixture(scope="module")
def env():
    e = parallel_env(render_mode="rgb_array", max_steps=5)
    e.reset(seed=3)
    yield e
    e.close()


def test_obstacles_drawn_in_their_colours_and_none_leaves_the_frame_unchanged(env) -> None:
    sim = env.sim
    before = env.render()  # no obstacles configured: sim.obstacles is None (or not there yet)
    sim.obstacles = obstacle_path(sim.fk.update(sim.q).copy(), env.config.max_steps, env.config.dt)
    drawn = env.render()
    changed = (drawn != before).any(-1)
    assert changed.sum() > 1000
    static, moving = (tinted(drawn, c) & changed for c in OBSTACLE_COLOURS)
    assert static.sum() > 100 and moving.sum() > 50
    assert tinted(before, OBSTACLE_COLOURS[1]).sum() < 20  # purple is nobody else's colour
    legend = env._renderer.fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()][-2:] == ["obstacle", "moving obstacle (path)"]

    steps = env.config.max_steps
    sim.obstacles = ObstaclePath((), np.zeros((steps + 1, 0, 3)), np.zeros((steps + 1, 0, 3)), np.zeros(0),
                                 np.zeros((steps + 1, 0, 3)), np.zeros(0, dtype=bool))
    np.testing.assert_array_equal(env.render(), before)  # no slots: nothing drawn
    sim.obstacles = None
    np.testing.assert_array_equal(env.render(), before)  # same renderer: nothing left over from the obstacles
    assert len(env._renderer.fig.legends[0].get_texts()) == 4


def test_gif_with_obstacles_writes(env, tmp_path: Path) -> None:
    sim = env.sim
    sim.obstacles = obstacle_path(sim.fk.update(sim.q).copy(), env.config.max_steps, env.config.dt)
    frames = []
    try:
        for t in (0, 2, 5):  # the renderer reads the step from sim.t
            sim.t = t
            frames.append(Image.fromarray(env.render()))
    finally:
        sim.t, sim.obstacles = 0, None
    assert not np.array_equal(np.asarray(frames[0]), np.asarray(frames[-1]))  # the moving capsule moved
    with Image.open(write_gif(frames, tmp_path / "obstacles.gif")) as gif:
        assert gif.n_frames == 3


@pytest.mark.parametrize("end", [(0.1, 0.2, 0.3), (0.3, -0.1, 0.5)])
def test_capsule_surface_lies_at_radius_from_its_axis(end: tuple[float, float, float]) -> None:
    start, end_ = np.array([0.1, 0.2, 0.3]), np.array(end)
    points = capsule_surface(start, end_, 0.05).reshape(-1, 3)
    axis = end_ - start
    s = np.clip((points - start) @ axis / max(axis @ axis, 1e-12), 0.0, 1.0)
    np.testing.assert_allclose(np.linalg.norm(points - (start + s[:, None] * axis), axis=-1), 0.05, atol=1e-12)
