"""Texels to world: conservative UV-space rasterisation of the lightmap atlas.

Every texel whose square shares area with a triangle gets a sample: the texel
centre when the centre is inside the triangle, else the triangle point nearest
to the centre; samples on an edge are moved a hair inside (``EDGE_INSET``).  Where several triangles claim a texel, the nearest sample wins
(centre-inside samples have distance 0; ties go to the first triangle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .geometry2d import closest_barycentric, triangle_overlaps_box


#: fraction of the way to the centroid that samples on an edge are moved
EDGE_INSET = 1e-3


@dataclass
class Texels:
    """The baked texels of an atlas, as flat arrays of length N.

    Attributes
    ----------
    page, x, y : (N,) int32
        Atlas page, column and row (row 0 is the top of the image).
    position : (N, 3) float64
        World position relative to the scene centre, metres (z up).
    normal : (N, 3) float64
        Unit interpolated normal.
    face_normal : (N, 3) float64
        Unit geometric normal of the sampled triangle.
    face : (N,) int64
        Index of the sampled triangle in the concatenated face list.
    barycentric : (N, 3) float64
        The sample's weights of the triangle's corners (position and normal
        are interpolated with them).
    centre_inside : (N,) bool
        True where the texel centre lies inside the triangle (False: a
        partly covered texel whose sample was clamped into the triangle).
    degenerate_faces : int
        Triangles skipped because their UV area is zero.
    """

    page: np.ndarray
    x: np.ndarray
    y: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    face_normal: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    centre_inside: np.ndarray
    degenerate_faces: int

    def __len__(self) -> int:
        return len(self.page)


def rasterise_atlas(uv: np.ndarray, face_page: np.ndarray, corners: np.ndarray,
                    corner_normals: np.ndarray, pages: int, width: int, height: int) -> Texels:
    """Rasterise all triangles into the atlas pages.

    Parameters
    ----------
    uv : (F, 3, 2) float
        Lightmap UVs of each corner, 0..1 of its page.
    face_page : (F,) int
        Atlas page of each triangle.
    corners : (F, 3, 3) float64
        World positions of each corner relative to the scene centre, metres.
    corner_normals : (F, 3, 3) float
        Normals to interpolate (zero rows fall back to the face normal).
    pages, width, height : int
        Atlas page count and page size in texels.
    """
    uv_px = np.ascontiguousarray(uv, np.float64) * np.array([width, height], np.float64)
    face_of = np.full((pages, height, width), -1, np.int64)
    dist = np.full((pages, height, width), np.inf, np.float64)
    weights = np.zeros((pages, height, width, 3), np.float64)
    degenerate = _rasterise(uv_px, np.ascontiguousarray(face_page, np.int64), face_of, dist,
                            weights)
    page, y, x = np.nonzero(face_of >= 0)
    face = face_of[page, y, x]
    w = weights[page, y, x]
    position = np.einsum("nk,nkc->nc", w, corners[face])
    normal = np.einsum("nk,nkc->nc", w, corner_normals[face].astype(np.float64))
    tri = corners[face]
    face_normal = _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    normal = _unit(normal)
    # zero interpolated normals (opposite corners cancel) fall back to the face's
    flat = ~normal.any(axis=1)
    normal[flat] = face_normal[flat]
    return Texels(page=page.astype(np.int32), x=x.astype(np.int32), y=y.astype(np.int32),
                  position=position, normal=normal, face_normal=face_normal, face=face,
                  barycentric=w, centre_inside=dist[page, y, x] == 0.0, degenerate_faces=int(degenerate))


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length; zero rows stay zero (a zero-area face has no normal)."""
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 1e-300)


@numba.njit(cache=True)
def _rasterise(uv_px, face_page, face_of, dist, weights):
    pages, height, width = face_of.shape
    degenerate = 0
    for f in range(uv_px.shape[0]):
        ax, ay = uv_px[f, 0, 0], uv_px[f, 0, 1]
        bx, by = uv_px[f, 1, 0], uv_px[f, 1, 1]
        cx, cy = uv_px[f, 2, 0], uv_px[f, 2, 1]
        area2 = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        if abs(area2) < 1e-12 or not np.isfinite(area2):
            degenerate += 1
            continue
        p = face_page[f]
        x_lo = max(0, int(np.floor(min(ax, bx, cx))))
        x_hi = min(width - 1, int(np.floor(max(ax, bx, cx))))
        y_lo = max(0, int(np.floor(min(ay, by, cy))))
        y_hi = min(height - 1, int(np.floor(max(ay, by, cy))))
        for y in range(y_lo, y_hi + 1):
            for x in range(x_lo, x_hi + 1):
                if not triangle_overlaps_box(ax, ay, bx, by, cx, cy, x, y, x + 1.0, y + 1.0, True):
                    continue
                qx = x + 0.5
                qy = y + 0.5
                wa, wb, wc = closest_barycentric(qx, qy, ax, ay, bx, by, cx, cy)
                dx = wa * ax + wb * bx + wc * cx - qx
                dy = wa * ay + wb * by + wc * cy - qy
                d = np.sqrt(dx * dx + dy * dy)
                if wa >= 0.0 and wb >= 0.0 and wc >= 0.0 and d < 1e-9:
                    d = 0.0
                if min(wa, wb, wc) < EDGE_INSET / 3.0:
                    # a sample on an edge (clamped, or a texel centre on a chart border,
                    # where xatlas puts them) is shared with the neighbour face: a
                    # wall's foot, a slab's rim. Pull it just inside this triangle.
                    wa = wa * (1.0 - EDGE_INSET) + EDGE_INSET / 3.0
                    wb = wb * (1.0 - EDGE_INSET) + EDGE_INSET / 3.0
                    wc = wc * (1.0 - EDGE_INSET) + EDGE_INSET / 3.0
                if d < dist[p, y, x]:
                    dist[p, y, x] = d
                    face_of[p, y, x] = f
                    weights[p, y, x, 0] = wa
                    weights[p, y, x, 1] = wb
                    weights[p, y, x, 2] = wc
    return degenerate
