"""Animated GIFs of whole evaluation episodes (both arms, targets, the clearance; the paper's colours).

Frames come from :class:`marl_arms.evaluation.rendering.ArmRenderer` (arm_0 magenta, arm_1 orange, each with its target
cross; the reference poses blue, dashed; the torso grey; the closest link pair dotted: green above D, red below; each
arm's error and the clearance in the title). The episodes are the first ones of the evaluation (same seeds), played
one after the other from step 0, with an ``episode k/n`` caption.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from marl_arms.config import EnvConfig
from marl_arms.evaluation.episodes import Controller, run_episodes


def caption(image: np.ndarray, text: str) -> Image.Image:
    """``image`` (H, W, 3) uint8 with ``text`` in its top-left corner."""
    frame = Image.fromarray(image)
    ImageDraw.Draw(frame).text((8, 6), text, fill=(0, 0, 0))
    return frame


def record_frames(controller: Controller, config: EnvConfig, episodes: int, seed: int, stride: int = 1,
                  size: int = 360) -> list[Image.Image]:
    """Runs ``episodes`` episodes and draws every ``stride``-th step of each (first and last always).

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
            frames[k].append(caption(renderer.draw(env.sim), f"episode {k + 1}/{episodes}"))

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
               stride: int = 2, fps: float = 10.0) -> Path:
    """Draws ``episodes`` whole evaluation episodes into an animated GIF at ``path``."""
    if episodes < 1:
        raise ValueError(f"--render-episodes must be >= 1, got {episodes}")
    return write_gif(record_frames(controller, config, episodes, seed, stride), path, fps)
