"""The file's own lightmap UVs as the atlas (``atlas.unwrap: keep``).

A scene that already has a lightmap layout in ``TEXCOORD_1`` (from a DCC
tool or an earlier unwrap) can be baked into it instead of unwrapped again:
every instance's UVs on one page, whose side gives the scene about
``texels_per_unit`` texels per metre (at most ``max_page_size``).  The layout
must be one: every UV in [0, 1], and no two triangles covering the same
texel centre (two placements of one mesh with the same UVs overlap, so they
need ``unwrap: xatlas``).  Charts are the layout's islands: triangles joined
through corners of equal UV.  The padding between islands is the file's.
"""

from __future__ import annotations

import numba
import numpy as np

from .errors import BakerError
from .unwrap import Atlas, MeshUV


def kept_atlas(instances, texels_per_unit: float, max_page_size: int) -> Atlas:
    """The atlas of the instances' own ``uv1`` (glTF ``TEXCOORD_1``).

    Raises
    ------
    BakerError
        An instance without ``TEXCOORD_1``, a UV outside [0, 1], or two
        triangles over one texel centre, naming the meshes.
    """
    for inst in instances:
        if inst.uv1 is None:
            raise BakerError(f"mesh '{inst.name}' has no TEXCOORD_1 to keep; set "
                             "atlas.unwrap: xatlas, or give every mesh a lightmap UV set")
        outside = ~((inst.uv1 >= 0) & (inst.uv1 <= 1)).all(axis=1)
        if outside.any():
            u, v = inst.uv1[np.argmax(outside)]
            raise BakerError(f"mesh '{inst.name}': TEXCOORD_1 ({u:g}, {v:g}) is outside "
                             "[0, 1], so it is no lightmap layout; fix the UVs or set "
                             "atlas.unwrap: xatlas")
    world_area = sum(_areas(inst.world_vertices()[inst.faces]).sum() for inst in instances)
    uv_area = sum(_areas(inst.uv1[inst.faces]).sum() for inst in instances)
    # (less a hair, so that float32 UVs of an exact fit do not add a texel)
    side = int(np.ceil(np.sqrt(world_area / max(uv_area, 1e-300)) * texels_per_unit * (1 - 1e-6)))
    side = int(np.clip(side, 16, max_page_size))
    _refuse_overlaps(instances, side)
    meshes, first_chart = [], 0
    for inst in instances:
        chart = _islands(inst.uv1, inst.faces) + first_chart
        first_chart = int(chart.max()) + 1 if len(chart) else first_chart
        meshes.append(MeshUV(source_vertex=np.arange(len(inst.vertices)),
                             faces=inst.faces.copy(), uv=inst.uv1.astype(np.float64),
                             page=np.zeros(len(inst.vertices), np.int64), chart=chart))
    return Atlas(width=side, height=side, pages=1, utilization=[float(uv_area)],
                 meshes=meshes, from_file=True)


def _areas(tri: np.ndarray) -> np.ndarray:
    """Areas of (F, 3, 2) or (F, 3, 3) triangles."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    if tri.shape[2] == 2:
        return np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / 2
    return np.linalg.norm(np.cross(e1, e2), axis=1) / 2


def _refuse_overlaps(instances, side: int) -> None:
    uv = np.concatenate([inst.uv1[inst.faces] for inst in instances]) * side
    owner = np.concatenate([np.full(len(inst.faces), i) for i, inst in enumerate(instances)])
    found = _first_overlap(np.ascontiguousarray(uv, np.float64), owner.astype(np.int64), side)
    if found[0] >= 0:
        a, b, x, y = found
        which = f"meshes '{instances[a].name}' and '{instances[b].name}'" if a != b \
            else f"mesh '{instances[a].name}'"
        raise BakerError(f"{which}: TEXCOORD_1 overlaps itself at ({(x + 0.5) / side:.4g}, "
                         f"{(y + 0.5) / side:.4g}), so it is no lightmap layout (two "
                         "triangles would share texels); fix the UVs, or set "
                         "atlas.unwrap: xatlas")


@numba.njit(cache=True)
def _first_overlap(uv, owner, side):
    """(owner of the first triangle, owner of the second, x, y) of the first texel
    centre strictly inside two triangles, or (-1, -1, -1, -1)."""
    first = np.full((side, side), -1, np.int64)
    for f in range(uv.shape[0]):
        ax, ay = uv[f, 0, 0], uv[f, 0, 1]
        bx, by = uv[f, 1, 0], uv[f, 1, 1]
        cx, cy = uv[f, 2, 0], uv[f, 2, 1]
        area = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        if abs(area) < 1e-12:
            continue
        x_lo = max(0, int(np.floor(min(ax, bx, cx) - 0.5)))
        x_hi = min(side - 1, int(np.ceil(max(ax, bx, cx) - 0.5)))
        y_lo = max(0, int(np.floor(min(ay, by, cy) - 0.5)))
        y_hi = min(side - 1, int(np.ceil(max(ay, by, cy) - 0.5)))
        for y in range(y_lo, y_hi + 1):
            for x in range(x_lo, x_hi + 1):
                px, py = x + 0.5, y + 0.5
                wa = ((bx - px) * (cy - py) - (cx - px) * (by - py)) / area
                wb = ((cx - px) * (ay - py) - (ax - px) * (cy - py)) / area
                wc = 1.0 - wa - wb
                if wa > 1e-9 and wb > 1e-9 and wc > 1e-9:
                    if first[y, x] >= 0:
                        return first[y, x], owner[f], x, y
                    first[y, x] = owner[f]
    return -1, -1, -1, -1


def _islands(uv: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V,) island of each vertex, 0..n-1: triangles joined through corners of equal UV."""
    _, point = np.unique(uv, axis=0, return_inverse=True)
    point = point.ravel().astype(np.int64)
    root = _union_faces(point[faces].astype(np.int64), int(point.max()) + 1 if len(point)
                        else 0)
    _, label = np.unique(root[point], return_inverse=True)
    return label.ravel().astype(np.int64)


@numba.njit(cache=True)
def _union_faces(corners, count):
    parent = np.arange(count)
    for f in range(corners.shape[0]):
        for k in range(1, 3):
            a, b = corners[f, 0], corners[f, k]
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            while parent[b] != b:
                parent[b] = parent[parent[b]]
                b = parent[b]
            if a != b:
                parent[max(a, b)] = min(a, b)
    for v in range(count):
        r = v
        while parent[r] != r:
            r = parent[r]
        parent[v] = r
    return parent
