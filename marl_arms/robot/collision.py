"""Capsule model of the two arms and exact signed distances between link surfaces, computed with coal.

Every non-degenerate link of Table 1 is a capsule around the segment between two frame origins:

=====  ==========  ================  ===========  ======================
index  link        segment (frames)  length (m)   capsule axis
=====  ==========  ================  ===========  ======================
0      upper_arm   o_2 -> o_3        0.30         z_2
1      forearm     o_4 -> o_5        0.25         z_4
2      hand        o_6 -> o_7        0.10         x_7
=====  ==========  ================  ===========  ======================

The **clearance** is the signed minimum distance between any link surface of arm 0 and any of arm 1 (all 9 pairs;
negative when capsules interpenetrate). The **separation direction** is the unit vector from arm 0's closest link
point to arm 1's, along the axis of the closest pair (coal's ``normal``; zero where the two link axes meet). The
**self distance** of an arm is the signed distance between its non-adjacent links (upper arm and hand). A collision
is a distance below the threshold ``D``.

coal has no batched API: :class:`CoalCollisionChecker` builds shapes and per-pair distance functors once, and each
call updates the six transforms in place from rotations and centres computed vectorised over all links.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

from marl_arms.backend import Array
from marl_arms.robot.kinematics import FOREARM_LENGTH, HAND_LENGTH, UPPER_ARM_LENGTH

LINK_NAMES = ("upper_arm", "forearm", "hand")
LINK_FRAMES = ((2, 3), (4, 5), (6, 7))
"""(start frame, end frame) of each link's segment."""
LINK_LENGTHS = (UPPER_ARM_LENGTH, FOREARM_LENGTH, HAND_LENGTH)
NUM_LINKS = len(LINK_NAMES)
SELF_PAIRS = ((0, 2),)
"""Non-adjacent link pairs of one arm, checked for self-collision."""
INTER_PAIRS = tuple((i, j) for i in range(NUM_LINKS) for j in range(NUM_LINKS))
"""All (arm-0 link, arm-1 link) pairs."""
AXIS_CONTACT = 1e-6
"""Axis distance (m) below which two links' axes meet and the separation direction is set to zero."""


def link_segments(frames: Array) -> tuple[Array, Array]:
    """Segment end points of the capsule links.

    Args:
        frames: Frame transforms of each arm (world). Shape: (..., 8, 4, 4).

    Returns:
        ``(starts, ends)``, each of shape (..., 3, 3): link index, then xyz.
    """
    origins = frames[..., :3, 3]
    return origins[..., [a for a, _ in LINK_FRAMES], :], origins[..., [b for _, b in LINK_FRAMES], :]


def capsule_poses(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Capsule rotations and centres of the links (numpy).

    Args:
        frames: World frame transforms. Shape: (..., 8, 4, 4).

    Returns:
        ``(rotations, centres)`` of shapes (..., 3, 3, 3) and (..., 3, 3); the capsule axis is the rotation's third
        column: ``z_2``, ``z_4`` and, for the hand, ``x_7`` (columns ``y_7, z_7, x_7``, a proper rotation).
    """
    hand = frames[..., 7, :3, :3][..., [1, 2, 0]]
    rotations = np.stack([frames[..., 2, :3, :3], frames[..., 4, :3, :3], hand], -3)
    starts, ends = link_segments(frames)
    return np.ascontiguousarray(rotations), 0.5 * (starts + ends)


@dataclass(frozen=True)
class Distances:
    """Signed distances of one configuration of both arms (metres).

    Attributes:
        clearance: Minimum over the 9 inter-arm pairs.
        pairs: Inter-arm distances, ``pairs[i, j]`` between link i of arm 0 and link j of arm 1. Shape: (3, 3).
        self_distance: Per arm, the minimum over its non-adjacent link pairs. Shape: (2,).
    """

    clearance: float
    pairs: np.ndarray
    self_distance: np.ndarray


class CoalCollisionChecker:
    """Signed link-surface distances of the two arms with coal's exact capsule-capsule distance.

    Args:
        link_radii: Capsule radius of each link (upper arm, forearm, hand), metres. Shape: (3,).
    """

    def __init__(self, link_radii: tuple[float, float, float]) -> None:
        self.link_radii = tuple(float(r) for r in link_radii)
        self._build()

    def _build(self) -> None:
        self._bound = None
        self._shapes = shapes = [coal.Capsule(r, length) for r, length in zip(self.link_radii, LINK_LENGTHS)]
        self._inter = [coal.ComputeDistance(shapes[i], shapes[j]) for i, j in INTER_PAIRS]
        self._self = [coal.ComputeDistance(shapes[i], shapes[j]) for i, j in SELF_PAIRS]
        self._transforms = [[coal.Transform3s() for _ in range(NUM_LINKS)] for _ in range(2)]
        self._request = coal.DistanceRequest()
        self._result = coal.DistanceResult()
        self._pairs = np.zeros(len(INTER_PAIRS))
        self._bound: tuple | None = None
        t0, t1 = self._transforms  # long-lived transforms, updated in place: bind each call's arguments once
        self._inter_calls = [(f, t0[i], t1[j], self.link_radii[i] + self.link_radii[j])
                             for f, (i, j) in zip(self._inter, INTER_PAIRS)]
        (i, j), f = SELF_PAIRS[0], self._self[0]
        self._self_calls = [(f, t[i], t[j]) for t in self._transforms]

    def __getstate__(self) -> dict:
        return {"link_radii": self.link_radii}

    def __setstate__(self, state: dict) -> None:
        self.link_radii = state["link_radii"]
        self._build()

    def set_poses(self, rotations: np.ndarray, centres: np.ndarray) -> None:
        """Moves the six capsules.

        Args:
            rotations: Capsule rotations (arm, link), capsule axis = third column. Shape: (2, 3, 3, 3).
            centres: Capsule centres (arm, link, xyz). Shape: (2, 3, 3).
        """
        if self._bound is None or self._bound[0] is not rotations or self._bound[1] is not centres:
            views = [(self._transforms[a][k].setTransform, rotations[a, k], centres[a, k])
                     for a in range(2) for k in range(NUM_LINKS)]
            self._bound = (rotations, centres, views)
        for set_transform, rotation, centre in self._bound[2]:
            set_transform(rotation, centre)

    def distances(self, frames: np.ndarray) -> Distances:
        """Signed distances for one configuration.

        Args:
            frames: World frame transforms of both arms. Shape: (2, 8, 4, 4).

        Returns:
            The clearance, the 3x3 inter-arm distances and the two self distances.
        """
        self.set_poses(*capsule_poses(frames))
        t0, t1 = self._transforms
        req, res = self._request, self._result
        for k, (i, j) in enumerate(INTER_PAIRS):
            self._pairs[k] = self._inter[k](t0[i], t1[j], req, res)
        self_d = np.array(
            [min(f(t[i], t[j], req, res) for f, (i, j) in zip(self._self, SELF_PAIRS)) for t in self._transforms]
        )
        return Distances(float(self._pairs.min()), self._pairs.reshape(NUM_LINKS, NUM_LINKS).copy(), self_d)

    def clearance_and_self(self) -> tuple[float, float, float]:
        """Distances at the poses of the last :meth:`set_poses`: ``(clearance, self distance arm 0, arm 1)``."""
        return self.clearance_self_and_direction()[:3]

    def clearance_self_and_direction(self) -> tuple[float, float, float, np.ndarray]:
        """:meth:`clearance_and_self` and the separation direction (world, unit, arm 0 -> arm 1; shape (3,))."""
        req, res = self._request, self._result
        clearance, best = np.inf, self._inter_calls[0]
        for call in self._inter_calls:
            d = call[0](call[1], call[2], req, res)
            if d < clearance:
                clearance, best = d, call
        if clearance + best[3] < AXIS_CONTACT:
            direction = np.zeros(3)  # the link axes meet: no direction
        else:
            best[0](best[1], best[2], req, res)  # the closest pair once more: the result holds the last call only
            direction = np.array(res.normal)  # a copy: the result's vector is overwritten by the next call
        (f, a, b), (g, c, e) = self._self_calls
        return clearance, f(a, b, req, res), g(c, e, req, res), direction
