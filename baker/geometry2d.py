"""2-D triangle predicates shared by the UV rasteriser and the height buffer (numba)."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _axis_separates(nx, ny, t0, t1, t2, x0, y0, x1, y1, strict):
    """True when the projections of a triangle and a box on axis (nx, ny) are disjoint
    (or, with ``strict``, only touch)."""
    tmin = min(t0, t1, t2)
    tmax = max(t0, t1, t2)
    c0 = nx * x0 + ny * y0
    c1 = nx * x1 + ny * y0
    c2 = nx * x1 + ny * y1
    c3 = nx * x0 + ny * y1
    bmin = min(min(c0, c1), min(c2, c3))
    bmax = max(max(c0, c1), max(c2, c3))
    if strict:
        return tmax <= bmin or tmin >= bmax
    return tmax < bmin or tmin > bmax


@numba.njit(cache=True, inline="always")
def _edge(k, ax, ay, bx, by, cx, cy):
    """Start and end of edge k of triangle abc: ab, bc, ca."""
    if k == 0:
        return ax, ay, bx, by
    if k == 1:
        return bx, by, cx, cy
    return cx, cy, ax, ay


@numba.njit(cache=True)
def triangle_overlaps_box(ax, ay, bx, by, cx, cy, x0, y0, x1, y1, strict):
    """Separating-axis test of a 2-D triangle against the box [x0, x1] x [y0, y1].

    With ``strict`` the two must share area (touching is not overlap: the UV
    rasteriser's rule, so a chart claims only texels it covers).  Otherwise
    touching counts, which keeps degenerate triangles (a vertical wall seen
    from above is a segment) and makes the height buffer conservative; a zero
    edge gives a zero axis, which never separates.
    """
    if strict:
        if max(ax, bx, cx) <= x0 or min(ax, bx, cx) >= x1:
            return False
        if max(ay, by, cy) <= y0 or min(ay, by, cy) >= y1:
            return False
    elif max(ax, bx, cx) < x0 or min(ax, bx, cx) > x1:
        return False
    elif max(ay, by, cy) < y0 or min(ay, by, cy) > y1:
        return False
    # the three edge normals
    for k in range(3):
        px, py, qx, qy = _edge(k, ax, ay, bx, by, cx, cy)
        nx = py - qy
        ny = qx - px
        if _axis_separates(nx, ny, nx * ax + ny * ay, nx * bx + ny * by, nx * cx + ny * cy,
                           x0, y0, x1, y1, strict):
            return False
    return True


@numba.njit(cache=True)
def closest_barycentric(px, py, ax, ay, bx, by, cx, cy):
    """Barycentric weights (wa, wb, wc) of the point of triangle abc nearest to p.

    The triangle must not be degenerate.  Inside points return their own
    weights; outside points are clamped to the nearest edge point.
    """
    det = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
    wb = ((px - ax) * (cy - ay) - (cx - ax) * (py - ay)) / det
    wc = ((bx - ax) * (py - ay) - (px - ax) * (by - ay)) / det
    wa = 1.0 - wb - wc
    if wa >= 0.0 and wb >= 0.0 and wc >= 0.0:
        return wa, wb, wc
    best = np.inf
    ra = rb = rc = 0.0
    for k in range(3):
        sx, sy, ex, ey = _edge(k, ax, ay, bx, by, cx, cy)
        dx = ex - sx
        dy = ey - sy
        length2 = dx * dx + dy * dy
        t = 0.0 if length2 == 0.0 else ((px - sx) * dx + (py - sy) * dy) / length2
        t = min(1.0, max(0.0, t))
        qx = sx + t * dx - px
        qy = sy + t * dy - py
        d2 = qx * qx + qy * qy
        if d2 < best:
            best = d2
            if k == 0:
                ra, rb, rc = 1.0 - t, t, 0.0
            elif k == 1:
                ra, rb, rc = 0.0, 1.0 - t, t
            else:
                ra, rb, rc = t, 0.0, 1.0 - t
    return ra, rb, rc
