"""Batched 2-D segment geometry for the environments with obstacles (prey-predator, thesis A.5).

Segments are stored as four ``[S]`` tensors ``(ax, ay, sx, sy)``: start point ``a`` and direction
``s = b - a``.  Queries are "moving" segments ``p + t r`` (``t`` in ``[0, 1]``) given as four
tensors that broadcast against each other; every function broadcasts the query against all ``S``
segments at once (trailing dimension ``S``), so there is no Python loop over environments or
segments.
"""
from __future__ import annotations

import math
from typing import Sequence

import torch

__all__ = ["segments_tensors", "segment_hit_times", "any_segment_hit"]


def segments_tensors(segments: Sequence[Sequence[float]], dtype=torch.float32, device="cpu"):
    """``[(x1, y1, x2, y2), ...]`` -> ``(ax, ay, sx, sy)``, each of shape ``[S]``."""
    seg = torch.as_tensor(segments, dtype=torch.float64).reshape(-1, 4)
    a, b = seg[:, :2], seg[:, 2:]
    s = b - a
    return tuple(x.to(dtype=dtype, device=device).contiguous()
                 for x in (a[:, 0], a[:, 1], s[:, 0], s[:, 1]))


def segment_hit_times(px, py, rx, ry, segs, *, open_start: bool = False):
    """Where the query segments ``p + t r`` meet each obstacle segment.

    Args:
        px, py, rx, ry: query start and displacement, any broadcastable shape ``[...]``.
        segs: ``(ax, ay, sx, sy)`` from :func:`segments_tensors`, each ``[S]``.
        open_start: if ``True`` the query is the half-open segment ``t in (0, 1]``, i.e. a query
            that *starts on* an obstacle's line does not hit it (used for motion and look-ahead rays:
            a point lying on a segment may move away from it).  Otherwise ``t in [0, 1]``.

    Returns:
        ``(t, hit, side, within)``, all ``[..., S]``: ``t`` the parameter of the intersection along
        the query (``+inf`` where there is none), ``hit`` the bool mask of intersections (parallel
        and collinear pairs count as none, they have no area to cross), ``side = (a - p) x s``, whose
        sign tells on which side of the obstacle's line ``p`` lies (``0`` on it), and ``within``:
        the query's *line* meets the obstacle segment, i.e. the obstacle parameter ``u`` is in
        ``[0, 1]`` (end points included, so a chain vertex blocks).  ``within`` does not depend on
        the length of ``r``, so it also holds for any shortened move along the same line.
    """
    ax, ay, sx, sy = segs
    px, py, rx, ry = (v.unsqueeze(-1) for v in (px, py, rx, ry))
    wx, wy = ax - px, ay - py
    denom = rx * sy - ry * sx
    side = wx * sy - wy * sx          # (a - p) x s: its sign says on which side of the line p lies
    t = side / denom
    u = (wx * ry - wy * rx) / denom
    # denom == 0 gives inf/nan, which fails every comparison below: no explicit parallel test needed.
    start_ok = t > 0 if open_start else t >= 0
    within = (u >= 0) & (u <= 1)
    hit = start_ok & (t <= 1) & within
    return torch.where(hit, t, math.inf), hit, side, within


def any_segment_hit(px, py, rx, ry, segs) -> torch.Tensor:
    """``[...]`` bool: the closed query segment ``p -> p + r`` touches at least one segment."""
    return segment_hit_times(px, py, rx, ry, segs)[1].any(-1)
