"""Closed-form batched segment-segment and capsule distances in torch (the ``torch`` collision backend).

The closest points of two segments ``p1 + s d1`` and ``p2 + t d2`` (``s, t`` in [0, 1]) follow Ericson, *Real-Time
Collision Detection*, §5.1.9, written branch-free with ``torch.where`` so that any batch shape runs as a handful of
elementwise kernels on CPU or GPU. Nearly parallel segments (``a e - b² <= eps · a e``) take ``s = 0``; the
following clamp-and-reproject steps then still give the exact distance. Degenerate (point) segments are guarded.

A capsule's signed surface distance is the segment distance minus both radii (negative when they interpenetrate),
which is what coal's capsule-capsule distance returns; :mod:`marl_arms.collision` keeps coal as the reference.
"""

from __future__ import annotations

import torch

from marl_arms.collision import LINK_FRAMES, SELF_PAIRS

PARALLEL_EPS = 1e-12
"""Relative threshold on ``a e - b²`` below which two segments count as parallel."""
_START_FRAMES = [a for a, _ in LINK_FRAMES]
_END_FRAMES = [b for _, b in LINK_FRAMES]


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
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = (d1 * d1).sum(-1), (d2 * d2).sum(-1)  # squared lengths
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    tiny = torch.finfo(a.dtype).tiny
    a_safe, e_safe = a.clamp_min(tiny), e.clamp_min(tiny)
    denom = a * e - b * b  # >= 0; zero for parallel segments
    parallel = denom <= PARALLEL_EPS * a * e
    # s on the infinite lines (or 0 when parallel), clamped to the first segment
    s = torch.where(parallel, torch.zeros_like(a), (b * f - c * e) / torch.where(parallel, a_safe, denom))
    s = s.clamp(0.0, 1.0)
    # t = (b s + f) / e: closest point on the second line to p1 + s d1; a point segment (e = 0) takes t = 0
    t_raw = torch.where(e > tiny, (b * s + f) / e_safe, torch.zeros_like(e))
    t = t_raw.clamp(0.0, 1.0)
    # where t was clamped, recompute s for that t: s = (b t - c) / a, clamped; a point segment (a = 0) takes s = 0
    s_re = torch.where(a > tiny, ((b * t - c) / a_safe).clamp(0.0, 1.0), torch.zeros_like(a))
    s = torch.where(t != t_raw, s_re, s)
    gap = r + s[..., None] * d1 - t[..., None] * d2  # (p1 + s d1) - (p2 + t d2)
    return (gap * gap).sum(-1).clamp_min(0.0).sqrt()


def link_segment_points(frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Start and end points of the three capsule links of each arm.

    Args:
        frames: World frame transforms. Shape: (..., 8, 4, 4).

    Returns:
        ``(starts, ends)``, each of shape (..., 3, 3): link index, then xyz.
    """
    origins = frames[..., :3, 3]
    return origins[..., _START_FRAMES, :], origins[..., _END_FRAMES, :]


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
    radii = torch.as_tensor(link_radii, dtype=frames.dtype, device=frames.device)
    starts, ends = link_segment_points(frames)  # (..., 2, 3, 3)
    s0, e0 = starts[..., 0, :, None, :], ends[..., 0, :, None, :]  # arm 0 link i: (..., 3, 1, 3)
    s1, e1 = starts[..., 1, None, :, :], ends[..., 1, None, :, :]  # arm 1 link j: (..., 1, 3, 3)
    pairs = segment_distance(s0, e0, s1, e1) - (radii[:, None] + radii[None, :])
    (i, j), = SELF_PAIRS
    self_d = segment_distance(starts[..., i, :], ends[..., i, :], starts[..., j, :], ends[..., j, :])
    return pairs, self_d - (radii[i] + radii[j])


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

