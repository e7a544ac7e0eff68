"""Seam stitching: the two sides of a chart seam show the same value.

A seam is an edge of the surface that the unwrap cut: it lies in the atlas
twice, once on the border of each chart, and a GPU filtering the lightmap
bilinearly reads each copy from its own texels, so a smooth surface shows a
step along the cut.  Stitching samples each seam at points spaced at most
half a texel apart along both copies and solves, in the least-squares sense,
for texel values whose bilinear samples agree across the seam while staying
near the baked values:

    minimise  sum_s (A_s x - B_s x)^2 + weight * |x - x0|^2

over the texels the samples touch (``A_s`` and ``B_s`` are the bilinear
weights of sample ``s`` on either side), by conjugate gradients on the
normal equations, as Castano's and Unity's stitchers do.  Only edges where
the surface is smooth are stitched: the shading normals of the two faces
agree at both ends of the edge (within :data:`SMOOTH_DEGREES`); a crease, such as a
wall meeting the ground, keeps its step, which the light there has.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .images import bilinear_footprint

#: an edge whose two faces' shading normals differ by more than this at an end is a crease
SMOOTH_DEGREES = 15.0
#: how strongly texels are held to their baked values (relative to a seam sample's pull)
HOLD_WEIGHT = 0.02


@dataclass
class SeamSamples:
    """Points along the atlas seams, as bilinear footprints on each side.

    Attributes
    ----------
    texels_a, texels_b : (S, 4) int64
        Flat atlas texel indices ``(page * height + y) * width + x`` of each
        sample's footprint on side A and side B.
    weights_a, weights_b : (S, 4) float64
        Their bilinear weights.
    edges : int
        Seam edges found.
    """

    texels_a: np.ndarray
    texels_b: np.ndarray
    weights_a: np.ndarray
    weights_b: np.ndarray
    edges: int

    def __len__(self) -> int:
        return len(self.texels_a)


def seam_samples(instances, meshes, width: int, height: int) -> SeamSamples:
    """The seams of every instance's unwrap.

    Parameters
    ----------
    instances : list of MeshInstance
    meshes : list of MeshUV
        The unwrap of each instance.
    width, height : int
        Atlas page size, texels.
    """
    parts = [_instance_seams(inst, uv, width, height) for inst, uv in zip(instances, meshes)]
    parts = [p for p in parts if p is not None]
    if not parts:
        empty = np.zeros((0, 4))
        return SeamSamples(empty.astype(np.int64), empty.astype(np.int64), empty, empty, 0)
    return SeamSamples(*(np.concatenate([p[k] for p in parts]) for k in range(4)),
                       edges=sum(p[4] for p in parts))


def _instance_seams(inst, uv, width: int, height: int):
    if len(uv.faces) == 0:
        return None
    source = uv.source_vertex
    # vertices at the same place are one point of the surface (files split them for
    # normals or UVs)
    _, point = np.unique(inst.vertices[source], axis=0, return_inverse=True)
    point = point.ravel()
    corners = uv.faces
    start, end = corners, np.roll(corners, -1, axis=1)  # half-edges start -> end
    start, end = start.ravel(), end.ravel()
    face = np.repeat(np.arange(len(corners)), 3)
    low, high = np.minimum(point[start], point[end]), np.maximum(point[start], point[end])
    order = np.lexsort((high, low))
    low, high = low[order], high[order]
    first = np.flatnonzero(np.r_[True, (low[1:] != low[:-1]) | (high[1:] != high[:-1])])
    counts = np.diff(np.r_[first, len(low)])
    pairs = first[counts == 2]  # manifold edges: exactly two faces
    if len(pairs) == 0:
        return None
    a, b = order[pairs], order[pairs + 1]
    # side B's half-edge runs the other way on a consistently wound surface: align ends
    b_start = np.where(point[start[b]] == point[start[a]], start[b], end[b])
    b_end = np.where(point[start[b]] == point[start[a]], end[b], start[b])
    a_start, a_end = start[a], end[a]
    uv_a0, uv_a1, uv_b0, uv_b1 = (uv.uv[v] for v in (a_start, a_end, b_start, b_end))
    cut = (np.abs(uv_a0 - uv_b0).max(axis=1) > 1e-9) | (np.abs(uv_a1 - uv_b1).max(axis=1) > 1e-9)
    smooth = _smooth(inst, uv, face[a], face[b], (a_start, b_start), (a_end, b_end))
    keep = cut & smooth & (uv.page[a_start] >= 0) & (uv.page[b_start] >= 0)
    if not keep.any():
        return None
    size = np.array([width, height], np.float64)
    length = np.maximum(np.linalg.norm((uv_a1 - uv_a0) * size, axis=1),
                        np.linalg.norm((uv_b1 - uv_b0) * size, axis=1))[keep]
    count = np.maximum(2, np.ceil(2 * length).astype(np.int64))
    edge = np.repeat(np.arange(int(keep.sum())), count)
    t = (np.arange(len(edge)) - np.repeat(np.cumsum(count) - count, count) + 0.5) \
        / np.repeat(count, count)
    t = t[:, None]
    side_a = uv_a0[keep][edge] * (1 - t) + uv_a1[keep][edge] * t
    side_b = uv_b0[keep][edge] * (1 - t) + uv_b1[keep][edge] * t
    texels_a, weights_a = _footprint(side_a, uv.page[a_start][keep][edge], width, height)
    texels_b, weights_b = _footprint(side_b, uv.page[b_start][keep][edge], width, height)
    return texels_a, texels_b, weights_a, weights_b, int(keep.sum())


def _smooth(inst, uv, face_a, face_b, starts, ends) -> np.ndarray:
    """Whether the two faces of each edge shade alike at both of its ends."""
    limit = np.cos(np.radians(SMOOTH_DEGREES))
    if inst.normals is None:
        local = inst.vertices[uv.source_vertex]
        tri = local[uv.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        return np.einsum("nc,nc->n", n[face_a], n[face_b]) > limit
    normals = inst.normals[uv.source_vertex]
    normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    agree = np.ones(len(face_a), bool)
    for a, b in (starts, ends):
        agree &= np.einsum("nc,nc->n", normals[a], normals[b]) > limit
    return agree


def _footprint(uv: np.ndarray, page: np.ndarray, width: int, height: int):
    """Flat texel indices and weights of bilinear samples at glTF UVs (clamped at the
    page's edges, as the GLB's sampler is)."""
    xs, ys, weights = bilinear_footprint(uv, width, height)
    return (page[:, None] * height + ys) * width + xs, weights


def seam_step(values: np.ndarray, samples: SeamSamples) -> float:
    """Mean absolute difference across the seams of a flat (N,) or (N, C) texel array:
    what a renderer's bilinear lookups show on either side of each cut."""
    if len(samples) == 0:
        return 0.0
    flat = values.reshape(len(values), -1)
    a = np.einsum("sk,skc->sc", samples.weights_a, flat[samples.texels_a])
    b = np.einsum("sk,skc->sc", samples.weights_b, flat[samples.texels_b])
    return float(np.abs(a - b).mean())


def stitch(columns, samples: SeamSamples,
           iterations: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """The seams closed (see the module notes): which texels change, and to what.

    Parameters
    ----------
    columns : sequence of C (N,) float arrays
        Every atlas texel's values, one array per channel (flat, as
        :class:`SeamSamples` indexes them; only the texels the samples read are
        read).
    samples : SeamSamples
    iterations : int
        Conjugate-gradient steps at most.

    Returns
    -------
    touched : (T,) int64
        The texels the seam samples read, sorted; no other texel changes.
    stitched : (T, C) float64
        Their new values, within each channel's range of baked values over the
        touched texels: the least-squares solve overshoots where a seam's two
        sides differ much (to -0.16 on a house of the village), and a value
        outside what was baked (a visibility below 0) is no better match.
    """
    if len(samples) == 0:
        return np.zeros(0, np.int64), np.zeros((0, len(columns)))
    touched, local = np.unique(np.concatenate([samples.texels_a, samples.texels_b], axis=1),
                               return_inverse=True)
    local = local.reshape(len(samples), 8)
    weights = np.concatenate([samples.weights_a, -samples.weights_b], axis=1)
    n = len(touched)

    def normal(x):  # (C^T C + weight I) x, C the (S, n) seam differences
        residual = np.einsum("sk,skc->sc", weights, x[local])
        back = np.stack([np.bincount(local.ravel(), (weights * residual[:, c:c + 1]).ravel(),
                                     minlength=n) for c in range(x.shape[1])], axis=1)
        return back + HOLD_WEIGHT * x

    start = np.stack([np.asarray(c[touched], np.float64) for c in columns], axis=1)
    rhs = HOLD_WEIGHT * start
    x = start.copy()
    r = rhs - normal(x)
    p = r.copy()
    rr = (r * r).sum(axis=0)
    scale = np.maximum((rhs * rhs).sum(axis=0), 1e-300)
    for _ in range(iterations):
        if np.all(rr <= 1e-8 * scale):  # a relative residual of 1e-4: below 8 bits
            break
        q = normal(p)
        alpha = rr / np.maximum((p * q).sum(axis=0), 1e-300)
        x += alpha * p
        r -= alpha * q
        rr_next = (r * r).sum(axis=0)
        p = r + rr_next / np.maximum(rr, 1e-300) * p
        rr = rr_next
    return touched, np.clip(x, start.min(axis=0), start.max(axis=0))
