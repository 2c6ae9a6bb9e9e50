"""Animated GIFs of whole evaluation episodes (both arms, targets, the clearance; the paper's colours).

Frames come from :class:`marl_arms.evaluation.rendering.ArmRenderer` (arm_0 magenta, arm_1 orange, each with its target
cross; the reference poses blue, dashed; the torso grey; the closest link pair dotted: green above D, red below; a
header with the ``episode k/n`` label, the step, each arm's error and the clearance; obstacles, if the env has them,
brown, moving ones purple with their dashed path; the legend below). The episodes are the first ones of the
evaluation (same seeds), played one after the other from step 0. Frames are :data:`GIF_SIZE` pixels square by
default.
"""

from __future__ import annotations

from pathlib import Path

from PIL import Image

from marl_arms.config import EnvConfig
from marl_arms.evaluation.episodes import Controller, run_episodes

GIF_SIZE = 640
"""Default frame width and height of a GIF (px): 10 pt header text, legend and axes readable at full size."""


def record_frames(controller: Controller, config: EnvConfig, episodes: int, seed: int, stride: int = 1,
                  size: int = GIF_SIZE) -> list[Image.Image]:
    """Runs ``episodes`` episodes and draws every ``stride``-th step of each (first and last always).

    Args:
        controller: As for :func:`marl_arms.evaluation.episodes.evaluate`.
        config: The env config.
        episodes: Number of episodes (the evaluation's first ones).
        seed: Seed of the first episode.
        stride: Draw every ``stride``-th step.
        size: Frame width and height (px).

    Returns:
        The frames, episode after episode.
    """
    from marl_arms.evaluation.rendering import ArmRenderer

    renderer = ArmRenderer(config, size=size)
    frames: list[list[Image.Image]] = [[] for _ in range(episodes)]

    def on_frame(envs: list, t: int) -> None:
        if t % stride and t not in (0, config.max_steps):
            return
        for k, env in enumerate(envs[:episodes]):
            frames[k].append(Image.fromarray(renderer.draw(env.sim, f"episode {k + 1}/{episodes}")))

    try:
        run_episodes(controller, config, episodes, seed, batch=episodes, on_frame=on_frame)
    finally:
        renderer.close()
    return [f for episode in frames for f in episode]


def write_gif(frames: list[Image.Image], path: str | Path, fps: float = 10.0) -> Path:
    """Saves ``frames`` as a looping GIF at ``fps`` frames per second."""
    if not frames:
        raise ValueError("write_gif: no frames to write")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return path


def render_gif(controller: Controller, config: EnvConfig, path: str | Path, episodes: int = 3, seed: int = 10_000,
               stride: int = 2, fps: float = 10.0, size: int = GIF_SIZE) -> Path:
    """Draws ``episodes`` whole evaluation episodes into an animated GIF at ``path`` (frames ``size`` px square)."""
    if episodes < 1:
        raise ValueError(f"--render-episodes must be >= 1, got {episodes}")
    return write_gif(record_frames(controller, config, episodes, seed, stride, size), path, fps)
