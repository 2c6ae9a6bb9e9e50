"""Matplotlib drawing of the two arms, their targets and the clearance (the paper's Fig. 4 colours).

Current links are magenta, the reference pose that generates each target is blue, targets are crosses, and the
closest pair of link points is joined by a line labelled with the clearance.
"""

from __future__ import annotations

import numpy as np

from marl_arms.collision import link_segments
from marl_arms.config import EnvConfig
from marl_arms.kinematics import forward_kinematics

CURRENT_COLOUR = "magenta"
REFERENCE_COLOUR = "blue"


def closest_points(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments p0-p1 and q0-q1 (sampled; for drawing only)."""
    s = np.linspace(0.0, 1.0, 41)[:, None]
    a, b = p0 + (p1 - p0) * s, q0 + (q1 - q0) * s
    d = ((a[:, None] - b[None]) ** 2).sum(-1)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    return a[i], b[j]


class ArmRenderer:
    """Draws :class:`~marl_arms.simulator.DualArmSim` states.

    Args:
        config: The env config (link radii, threshold, base poses).
        human: Show the figure in a window instead of only returning pixels.
        size: Image width and height in pixels.
    """

    def __init__(self, config: EnvConfig, human: bool = False, size: int = 480) -> None:
        import matplotlib

        if not human:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        self._plt = plt
        self.config = config
        self.human = human
        self.fig = plt.figure(figsize=(size / 100, size / 100), dpi=100)
        self.ax = self.fig.add_subplot(projection="3d")

    def _draw_arm(self, frames: np.ndarray, colour: str, width: float, alpha: float = 1.0) -> None:
        origins = frames[:, :3, 3]
        self.ax.plot(*origins.T, color=colour, linewidth=width, alpha=alpha, marker="o", markersize=2)

    def draw(self, sim) -> np.ndarray:
        """Draws the current state. Returns an RGB image. Shape: (H, W, 3), uint8."""
        ax = self.ax
        ax.cla()
        t = sim.t
        for arm in range(2):
            ref = forward_kinematics(sim.episode.target_q[t, arm], sim.base_poses[arm])
            self._draw_arm(ref, REFERENCE_COLOUR, 2.0, alpha=0.5)
            self._draw_arm(sim.fk.update(sim.q)[arm].copy(), CURRENT_COLOUR, 4.0)
            ax.scatter(*sim.target_pos[t, arm], color="black", marker="x", s=40)
        frames = sim.fk.update(sim.q)
        starts, ends = link_segments(frames)
        pairs = [(i, j) for i in range(3) for j in range(3)]
        dists = [np.linalg.norm(np.subtract(*closest_points(starts[0, i], ends[0, i], starts[1, j], ends[1, j])))
                 for i, j in pairs]
        i, j = pairs[int(np.argmin(dists))]
        a, b = closest_points(starts[0, i], ends[0, i], starts[1, j], ends[1, j])
        colour = "red" if sim.clearance < self.config.collision_threshold else "green"
        ax.plot(*np.stack([a, b]).T, color=colour, linestyle="--")
        ax.set_title(f"step {t}   clearance {sim.clearance * 1000:.1f} mm", fontsize=9)
        ax.set_xlim(-0.6, 0.6)
        ax.set_ylim(-0.6, 0.6)
        ax.set_zlim(-0.6, 0.6)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        self.fig.canvas.draw()
        image = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self._plt.pause(0.001)
        return image

    def close(self) -> None:
        """Closes the figure."""
        self._plt.close(self.fig)
