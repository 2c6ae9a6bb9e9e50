"""Matplotlib drawing of the two arms, their targets and the clearance (the paper's Fig. 4 colours, per arm).

Each arm has its own colour: arm_0 magenta, arm_1 orange (current links, drawn as thick lines, and its target, a
cross of the same colour). The reference pose that generates each target is blue, as in the paper (dark blue for
arm_0, light blue for arm_1), drawn thin and dashed. The torso (the line between the shoulders and a spine below
it) and each arm's base are grey. The closest pair of link points is joined by a dotted line (green above D, red
below). Obstacles (the simulator's ``obstacles``, an :class:`~marl_arms.envs.obstacle_episode.ObstaclePath`, at its
step ``t``) are light shaded surfaces: a sphere, or a capsule as a cylinder closed by two half-spheres; static ones
brown, moving ones purple with the path of their centre over the whole episode dashed and a dot where it is now
(:data:`OBSTACLE_COLOURS`). A header above the plot gives an optional label (left; the GIF's ``episode k/n``), the
step (right), each arm's position error and the clearance; the legend sits below the plot, two entries per row (three
with obstacles: the two arms, then the obstacles). Without obstacles nothing of theirs is drawn, so the frame is the
same as before they existed. Fonts scale with the image size (:data:`FONT_POINTS_PER_PIXEL`), so header, plot and
legend keep their places at any size.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from marl_arms.config import EnvConfig
from marl_arms.robot.collision import link_segments
from marl_arms.robot.kinematics import forward_kinematics

if TYPE_CHECKING:
    from matplotlib.artist import Artist

    from marl_arms.envs.obstacle_episode import ObstaclePath

CURRENT_COLOURS = ("#d01c8b", "#f28e2b")
"""Current links and target of arm_0 (magenta) and arm_1 (orange)."""
REFERENCE_COLOURS = ("#1f3fbf", "#6baed6")
"""Reference pose of arm_0 (dark blue) and arm_1 (light blue)."""
TORSO_COLOUR = "#7f7f7f"
OBSTACLE_COLOURS = ("#8c564b", "#6a3d9a")
"""Static obstacles (brown) and moving ones (purple): their surfaces, a moving one's path and current position."""
OBSTACLE_ALPHA = 0.35
"""Opacity of an obstacle's surface (the links behind it stay visible)."""
FONT_POINTS_PER_PIXEL = 1 / 64
"""Header font size (points) per pixel of image width: 10 pt at 640 px (the tick labels and legend are smaller)."""
AXES_BOX = (0.0, 0.09, 1.0, 0.8)
"""The 3-D plot's rectangle in figure coordinates (left, bottom, width, height): the header above, the legend below."""
HEADER_ROWS = (0.985, 0.95, 0.915)
"""Top of each header line in figure coordinates: label and step, the errors, the clearance."""


def closest_points(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments p0-p1 and q0-q1 (sampled; for drawing only)."""
    s = np.linspace(0.0, 1.0, 41)[:, None]
    a, b = p0 + (p1 - p0) * s, q0 + (q1 - q0) * s
    d = ((a[:, None] - b[None]) ** 2).sum(-1)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    return a[i], b[j]


def capsule_surface(start: np.ndarray, end: np.ndarray, radius: float, around: int = 16,
                    rows: int = 7) -> np.ndarray:
    """Grid of points on a capsule's surface: the half-sphere around ``start``, the cylinder, the one around ``end``.

    A sphere is the capsule with ``start == end`` (its equator once: one ring fewer). For ``plot_surface``.

    Args:
        start: Axis start. Shape: (3,).
        end: Axis end. Shape: (3,).
        radius: Radius (m).
        around: Points per ring (around the axis).
        rows: Rings per half-sphere, tip to equator.

    Returns:
        The points, ring after ring from the tip beyond ``start``. Shape: (2 * rows, around, 3), or
        (2 * rows - 1, around, 3) for a sphere.
    """
    axis = end - start
    length = float(np.linalg.norm(axis))
    d = axis / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    e1 = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    # polar angle from the axis' backward direction: 0 (tip beyond start) .. pi/2 (equator) .. pi (tip beyond end)
    polar = np.linspace(0.0, np.pi, 2 * rows - 1)
    along = -radius * np.cos(polar)
    if length > 1e-9:  # the equator twice, once at each end: the cylinder joins them
        polar = np.insert(polar, rows, np.pi / 2)
        along = -radius * np.cos(polar) + np.where(np.arange(polar.size) >= rows, length, 0.0)
    u = np.linspace(0.0, 2 * np.pi, around)
    ring = np.cos(u)[:, None] * e1 + np.sin(u)[:, None] * e2  # (around, 3)
    return start + along[:, None, None] * d + (radius * np.sin(polar))[:, None, None] * ring


class ArmRenderer:
    """Draws :class:`~marl_arms.envs.simulator.DualArmSim` states.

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
        self.font = size * FONT_POINTS_PER_PIXEL
        self.fig = plt.figure(figsize=(size / 100, size / 100), dpi=100)
        self.ax = self.fig.add_axes(AXES_BOX, projection="3d")
        top, errors, clearance = HEADER_ROWS
        text = {"fontsize": self.font, "va": "top"}
        self._label = self.fig.text(0.02, top, "", ha="left", **text)
        self._step = self.fig.text(0.98, top, "", ha="right", **text)
        self._errors = self.fig.text(0.5, errors, "", ha="center", **text)
        self._clearance = self.fig.text(0.5, clearance, "", ha="center", **text)

    def _draw_arm(self, frames: np.ndarray, colour: str, width: float, style: str = "-", alpha: float = 1.0,
                  label: str | None = None) -> None:
        origins = frames[:, :3, 3]
        self.ax.plot(*origins.T, color=colour, linewidth=width, linestyle=style, alpha=alpha, marker="o",
                     markersize=2, label=label)

    def _draw_torso(self, base_poses: np.ndarray) -> None:
        shoulders = base_poses[:, :3, 3]
        middle = shoulders.mean(0)
        self.ax.plot(*shoulders.T, color=TORSO_COLOUR, linewidth=6, solid_capstyle="round")
        self.ax.plot(*np.stack([middle, middle - [0.0, 0.0, 0.45]]).T, color=TORSO_COLOUR, linewidth=8)
        self.ax.scatter(*shoulders.T, color=TORSO_COLOUR, marker="s", s=40)

    def _draw_obstacles(self, obstacles: ObstaclePath, t: int) -> list[Artist]:
        """Draws ``obstacles`` at step ``t``. Returns the legend handles of the kinds present."""
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        t = min(t, obstacles.num_steps - 1)
        moving = np.asarray(obstacles.moving, dtype=bool)
        for k in range(len(obstacles.kinds)):
            colour = OBSTACLE_COLOURS[int(moving[k])]
            surface = capsule_surface(obstacles.starts[t, k], obstacles.ends[t, k], float(obstacles.radii[k]))
            self.ax.plot_surface(*surface.transpose(2, 0, 1), color=colour, alpha=OBSTACLE_ALPHA, linewidth=0)
            if moving[k]:
                path = 0.5 * (obstacles.starts[:, k] + obstacles.ends[:, k])  # its centres at steps 0..T
                self.ax.plot(*path.T, color=colour, linestyle="--", linewidth=1)
                self.ax.plot(*path[t:t + 1].T, color=colour, marker="o", markersize=4)
        handles = []
        if not moving.all():
            # a surface shows its front over its back: about twice its opacity
            handles.append(Patch(color=OBSTACLE_COLOURS[0], alpha=1 - (1 - OBSTACLE_ALPHA) ** 2, label="obstacle"))
        if moving.any():
            handles.append(Line2D([], [], color=OBSTACLE_COLOURS[1], linestyle="--", linewidth=1, marker="o",
                                  markersize=4, label="moving obstacle (path)"))
        return handles

    def _closest_pair(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        starts, ends = link_segments(frames)
        pairs = [(i, j) for i in range(3) for j in range(3)]
        dists = [np.linalg.norm(np.subtract(*closest_points(starts[0, i], ends[0, i], starts[1, j], ends[1, j])))
                 for i, j in pairs]
        i, j = pairs[int(np.argmin(dists))]
        return closest_points(starts[0, i], ends[0, i], starts[1, j], ends[1, j])

    def _draw_header(self, label: str, t: int, error_mm: np.ndarray, clearance: float) -> None:
        d = self.config.collision_threshold
        self._label.set_text(label)
        self._step.set_text(f"step {t}/{self.config.max_steps}")
        self._errors.set_text(f"error arm_0 {error_mm[0]:.1f} mm, arm_1 {error_mm[1]:.1f} mm")
        self._clearance.set_text(f"clearance {clearance * 1000:.1f} mm (D = {d * 1000:.0f} mm)")
        self._clearance.set_color("red" if clearance < d else "black")

    def draw(self, sim, label: str = "") -> np.ndarray:
        """Draws the current state, with ``label`` at the header's left. Returns an RGB image. Shape: (H, W, 3),
        uint8."""
        ax = self.ax
        ax.cla()
        t = sim.t
        self._draw_torso(sim.base_poses)
        frames = sim.fk.update(sim.q).copy()
        for arm in range(2):
            ref = forward_kinematics(sim.episode.target_q[t, arm], sim.base_poses[arm])
            self._draw_arm(ref, REFERENCE_COLOURS[arm], 1.5, "--", 0.9, f"arm_{arm} reference")
            self._draw_arm(frames[arm], CURRENT_COLOURS[arm], 4.5, label=f"arm_{arm}")
            ax.scatter(*sim.target_pos[t, arm], color=CURRENT_COLOURS[arm], marker="X", s=70, edgecolors="black",
                       linewidths=0.5)
        a, b = self._closest_pair(frames)
        colour = "red" if sim.clearance < self.config.collision_threshold else "green"
        ax.plot(*np.stack([a, b]).T, color=colour, linestyle=":", linewidth=2)
        error = np.linalg.norm(sim.target_pos[t] - frames[:, -1, :3, 3], axis=-1) * 1000
        self._draw_header(label, t, error, float(sim.clearance))
        obstacles = getattr(sim, "obstacles", None)
        extra = self._draw_obstacles(obstacles, t) if obstacles is not None and len(obstacles.kinds) else []
        for old in self.fig.legends:
            old.remove()
        handles, labels = ax.get_legend_handles_labels()
        self.fig.legend(handles + extra, labels + [h.get_label() for h in extra], loc="lower center",
                        ncol=3 if extra else 2, fontsize=0.9 * self.font, frameon=False, borderaxespad=0.3,
                        columnspacing=1.5)
        ticks = (-0.5, 0.0, 0.5)
        for name in "xyz":
            getattr(ax, f"set_{name}lim")(-0.6, 0.6)
            getattr(ax, f"set_{name}ticks")(ticks)
            getattr(ax, f"set_{name}label")(f"{name} (m)", fontsize=0.9 * self.font, labelpad=-0.2 * self.font)
        ax.tick_params(axis="both", labelsize=0.8 * self.font, pad=0)
        self.fig.canvas.draw()
        image = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self._plt.pause(0.001)
        return image

    def close(self) -> None:
        """Closes the figure."""
        self._plt.close(self.fig)
