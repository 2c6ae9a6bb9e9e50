"""Closed-form batched segment-segment and capsule distances in torch (the ``torch`` collision backend).

The closest points of two segments ``p1 + s d1`` and ``p2 + t d2`` (``s, t`` in [0, 1]) follow Ericson, *Real-Time
Collision Detection*, §5.1.9, written branch-free with ``torch.where`` so that any batch shape runs as a handful of
elementwise kernels on CPU or GPU. Nearly parallel segments (``a e - b² <= eps · a e``) take ``s = 0``; the
following clamp-and-reproject steps then still give the exact distance. Degenerate (point) segments are guarded.

A capsule's signed surface distance is the segment distance minus both radii (negative when they interpenetrate),
which is what coal's capsule-capsule distance returns; :mod:`marl_arms.robot.collision` keeps coal as the reference.
"""

from __future__ import annotations

import torch

from marl_arms.robot.collision import INTER_PAIRS, SELF_PAIRS, link_segments

PARALLEL_EPS = 1e-12
"""Relative threshold on ``a e - b²`` below which two segments count as parallel."""


def segment_distance(p1: torch.Tensor, q1: torch.Tensor, p2: torch.Tensor, q2: torch.Tensor) -> torch.Tensor:
    """Minimum distance between segments ``[p1, q1]`` and ``[p2, q2]`` (all inputs broadcast).

    Args:
        p1: Start of the first segments. Shape: (..., 3).
        q1: End of the first segments. Shape: (..., 3).
        p2: Start of the second segments. Shape: (..., 3).
        q2: End of the second segments. Shape: (..., 3).

    Returns:
        The distances (same unit as the inputs). Shape: (...,) (the broadcast batch shape).
    """
    return segment_distance_xyz_first(*(torch.movedim(v, -1, 0) for v in (p1, q1, p2, q2)))


def segment_distance_xyz_first(p1: torch.Tensor, q1: torch.Tensor, p2: torch.Tensor, q2: torch.Tensor
                               ) -> torch.Tensor:
    """:func:`segment_distance` with xyz on the *first* axis, the fast layout (dot products add three slices).

    Args:
        p1: Start of the first segments. Shape: (3, ...).
        q1: End of the first segments. Shape: (3, ...).
        p2: Start of the second segments. Shape: (3, ...).
        q2: End of the second segments. Shape: (3, ...).

    Returns:
        The distances. Shape: (...,) (the broadcast batch shape).
    """
    gap = segment_gap_xyz_first(p1, q1, p2, q2)
    return _dot(gap, gap).clamp_min_(0.0).sqrt_()


def segment_gap_xyz_first(p1: torch.Tensor, q1: torch.Tensor, p2: torch.Tensor, q2: torch.Tensor) -> torch.Tensor:
    """The vector between the closest points of two segments, from the second to the first, xyz first.

    Arguments as :func:`segment_distance_xyz_first` (shapes (3, ...)).

    Returns:
        ``(p1 + s d1) - (p2 + t d2)`` at the closest pair of points. Shape: (3, ...) (the broadcast batch shape).
    """
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = _dot(d1, d1), _dot(d2, d2)  # squared lengths
    b, c, f = _dot(d1, d2), _dot(d1, r), _dot(d2, r)
    tiny = torch.finfo(a.dtype).tiny
    a_safe, e_safe = a.clamp_min(tiny), e.clamp_min(tiny)
    denom = a * e - b * b  # >= 0; zero for parallel segments
    parallel = denom <= PARALLEL_EPS * a * e
    # s on the infinite lines (or 0 when parallel), clamped to the first segment
    s = torch.where(parallel, 0.0, (b * f - c * e) / torch.where(parallel, a_safe, denom)).clamp_(0.0, 1.0)
    # t = (b s + f) / e: closest point on the second line to p1 + s d1; a point segment (e = 0) takes t = 0
    t_raw = torch.where(e > tiny, (b * s + f) / e_safe, 0.0)
    t = t_raw.clamp(0.0, 1.0)
    # where t was clamped, recompute s for that t: s = (b t - c) / a, clamped; a point segment (a = 0) takes s = 0
    s_re = torch.where(a > tiny, ((b * t - c) / a_safe).clamp_(0.0, 1.0), 0.0)
    s = torch.where(t != t_raw, s_re, s)
    return r + s * d1 - t * d2  # (p1 + s d1) - (p2 + t d2)


def _dot(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Dot product over the leading xyz axis. Shape: (...,)."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _pair_tables() -> tuple[list[int], list[int], list[tuple[int, int]]]:
    """Segment indices (``arm * 3 + link``) of the 9 inter-arm pairs, then each arm's self pair."""
    pairs = [(i, 3 + j) for i, j in INTER_PAIRS] + [(3 * arm + i, 3 * arm + j) for arm in (0, 1) for i, j in SELF_PAIRS]
    links = [(a % 3, b % 3) for a, b in pairs]
    return [a for a, _ in pairs], [b for _, b in pairs], links


PAIR_FIRST, PAIR_SECOND, PAIR_LINKS = _pair_tables()
"""The 11 checked pairs: segment index (``arm * 3 + link``) of each side and the (link, link) radii they use."""
NUM_PAIRS = len(PAIR_FIRST)


def pair_radii(link_radii: torch.Tensor | tuple[float, float, float], like: torch.Tensor) -> torch.Tensor:
    """Sum of both radii of each of the 11 pairs, on ``like``'s dtype and device. Shape: (11, 1)."""
    radii = torch.as_tensor(link_radii, dtype=like.dtype, device=like.device)
    return (radii[[i for i, _ in PAIR_LINKS]] + radii[[j for _, j in PAIR_LINKS]])[:, None]


def pair_distances_xyz_first(starts: torch.Tensor, ends: torch.Tensor, radii_sum: torch.Tensor) -> torch.Tensor:
    """Signed distances of the 11 checked capsule pairs (9 inter-arm, then arm 0's and arm 1's self pair).

    Args:
        starts: Segment starts, xyz first, segment index ``arm * 3 + link``. Shape: (3, 6, B).
        ends: Segment ends. Shape: (3, 6, B).
        radii_sum: :func:`pair_radii`. Shape: (11, 1).

    Returns:
        Signed surface distances (m). Shape: (11, B).
    """
    first, second = starts.new_tensor(PAIR_FIRST, dtype=torch.long), starts.new_tensor(PAIR_SECOND, dtype=torch.long)
    return segment_distance_xyz_first(starts[:, first], ends[:, first], starts[:, second], ends[:, second]) - radii_sum


def capsule_pair_distances(frames: torch.Tensor, link_radii: torch.Tensor | tuple[float, float, float]
                           ) -> tuple[torch.Tensor, torch.Tensor]:
    """Signed link-surface distances of both arms: all inter-arm pairs and each arm's non-adjacent pair.

    Args:
        frames: World frame transforms of both arms. Shape: (..., 2, 8, 4, 4).
        link_radii: Capsule radius of each link (upper arm, forearm, hand), metres. Shape: (3,).

    Returns:
        ``(pairs, self_distance)``: ``pairs[..., i, j]`` between link i of arm 0 and link j of arm 1, shape
        (..., 3, 3); the self distance of each arm, shape (..., 2).
    """
    batch = frames.shape[:-4]
    starts, ends = link_segments(frames)  # (..., 2, 3, 3)
    starts, ends = (v.reshape(-1, 6, 3).permute(2, 1, 0) for v in (starts, ends))  # (3, 6, B)
    d = pair_distances_xyz_first(starts, ends, pair_radii(link_radii, frames))  # (11, B)
    pairs = d[:9].T.reshape(*batch, 3, 3)
    return pairs, d[9:].T.reshape(*batch, 2)

def capsule_distances(frames: torch.Tensor, link_radii: torch.Tensor | tuple[float, float, float]
                      ) -> tuple[torch.Tensor, torch.Tensor]:
    """Clearance and self distances of both arms, the torch twin of coal's capsule distances.

    Args:
        frames: World frame transforms of both arms. Shape: (..., 2, 8, 4, 4).
        link_radii: Capsule radius of each link (upper arm, forearm, hand), metres. Shape: (3,).

    Returns:
        ``(clearance, self_distance)``: the signed minimum over the 9 inter-arm pairs, shape (...,); the signed
        distance between each arm's upper arm and hand, shape (..., 2).
    """
    pairs, self_d = capsule_pair_distances(frames, link_radii)
    return pairs.flatten(-2).amin(-1), self_d

