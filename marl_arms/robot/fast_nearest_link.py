"""Which link of each arm is nearest to each obstacle, compiled (numba): the ParallelEnv's per-step prefilter.

coal (the referee) then measures only these ``2 n`` pairs, with their normals, instead of all ``6 n``
(:meth:`marl_arms.robot.obstacle_distance.CoalObstacleChecker.slot_contacts`). The segment distance is Ericson's
(*Real-Time Collision Detection*, §5.1.9), the scalar twin of
:func:`marl_arms.robot.segment_distance.segment_gap_xyz_first`, with the obstacle as the first segment (a sphere is
its guarded point segment); only its argmin over the links is used, so every distance the env reports is still
coal's.
"""

from __future__ import annotations

import math

import numba
import numpy as np

PARALLEL_EPS = 1e-12
"""As :data:`marl_arms.robot.segment_distance.PARALLEL_EPS`."""


@numba.njit(cache=True, inline="always")
def _segment_distance(p1, d1, p2, d2):  # pragma: no cover - compiled
    """Distance between segments ``p1 + s d1`` and ``p2 + t d2`` (s, t in [0, 1]); inputs (3,) arrays. The first
    may be a point (``d1 = 0``, a sphere), the second may not (a link)."""
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    r0, r1, r2 = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    c = d1[0] * r0 + d1[1] * r1 + d1[2] * r2
    f = d2[0] * r0 + d2[1] * r1 + d2[2] * r2
    tiny = 2.2250738585072014e-308
    denom = a * e - b * b
    s = 0.0 if denom <= PARALLEL_EPS * a * e else min(max((b * f - c * e) / denom, 0.0), 1.0)
    t_raw = (b * s + f) / e if e > tiny else 0.0
    t = min(max(t_raw, 0.0), 1.0)
    if t != t_raw:
        s = min(max((b * t - c) / a, 0.0), 1.0) if a > tiny else 0.0
    g0, g1, g2 = r0 + s * d1[0] - t * d2[0], r1 + s * d1[1] - t * d2[1], r2 + s * d1[2] - t * d2[2]
    return math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)


@numba.njit(cache=True)
def nearest_links(rotations, centres, half_lengths, link_radii, obstacle_starts, obstacle_axes,
                  out):  # pragma: no cover - compiled
    """Per arm and obstacle, the link whose capsule surface is nearest to the obstacle's axis.

    Args:
        rotations: Link capsule rotations, the axis as third column. Shape: (2, 3, 3, 3).
        centres: Link capsule centres. Shape: (2, 3, 3).
        half_lengths: Half of each link's axis length (m). Shape: (3,).
        link_radii: Each link's capsule radius (m). Shape: (3,).
        obstacle_starts: Obstacle axis starts (world). Shape: (n, 3).
        obstacle_axes: Obstacle axis end minus start (zero for a sphere). Shape: (n, 3).
        out: Written: the nearest link's index (0 upper arm, 1 forearm, 2 hand). Shape: (2, n), integer.
    """
    p1, d1 = np.empty(3), np.empty(3)
    for arm in range(2):
        for k in range(obstacle_starts.shape[0]):
            best, best_link = np.inf, 0
            for link in range(3):
                for x in range(3):
                    half = half_lengths[link] * rotations[arm, link, x, 2]
                    p1[x], d1[x] = centres[arm, link, x] - half, 2.0 * half
                gap = _segment_distance(obstacle_starts[k], obstacle_axes[k], p1, d1) - link_radii[link]
                if gap < best:
                    best, best_link = gap, link
            out[arm, k] = best_link
