"""Signed distances between every link capsule of both arms and every obstacle: coal (the referee) and torch.

For link ``l`` of arm ``a`` (the capsules of :mod:`marl_arms.robot.collision`) and obstacle ``k``
(:mod:`marl_arms.robot.obstacles`), the signed distance is the distance between the link's axis segment and the
obstacle's axis (a point for a sphere, a segment for a capsule) minus both radii; negative when they interpenetrate.

=======================  ====================================================================================
torch, sphere slots      point-segment distance, closed form: ``t = clamp((c - p)·d / d·d, 0, 1)``
torch, capsule slots     segment-segment distance, :func:`marl_arms.robot.segment_distance.segment_gap_xyz_first`
coal                     ``coal.Sphere`` / ``coal.Capsule`` and one ``ComputeDistance`` functor per pair
=======================  ====================================================================================

The torch kernels are branch-free elementwise ops over any batch; the slot kinds are fixed per batch, so the sphere
and the capsule slots each take one kernel call. :func:`link_obstacle_contacts` adds, per pair, the unit direction
from the link's closest axis point to the obstacle's (zero where the two axes meet, as coal's normal is then
undefined) and the closest points on both surfaces, the ones coal's ``DistanceResult`` reports. Shapes are batch
first ``(B, arm, link, obstacle)``; the ``*_xyz_first`` variants take the batched env's layout (xyz first, batch
last).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np
import torch

from marl_arms.robot.collision import AXIS_CONTACT, LINK_LENGTHS, NUM_LINKS, capsule_poses
from marl_arms.robot.fast_nearest_link import nearest_links
from marl_arms.robot.obstacles import SPHERE, Obstacle, ObstacleBatch
from marl_arms.robot.segment_distance import PARALLEL_EPS, segment_gap_xyz_first
from marl_arms.robot.torch_fk import TorchDualArmFK

NUM_ARMS = 2
LINK_START_FRAMES, LINK_END_FRAMES = (2, 4, 6), (3, 5, 7)
"""Frame origins at the start and the end of each link's segment (as :data:`marl_arms.robot.collision.LINK_FRAMES`)."""


@dataclass(frozen=True)
class ObstacleContacts:
    """Distances, directions and closest points of every (arm, link, obstacle) pair (world, metres).

    Attributes:
        distance: Signed surface distances. Shape: (B, 2, 3, n).
        normal: Unit vector from the link's closest axis point to the obstacle's; zero where the axes meet.
            Shape: (B, 2, 3, n, 3).
        link_points: Closest point on the link's surface. Shape: (B, 2, 3, n, 3).
        obstacle_points: Closest point on the obstacle's surface. Shape: (B, 2, 3, n, 3).
    """

    distance: torch.Tensor
    normal: torch.Tensor
    link_points: torch.Tensor
    obstacle_points: torch.Tensor


# ----------------------------------------------------------------------------------------------------------------
# torch
# ----------------------------------------------------------------------------------------------------------------


def link_segments_xyz_first(fk: TorchDualArmFK, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Link segments of both arms from joint angles laid out joint first.

    Args:
        fk: The arms' forward kinematics.
        q: Joint angles (rad). Shape: (7, 2, B).

    Returns:
        ``(starts, ends)``, each xyz first: (3, 2, 3, B) (xyz, arm, link, batch).
    """
    o = fk.origins_joint_first(q)
    return torch.stack([o[i] for i in LINK_START_FRAMES], 2), torch.stack([o[i] for i in LINK_END_FRAMES], 2)


def link_segments(fk: TorchDualArmFK, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`link_segments_xyz_first` batch first: ``q`` (B, 2, 7) -> starts, ends (B, 2, 3, 3)."""
    starts, ends = link_segments_xyz_first(fk, q.permute(2, 1, 0))
    return starts.permute(3, 1, 2, 0), ends.permute(3, 1, 2, 0)


def _xyz_first(obstacles: ObstacleBatch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The obstacles' axes and radii, xyz first: starts, ends (3, n, E) and radii (n, E) (contiguous copies: the
    kernels then read unit strides)."""
    starts, ends = (v.permute(2, 1, 0).contiguous() for v in (obstacles.starts, obstacles.ends))
    return starts, ends, obstacles.radii.T.contiguous()


def _links_xyz_first(points: torch.Tensor) -> torch.Tensor:
    """Link points (B, 2, 3, 3) as a contiguous (3, 2, 3, B)."""
    return points.permute(3, 1, 2, 0).contiguous()


def _slot_groups(kinds: tuple[str, ...]) -> tuple[list[int], list[int], list[int] | None]:
    """Sphere slot indices, capsule slot indices, and the order that puts ``spheres + capsules`` back into slot
    order (None when it already is)."""
    spheres = [k for k, kind in enumerate(kinds) if kind == SPHERE]
    capsules = [k for k, kind in enumerate(kinds) if kind != SPHERE]
    order = spheres + capsules
    inverse = [order.index(k) for k in range(len(kinds))]
    return spheres, capsules, None if inverse == list(range(len(kinds))) else inverse


def _dot(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Dot product over the leading xyz axis. Shape: (...,)."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def point_segment_gap_xyz_first(c: torch.Tensor, p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """Vector from the closest point of segment ``[p, q]`` to the point ``c`` (all broadcast, xyz first).

    Args:
        c: Points. Shape: (3, ...).
        p: Segment starts. Shape: (3, ...).
        q: Segment ends. Shape: (3, ...).

    Returns:
        ``c - (p + t d)`` with ``d = q - p`` and ``t = clamp((c - p)·d / d·d, 0, 1)`` (``t = 0`` for a point
        segment). Shape: (3, ...) (the broadcast batch shape).
    """
    d, w = q - p, c - p
    dd = _dot(d, d)
    t = (_dot(w, d) / dd.clamp_min(torch.finfo(dd.dtype).tiny)).clamp_(0.0, 1.0)
    return w - t * d


def link_obstacle_gaps_xyz_first(starts: torch.Tensor, ends: torch.Tensor, obstacles: ObstacleBatch
                                 ) -> torch.Tensor:
    """Vector from each link axis's closest point to each obstacle axis's closest point.

    Args:
        starts: Link segment starts. Shape: (3, 2, 3, B) (xyz, arm, link, batch).
        ends: Link segment ends. Shape: (3, 2, 3, B).
        obstacles: ``n`` slots for the same ``B`` episodes.

    Returns:
        The gaps (obstacle point minus link point). Shape: (3, 2, 3, n, B).
    """
    o_starts, o_ends, _ = _xyz_first(obstacles)
    spheres, capsules, inverse = _slot_groups(obstacles.kinds)
    p, q = starts[:, :, :, None], ends[:, :, :, None]  # (3, 2, 3, 1, B)
    if not obstacles.kinds:
        return starts.new_zeros(3, NUM_ARMS, NUM_LINKS, 0, starts.shape[-1])
    parts = []
    if spheres:
        parts.append(point_segment_gap_xyz_first(o_starts[:, None, None, spheres], p, q))
    if capsules:  # the obstacle first: a zero-length capsule is the kernel's guarded point segment
        parts.append(segment_gap_xyz_first(o_starts[:, None, None, capsules], o_ends[:, None, None, capsules], p, q))
    gap = parts[0] if len(parts) == 1 else torch.cat(parts, 3)
    return gap if inverse is None else gap[:, :, :, inverse]


def _radii_sum(link_radii: Sequence[float] | torch.Tensor, obstacles: ObstacleBatch) -> torch.Tensor:
    """Link radius plus obstacle radius of each pair, xyz-first batch layout. Shape: (1, 3, n, B)."""
    radii = torch.as_tensor(link_radii, dtype=obstacles.radii.dtype, device=obstacles.radii.device)
    return radii[None, :, None, None] + obstacles.radii.T[None, None]


def link_obstacle_distances_xyz_first(starts: torch.Tensor, ends: torch.Tensor,
                                      link_radii: Sequence[float] | torch.Tensor, obstacles: ObstacleBatch
                                      ) -> torch.Tensor:
    """Signed surface distances of every (arm, link, obstacle) pair, xyz-first inputs.

    Args:
        starts: Link segment starts. Shape: (3, 2, 3, B).
        ends: Link segment ends. Shape: (3, 2, 3, B).
        link_radii: Capsule radius of each link (upper arm, forearm, hand), metres. Shape: (3,).
        obstacles: ``n`` slots for the same ``B`` episodes.

    Returns:
        Distances (m). Shape: (2, 3, n, B).
    """
    gap = link_obstacle_gaps_xyz_first(starts, ends, obstacles)
    return _dot(gap, gap).clamp_min_(0.0).sqrt_() - _radii_sum(link_radii, obstacles)


def link_obstacle_distances(starts: torch.Tensor, ends: torch.Tensor, link_radii: Sequence[float] | torch.Tensor,
                            obstacles: ObstacleBatch) -> torch.Tensor:
    """Signed surface distances of every (arm, link, obstacle) pair.

    Args:
        starts: Link segment starts (world). Shape: (B, 2, 3, 3) (batch, arm, link, xyz).
        ends: Link segment ends. Shape: (B, 2, 3, 3).
        link_radii: Capsule radius of each link (upper arm, forearm, hand), metres. Shape: (3,).
        obstacles: ``n`` slots for the same ``B`` episodes.

    Returns:
        Distances (m), ``d[b, arm, link, k]``. Shape: (B, 2, 3, n).
    """
    d = link_obstacle_distances_xyz_first(_links_xyz_first(starts), _links_xyz_first(ends), link_radii, obstacles)
    return d.permute(3, 0, 1, 2)


def arm_obstacle_clearance(distance: torch.Tensor) -> torch.Tensor:
    """Each arm's clearance to the obstacles: the minimum over its links and all obstacles.

    Args:
        distance: :func:`link_obstacle_distances`. Shape: (B, 2, 3, n).

    Returns:
        Signed clearance (m; +inf without obstacles). Shape: (B, 2).
    """
    if distance.shape[-1] == 0:
        return distance.new_full(distance.shape[:2], float("inf"))
    return distance.flatten(-2).amin(-1)


def _closest_parameters(p1: torch.Tensor, q1: torch.Tensor, p2: torch.Tensor, q2: torch.Tensor
                        ) -> tuple[torch.Tensor, torch.Tensor]:
    """Parameters ``(s, t)`` of the closest points ``p1 + s d1`` and ``p2 + t d2`` of two segments (xyz first), by
    the steps of :func:`marl_arms.robot.segment_distance.segment_gap_xyz_first` (which returns only their gap)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, b, c, f = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2), _dot(d1, r), _dot(d2, r)
    tiny = torch.finfo(a.dtype).tiny
    a_safe, e_safe = a.clamp_min(tiny), e.clamp_min(tiny)
    denom = a * e - b * b
    parallel = denom <= PARALLEL_EPS * a * e
    s = torch.where(parallel, 0.0, (b * f - c * e) / torch.where(parallel, a_safe, denom)).clamp_(0.0, 1.0)
    t_raw = torch.where(e > tiny, (b * s + f) / e_safe, 0.0)
    t = t_raw.clamp(0.0, 1.0)
    s = torch.where(t != t_raw, torch.where(a > tiny, ((b * t - c) / a_safe).clamp_(0.0, 1.0), 0.0), s)
    return s, t


def _link_axis_points(starts: torch.Tensor, ends: torch.Tensor, obstacles: ObstacleBatch) -> torch.Tensor:
    """Closest point on each link's axis to each obstacle's axis. Shape: (3, 2, 3, n, B)."""
    o_starts, o_ends, _ = _xyz_first(obstacles)
    p, q = starts[:, :, :, None], ends[:, :, :, None]
    spheres, capsules, inverse = _slot_groups(obstacles.kinds)
    if not obstacles.kinds:
        return starts.new_zeros(3, NUM_ARMS, NUM_LINKS, 0, starts.shape[-1])
    parts = []
    if spheres:
        c = o_starts[:, None, None, spheres]
        parts.append(c - point_segment_gap_xyz_first(c, p, q))
    if capsules:
        _, t = _closest_parameters(o_starts[:, None, None, capsules], o_ends[:, None, None, capsules], p, q)
        parts.append(p + t * (q - p))
    points = parts[0] if len(parts) == 1 else torch.cat(parts, 3)
    return points if inverse is None else points[:, :, :, inverse]


def link_obstacle_contacts(starts: torch.Tensor, ends: torch.Tensor, link_radii: Sequence[float] | torch.Tensor,
                           obstacles: ObstacleBatch) -> ObstacleContacts:
    """Distances, directions and closest surface points of every (arm, link, obstacle) pair.

    Args:
        starts: Link segment starts (world). Shape: (B, 2, 3, 3).
        ends: Link segment ends. Shape: (B, 2, 3, 3).
        link_radii: Capsule radius of each link (upper arm, forearm, hand), metres. Shape: (3,).
        obstacles: ``n`` slots for the same ``B`` episodes.

    Returns:
        See :class:`ObstacleContacts`; ``distance`` equals :func:`link_obstacle_distances`.
    """
    s, e = _links_xyz_first(starts), _links_xyz_first(ends)
    gap = link_obstacle_gaps_xyz_first(s, e, obstacles)  # (3, 2, 3, n, B)
    axis = _dot(gap, gap).clamp_min_(0.0).sqrt_()
    normal = torch.where(axis > AXIS_CONTACT, gap / axis.clamp_min(AXIS_CONTACT), 0.0)
    link_radii = torch.as_tensor(link_radii, dtype=gap.dtype, device=gap.device)[:, None, None]  # (3, 1, 1)
    link_axis = _link_axis_points(s, e, obstacles)
    link_points = link_axis + link_radii * normal
    obstacle_points = link_axis + gap - obstacles.radii.T * normal
    batch_first = lambda v: v.permute(4, 1, 2, 3, 0)  # noqa: E731 - (3, 2, 3, n, B) -> (B, 2, 3, n, 3)
    distance = (axis - _radii_sum(link_radii[:, 0, 0], obstacles)).permute(3, 0, 1, 2)
    return ObstacleContacts(distance, batch_first(normal), batch_first(link_points), batch_first(obstacle_points))


# ----------------------------------------------------------------------------------------------------------------
# coal
# ----------------------------------------------------------------------------------------------------------------


def axis_rotation(axis: np.ndarray) -> np.ndarray:
    """A proper rotation whose third column is ``axis`` normalised (identity for a zero axis). Shape: (3, 3)."""
    norm = float(np.linalg.norm(axis))
    if norm == 0.0:
        return np.eye(3)
    z = axis / norm
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], 1)


def coal_obstacle_shape(obstacle: Obstacle) -> tuple[coal.ShapeBase, np.ndarray, np.ndarray]:
    """The coal shape of ``obstacle`` and its pose: ``(shape, rotation (3, 3), centre (3,))``.

    A ``coal.Capsule`` is centred on its frame with the axis along the local z axis and takes the *full* length.
    """
    start, end = (np.asarray(p, dtype=np.float64) for p in obstacle.segment())
    if obstacle.kind == SPHERE:
        return coal.Sphere(obstacle.radius), np.eye(3), start
    return coal.Capsule(obstacle.radius, float(np.linalg.norm(end - start))), axis_rotation(end - start), \
        0.5 * (start + end)


class CoalObstacleChecker:
    """Signed distances between the six link capsules and a set of obstacles with coal's per-pair functors.

    The shapes live as long as the functors (a functor whose shapes are collected computes wrong distances). Pairs
    are ordered ``(arm, link, obstacle)``; each call's arguments are bound once per :meth:`set_obstacles`.

    Args:
        link_radii: Capsule radius of each link (upper arm, forearm, hand), metres. Shape: (3,).
        obstacles: The obstacles (world).
    """

    def __init__(self, link_radii: Sequence[float], obstacles: Sequence[Obstacle] = ()) -> None:
        self.link_radii = tuple(float(r) for r in link_radii)
        self._links = [coal.Capsule(r, length) for r, length in zip(self.link_radii, LINK_LENGTHS)]
        self._link_transforms = [coal.Transform3s() for _ in range(NUM_ARMS * NUM_LINKS)]  # arm-major
        self._link_rotations = np.zeros((NUM_ARMS, NUM_LINKS, 3, 3))
        self._link_centres = np.zeros((NUM_ARMS, NUM_LINKS, 3))
        self._half_lengths, self._radii = 0.5 * np.array(LINK_LENGTHS), np.array(self.link_radii)
        self._request, self._result = coal.DistanceRequest(), coal.DistanceResult()
        self.set_obstacles(obstacles)

    def __getstate__(self) -> dict:
        return {"link_radii": self.link_radii, "obstacles": self.obstacles}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["link_radii"], state["obstacles"])

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Replaces the obstacles (builds their shapes, poses and one functor per (link, obstacle))."""
        self.obstacles = list(obstacles)
        built = [coal_obstacle_shape(o) for o in self.obstacles]
        self._shapes = [shape for shape, _, _ in built]
        self._rotations = [rotation for _, rotation, _ in built]
        self._obstacle_transforms = [coal.Transform3s(rotation, centre) for _, rotation, centre in built]
        self._functors = [[coal.ComputeDistance(link, shape) for shape in self._shapes] for link in self._links]
        self._calls = [(self._functors[k % NUM_LINKS][j], t_link, t_obstacle)
                       for k, t_link in enumerate(self._link_transforms)
                       for j, t_obstacle in enumerate(self._obstacle_transforms)]
        self._out = np.empty(len(self._calls))
        segments = np.array([o.segment() for o in self.obstacles], dtype=np.float64).reshape(-1, 2, 3)
        self._axes, self._centres = segments[:, 1] - segments[:, 0], segments.mean(1)
        self._nearest = np.zeros((NUM_ARMS, len(self.obstacles)), dtype=np.int64)

    def move_obstacles(self, centres: np.ndarray) -> None:
        """Moves every obstacle's axis midpoint to ``centres`` (n, 3) without rotating it."""
        self._centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3).copy()
        for transform, rotation, centre in zip(self._obstacle_transforms, self._rotations, self._centres):
            transform.setTransform(rotation, centre)

    def set_link_poses(self, rotations: np.ndarray, centres: np.ndarray) -> None:
        """Moves the six link capsules (:func:`marl_arms.robot.collision.capsule_poses`, vectorised by the caller).

        Args:
            rotations: Capsule rotations (arm, link), axis = third column. Shape: (2, 3, 3, 3).
            centres: Capsule centres (arm, link, xyz). Shape: (2, 3, 3).
        """
        self._link_rotations[...], self._link_centres[...] = rotations, centres
        for transform, rotation, centre in zip(self._link_transforms, rotations.reshape(-1, 3, 3),
                                               centres.reshape(-1, 3)):
            transform.setTransform(rotation, centre)

    def pose_distances(self) -> np.ndarray:
        """Signed distances at the last :meth:`set_link_poses`. Shape: (2, 3, n)."""
        req, res, out = self._request, self._result, self._out
        for k, (f, t_link, t_obstacle) in enumerate(self._calls):
            out[k] = f(t_link, t_obstacle, req, res)
        return out.reshape(NUM_ARMS, NUM_LINKS, -1).copy()

    def distances(self, frames: np.ndarray) -> np.ndarray:
        """Signed distances of every (arm, link, obstacle) pair.

        Args:
            frames: World frame transforms of both arms. Shape: (2, 8, 4, 4).

        Returns:
            Distances (m). Shape: (2, 3, n).
        """
        self.set_link_poses(*capsule_poses(frames))
        return self.pose_distances()

    def slot_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """Per arm and obstacle slot at the last :meth:`set_link_poses`, the clearance of its nearest link and the
        vector from that link's nearest surface point to the obstacle's: ``distance · normal`` (the two points lie
        ``distance`` apart along coal's normal, reversed when they interpenetrate).

        The nearest link comes from the compiled closed-form distance
        (:func:`~marl_arms.robot.fast_nearest_link.nearest_links`); coal measures only those ``2 n`` pairs, so the
        clearance is coal's own minimum over the links (up to a tie within rounding, where either link's distance
        is the minimum).

        Returns:
            ``(clearance (2, n), vector (2, n, 3))``.
        """
        n = len(self.obstacles)
        nearest_links(self._link_rotations, self._link_centres, self._half_lengths, self._radii,
                      self._centres - 0.5 * self._axes, self._axes, self._nearest)
        req, res, calls, distances, vectors = self._request, self._result, self._calls, [], []
        for arm, links in enumerate(self._nearest.tolist()):
            for k, link in enumerate(links):
                f, t_link, t_obstacle = calls[(arm * NUM_LINKS + link) * n + k]
                d = f(t_link, t_obstacle, req, res)
                x, y, z = res.normal.tolist()  # a view of the result: read before the next call
                distances.append(d)
                vectors += (d * x, d * y, d * z)
        return np.array(distances).reshape(NUM_ARMS, n), np.array(vectors).reshape(NUM_ARMS, n, 3)

    def contacts(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`distances` with coal's normal and nearest points.

        Args:
            frames: World frame transforms of both arms. Shape: (2, 8, 4, 4).

        Returns:
            ``(distance (2, 3, n), normal (2, 3, n, 3), link points (2, 3, n, 3), obstacle points (2, 3, n, 3))``;
            the normal points from the link to the obstacle.
        """
        self.set_link_poses(*capsule_poses(frames))
        req, res = self._request, self._result
        distance, vectors = np.empty(len(self._calls)), np.empty((3, len(self._calls), 3))
        for k, (f, t_link, t_obstacle) in enumerate(self._calls):
            distance[k] = f(t_link, t_obstacle, req, res)
            vectors[:, k] = res.normal, res.getNearestPoint1(), res.getNearestPoint2()
        shape = (NUM_ARMS, NUM_LINKS, -1)
        return distance.reshape(shape), *(v.reshape(*shape, 3) for v in vectors)


def coal_link_obstacle_distances(frames: np.ndarray, link_radii: Sequence[float], obstacles: ObstacleBatch
                                 ) -> np.ndarray:
    """coal's distances for a batch, the obstacles rebuilt per episode (a reference for tests, not a hot path).

    Args:
        frames: World frame transforms of both arms per episode. Shape: (B, 2, 8, 4, 4).
        link_radii: Capsule radius of each link (upper arm, forearm, hand), metres. Shape: (3,).
        obstacles: ``n`` slots for the same ``B`` episodes.

    Returns:
        Distances (m). Shape: (B, 2, 3, n).
    """
    checker = CoalObstacleChecker(link_radii)
    rotations, centres = capsule_poses(frames)  # vectorised over the batch
    out = np.empty((len(frames), NUM_ARMS, NUM_LINKS, obstacles.num_obstacles))
    for b in range(len(frames)):
        checker.set_obstacles(obstacles.episode(b))
        checker.set_link_poses(rotations[b], centres[b])
        out[b] = checker.pose_distances()
    return out
