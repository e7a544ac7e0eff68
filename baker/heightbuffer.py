"""The height buffer: a top-down max-height grid of the scene, its max-mip pyramid,
and the gaps of its columns (docs/method.md, "Height buffer" and "Layered
height buffer").

A cell holds the largest height of any geometry over its area (conservative
rasterisation, so thin walls are never missed), and -inf where there is
nothing.  Level L of the pyramid holds the max of the 2x2 level-(L-1) cells
below it; odd sides are padded with -inf, so a level-L cell always covers
level-0 cells [i 2^L, (i+1) 2^L).

Without layers a cell is a solid column below its top.  With layers a cell
also lists the *gaps* of its column: open air below the top (under a tree
crown, an eave, a bridge deck) that is connected to the open air around it.
Every triangle over a cell is a solid slab spanning its height range over
the cell; below the lowest slab the column is solid; the spaces between
slabs are gaps, except those thinner than ``min_gap`` and those sealed off
from the outside (the inside of a closed building), which are filled.  A
height field has no gaps and costs what the plain buffer costs.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numba
import numpy as np

from .geometry2d import triangle_overlaps_box

#: bytes per level-0 cell including the pyramid (float32, 4/3 for the levels above)
BYTES_PER_CELL = 4 * 4 / 3


@dataclass
class HeightBuffer:
    """Max-height grid over the horizontal plane, with its pyramid and column gaps.

    Attributes
    ----------
    origin : (2,) float64
        World x, y of the corner of cell (0, 0), metres (scene-centred frame).
    cell_size : float
        Cell side, metres.
    levels : list of (H_L, W_L) float32
        ``levels[0]`` is the height buffer (row = y index, column = x index);
        ``levels[-1]`` is 1 x 1.
    gap_start : (H_0 W_0 + 1,) int32 or None
        Gaps of level-0 cell ``c = row * W_0 + column`` are
        ``gaps[gap_start[c]:gap_start[c + 1]]``; None when no cell has any.
    gaps : (G, 2) float32 or None
        Open height intervals (bottom, top) of the columns, metres, ascending
        within a cell, all below the cell's top.
    layer_info : dict
        What building the gaps found and filled (for the report).
    near_field : float
        Distance from a receiver, metres, within which the search answers the
        cells a ray enters from their triangles (``cell_triangles``), the tops
        and pyramid only bounding what a cell or block can hide; beyond, cells
        are solid columns with their gaps (0: columns everywhere).
    cell_triangles : tuple or None
        For the near field: (start (cells + 1,) int64, ids
        (P,) int32, tops (P,) float64, triangles (F, 3, 3) float64); the
        triangles over cell c are ``ids[start[c]:start[c + 1]]``, highest first
        by ``tops``, the triangle's highest z over the cell (an upper bound).
    """

    origin: np.ndarray
    cell_size: float
    levels: list[np.ndarray]
    gap_start: np.ndarray | None = None
    gaps: np.ndarray | None = None
    layer_info: dict = dataclasses.field(default_factory=dict)
    near_field: float = 0.0
    cell_triangles: tuple | None = None

    @property
    def layered(self) -> bool:
        """Whether any column has a gap."""
        return self.gaps is not None

    def in_open_air(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: points above their cell's top or inside one of its gaps.

        A point in neither is inside the solid the buffer models (under a
        closed building, inside a sealed roof): the search cannot see its sky.
        """
        rows, cols = self.shape
        i = np.clip(((points[:, 0] - self.origin[0]) // self.cell_size).astype(np.int64), 0,
                    cols - 1)
        j = np.clip(((points[:, 1] - self.origin[1]) // self.cell_size).astype(np.int64), 0,
                    rows - 1)
        z = points[:, 2]
        open_air = z >= self.levels[0][j, i]
        if self.layered:
            cell = j * cols + i
            first, last = self.gap_start[cell], self.gap_start[cell + 1]
            for k in range(int((last - first).max(initial=0))):
                has = first + k < last
                g = np.where(has, first + k, 0)
                open_air |= has & (z > self.gaps[g, 0]) & (z < self.gaps[g, 1])
        return open_air

    def with_gaps_filled(self, fill: np.ndarray) -> "HeightBuffer":
        """The buffer with the gaps where ``fill`` ((G,) bool) made solid."""
        gap_start, gaps = _keep(self.gap_start.astype(np.int64), self.gaps, ~fill)
        if len(gaps) == 0:
            return dataclasses.replace(self, gap_start=None, gaps=None)
        return dataclasses.replace(self, gap_start=gap_start.astype(np.int32), gaps=gaps)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of level 0."""
        return self.levels[0].shape

    @property
    def nbytes(self) -> int:
        layers = 0 if self.gaps is None else self.gap_start.nbytes + self.gaps.nbytes
        near = 0 if self.cell_triangles is None else sum(a.nbytes for a in self.cell_triangles)
        return sum(level.nbytes for level in self.levels) + layers + near

    @functools.cached_property
    def flat(self):
        """Levels packed for the numba kernels: (values, offsets, widths, heights).

        Packed once per buffer: a bake searches it chunk after chunk.
        """
        widths = np.array([lv.shape[1] for lv in self.levels], np.int64)
        heights = np.array([lv.shape[0] for lv in self.levels], np.int64)
        offsets = np.concatenate([[0], np.cumsum(widths * heights)[:-1]]).astype(np.int64)
        values = np.concatenate([lv.ravel() for lv in self.levels])
        return values, offsets, widths, heights


def buffer_grid(xy_min: np.ndarray, xy_max: np.ndarray, cell_size: float,
                margin_cells: int) -> tuple[np.ndarray, tuple[int, int]]:
    """Origin and (rows, columns) of a grid covering a box plus a margin of cells.

    The grid is symmetric about the box's centre, which is a cell *centre*:
    cell boundaries lie at centre + (k + 1/2) cells.  So a quarter turn of the
    scene about the up axis maps the grid onto itself (the bake's frame is
    centred on the same box), and walls on round coordinates relative to a
    round centre, the rule in modelled scenes, fall mid-cell rather than on a
    boundary, where the conservative rasteriser would mark the cells on both
    sides.
    """
    lo, hi = np.asarray(xy_min, np.float64), np.asarray(xy_max, np.float64)
    centre = (lo + hi) / 2
    half_cells = np.ceil((hi - lo) / 2 / cell_size - 0.5).astype(np.int64) + margin_cells
    origin = centre - (half_cells + 0.5) * cell_size
    columns, rows = 2 * half_cells + 1
    return origin, (int(rows), int(columns))


def build_height_buffer(triangles: np.ndarray, origin: np.ndarray, cell_size: float,
                        shape: tuple[int, int], max_gaps: int = 0,
                        min_gap: float | None = None, near_field: float = 0.0) -> HeightBuffer:
    """Rasterise triangles from above into a max-height buffer, its pyramid and gaps.

    Parameters
    ----------
    triangles : (F, 3, 3) float64
        Corner positions, metres, z up, in the same frame as ``origin``.
    origin : (2,) float64
        x, y of the grid corner.
    cell_size : float
        Cell side, metres.
    shape : (rows, columns)
    max_gaps : int
        Gaps kept per cell; 0 makes every cell a solid column (the seed
        paper's buffer).  Where a column has more, the thinnest are filled
        first (filling only ever hides sky), and counted in ``layer_info``.
    min_gap : float, optional
        Gaps thinner than this (metres) are filled; None is half a cell.
    near_field : float
        Metres around a receiver answered from the triangles (see
        :attr:`HeightBuffer.near_field`); 0 keeps no triangle lists.
    """
    tri = np.ascontiguousarray(triangles, np.float64)
    ox, oy, cell = float(origin[0]), float(origin[1]), float(cell_size)
    heights = np.full(shape, -np.inf, np.float32)
    none = np.zeros(0, np.float64)
    counts = np.zeros(0, np.int64)
    _triangle_slabs(tri, ox, oy, cell, heights, _TOPS, counts, counts, np.zeros(0, np.int32),
                    none, none)
    buffer = HeightBuffer(origin=np.asarray(origin, np.float64), cell_size=cell,
                          levels=max_pyramid(heights))
    if max_gaps <= 0 and near_field <= 0:
        return buffer
    start, ids, lo, hi = _cell_slabs(tri, ox, oy, cell, heights)
    if near_field > 0:
        buffer.near_field = float(near_field)
        # highest first: a cell's search stops at the first triangle too low to matter
        owner = np.repeat(np.arange(len(start) - 1), np.diff(start))
        order = np.lexsort((-hi, owner))
        buffer.cell_triangles = (start, ids[order], hi[order], tri)
    if max_gaps > 0:
        buffer.gap_start, buffer.gaps, buffer.layer_info = _column_gaps(
            start, lo, hi, heights, max_gaps, 0.5 * cell if min_gap is None else min_gap)
    return buffer


def _cell_slabs(tri, ox, oy, cell, heights):
    """Every (triangle, cell) pair, by cell: start (cells + 1,), triangle ids and
    the triangle's height range over the cell (lo, hi)."""
    rows, cols = heights.shape
    counts = np.zeros(rows * cols + 1, np.int64)
    none = np.zeros(0, np.float64)
    _triangle_slabs(tri, ox, oy, cell, heights, _COUNT, counts, counts, np.zeros(0, np.int32),
                    none, none)
    start = np.zeros(rows * cols + 1, np.int64)
    np.cumsum(counts[:-1], out=start[1:])
    ids = np.empty(start[-1], np.int32)
    lo = np.empty(start[-1])
    hi = np.empty(start[-1])
    _triangle_slabs(tri, ox, oy, cell, heights, _FILL, start, counts * 0, ids, lo, hi)
    return start, ids, lo, hi


def _column_gaps(start, lo, hi, heights, max_gaps, min_gap):
    """Gaps of every column from its slabs: (gap_start or None, gaps or None, info)."""
    rows, cols = heights.shape
    gap_start, gaps, thin = _gaps_between_slabs(start, lo, hi, min_gap)
    reached = _open_air(gap_start, gaps, heights.ravel(), rows, cols)
    enclosed = int((~reached).sum())
    gap_start, gaps = _keep(gap_start, gaps, reached)
    gap_start, gaps, capped = _cap(gap_start, gaps, max_gaps)
    info = {"gaps": len(gaps), "cells_with_gaps": int((np.diff(gap_start) > 0).sum()),
            "thin_gaps_filled": int(thin), "enclosed_gaps_filled": enclosed,
            "gaps_filled_by_cap": int(capped), "max_gaps": int(max_gaps),
            "min_gap": float(min_gap)}
    if len(gaps) == 0:
        return None, None, info
    return gap_start.astype(np.int32), gaps.astype(np.float32), info


# modes of _triangle_slabs
_TOPS, _COUNT, _FILL = 0, 1, 2

#: triangles steeper than 45 degrees (|n_z| below this) get the exact height range
#: of their part over each cell: a plane's bound at the cell's corners grows
#: without limit as the triangle turns vertical (a 13 m spike of a tree model
#: would fill every cell its base touches)
STEEP = np.sqrt(0.5)


@numba.njit(cache=True)
def _triangle_slabs(tri, ox, oy, cell, heights, mode, start, filled, ids, lo, hi):
    """Every (triangle, overlapped cell) pair's height range over the cell.

    ``_TOPS`` keeps the max per cell in ``heights``; ``_COUNT`` counts pairs
    per cell into ``start``; ``_FILL`` writes them to ``ids``/``lo``/``hi`` from
    ``start[cell]`` on, using ``filled`` as the per-cell cursor.  One loop
    for all three, so the tops and the slabs can never disagree.
    """
    rows, cols = heights.shape
    for f in range(tri.shape[0]):
        ax, ay, az = tri[f, 0, 0] - ox, tri[f, 0, 1] - oy, tri[f, 0, 2]
        bx, by, bz = tri[f, 1, 0] - ox, tri[f, 1, 1] - oy, tri[f, 1, 2]
        cx, cy, cz = tri[f, 2, 0] - ox, tri[f, 2, 1] - oy, tri[f, 2, 2]
        if not (np.isfinite(ax + ay + az + bx + by + bz + cx + cy + cz)):
            continue
        nx = (by - ay) * (cz - az) - (bz - az) * (cy - ay)
        ny = (bz - az) * (cx - ax) - (bx - ax) * (cz - az)
        nz = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        # plane z = z0 + gx x + gy y, for triangles no steeper than 45 degrees
        steep = not (norm > 0.0 and abs(nz) >= STEEP * norm)
        gx = 0.0 if steep else -nx / nz
        gy = 0.0 if steep else -ny / nz
        z_top = max(az, bz, cz)
        z_bottom = min(az, bz, cz)
        i_lo = max(0, int(np.floor(min(ax, bx, cx) / cell)))
        i_hi = min(cols - 1, int(np.floor(max(ax, bx, cx) / cell)))
        j_lo = max(0, int(np.floor(min(ay, by, cy) / cell)))
        j_hi = min(rows - 1, int(np.floor(max(ay, by, cy) / cell)))
        for j in range(j_lo, j_hi + 1):
            y0 = j * cell
            y1 = y0 + cell
            for i in range(i_lo, i_hi + 1):
                x0 = i * cell
                x1 = x0 + cell
                if not triangle_overlaps_box(ax / cell, ay / cell, bx / cell, by / cell,
                                             cx / cell, cy / cell, i, j, i + 1.0, j + 1.0, False):
                    continue
                if steep:
                    b, h = _z_range_in_box(tri[f], ox, oy, x0, x1, y0, y1)
                else:
                    # a plane's extremes over the cell are at corners; they bound the
                    # triangle's over (cell and triangle)
                    h = min(z_top, az + max(gx * (x0 - ax), gx * (x1 - ax))
                            + max(gy * (y0 - ay), gy * (y1 - ay)))
                    b = max(z_bottom, az + min(gx * (x0 - ax), gx * (x1 - ax))
                            + min(gy * (y0 - ay), gy * (y1 - ay)))
                c = j * cols + i
                if mode == _TOPS:
                    if h > heights[j, i]:
                        heights[j, i] = h
                elif mode == _COUNT:
                    start[c] += 1
                else:
                    k = start[c] + filled[c]
                    ids[k] = f
                    lo[k] = min(b, h)
                    hi[k] = h
                    filled[c] += 1


@numba.njit(cache=True)
def _z_range_in_box(corners, ox, oy, x0, x1, y0, y1):
    """Lowest and highest z of a triangle clipped to the column [x0, x1] x [y0, y1]
    (Sutherland-Hodgman; grid coordinates relative to (ox, oy)); its corners' range
    if the clip comes out empty (the triangle only touches the column)."""
    poly = np.empty((9, 3))
    work = np.empty((9, 3))
    for v in range(3):
        poly[v, 0] = corners[v, 0] - ox
        poly[v, 1] = corners[v, 1] - oy
        poly[v, 2] = corners[v, 2]
    count = 3
    for plane in range(4):
        axis = plane // 2
        bound = (x0, x1, y0, y1)[plane]
        keep_above = plane % 2 == 0
        out = 0
        for v in range(count):
            p = poly[v]
            q = poly[(v + 1) % count]
            dp = p[axis] - bound if keep_above else bound - p[axis]
            dq = q[axis] - bound if keep_above else bound - q[axis]
            if dp >= 0.0:
                work[out] = p
                out += 1
            if (dp >= 0.0) != (dq >= 0.0):
                t = dp / (dp - dq)
                work[out] = p + t * (q - p)
                out += 1
        count = out
        if count == 0:
            return (min(corners[0, 2], corners[1, 2], corners[2, 2]),
                    max(corners[0, 2], corners[1, 2], corners[2, 2]))
        poly[:count] = work[:count]
    lowest = poly[0, 2]
    highest = poly[0, 2]
    for v in range(1, count):
        lowest = min(lowest, poly[v, 2])
        highest = max(highest, poly[v, 2])
    return lowest, highest


@numba.njit(cache=True)
def _gaps_between_slabs(start, lo, hi, min_gap):
    """Sort and merge each cell's slabs; the spaces between them are its gaps.

    Returns gap_start (cells + 1,) int64, gaps (G, 2) float64 ascending per
    cell, and how many spaces thinner than ``min_gap`` were filled.
    """
    cells = len(start) - 1
    gap_start = np.zeros(cells + 1, np.int64)
    out = np.empty((max(1, len(lo)), 2))
    count = 0
    thin = 0
    for c in range(cells):
        gap_start[c] = count
        s, e = start[c], start[c + 1]
        if e - s < 2:
            continue
        order = np.argsort(lo[s:e]) + s
        top = hi[order[0]]
        for k in order[1:]:
            if lo[k] > top:
                if lo[k] - top < min_gap:
                    thin += 1
                else:
                    out[count, 0] = top
                    out[count, 1] = lo[k]
                    count += 1
            top = max(top, hi[k])
    gap_start[cells] = count
    return gap_start, out[:count].copy(), thin


@numba.njit(cache=True)
def _open_air(gap_start, gaps, tops, rows, cols):
    """(G,) bool: gaps connected to the open air, through the gaps of 4-neighbours.

    A gap is open when it rises above a neighbour's top (the sky beside it),
    or overlaps an open gap of a neighbour; a flood fill from the first kind.
    The rest are sealed (inside closed geometry) and get filled.
    """
    n = len(gaps)
    reached = np.zeros(n, np.bool_)
    stack = np.empty(n, np.int64)
    size = 0
    di = (1, -1, 0, 0)
    dj = (0, 0, 1, -1)
    for c in range(rows * cols):
        j, i = c // cols, c % cols
        for g in range(gap_start[c], gap_start[c + 1]):
            for d in range(4):
                ni, nj = i + di[d], j + dj[d]
                if (ni < 0 or ni >= cols or nj < 0 or nj >= rows
                        or gaps[g, 1] > tops[nj * cols + ni]):
                    reached[g] = True
                    stack[size] = g
                    size += 1
                    break
    while size > 0:
        size -= 1
        g = stack[size]
        c = np.searchsorted(gap_start, g, side="right") - 1
        j, i = c // cols, c % cols
        for d in range(4):
            ni, nj = i + di[d], j + dj[d]
            if ni < 0 or ni >= cols or nj < 0 or nj >= rows:
                continue
            n_c = nj * cols + ni
            for h in range(gap_start[n_c], gap_start[n_c + 1]):
                if not reached[h] and min(gaps[g, 1], gaps[h, 1]) > max(gaps[g, 0], gaps[h, 0]):
                    reached[h] = True
                    stack[size] = h
                    size += 1
    return reached


def _keep(gap_start: np.ndarray, gaps: np.ndarray, keep: np.ndarray):
    """The gaps where ``keep``, with the per-cell starts renumbered."""
    kept_before = np.concatenate([[0], np.cumsum(keep)])
    return kept_before[gap_start], gaps[keep]


def _cap(gap_start: np.ndarray, gaps: np.ndarray, max_gaps: int):
    """Fill the thinnest gaps of cells with more than ``max_gaps``; returns the count."""
    per_cell = np.diff(gap_start)
    if per_cell.max(initial=0) <= max_gaps:
        return gap_start, gaps, 0
    owner = np.repeat(np.arange(len(per_cell)), per_cell)
    # rank of each gap by thickness within its cell, thickest first
    order = np.lexsort((-(gaps[:, 1] - gaps[:, 0]), owner))
    rank = np.empty(len(gaps), np.int64)
    rank[order] = np.arange(len(gaps)) - gap_start[owner[order]]
    keep = rank < max_gaps
    gap_start, gaps = _keep(gap_start, gaps, keep)
    return gap_start, gaps, int((~keep).sum())


def max_pyramid(level0: np.ndarray) -> list[np.ndarray]:
    """Max-mip pyramid of a 2-D float32 array, down to 1 x 1."""
    levels = [np.ascontiguousarray(level0, np.float32)]
    while levels[-1].shape != (1, 1):
        a = levels[-1]
        rows, cols = a.shape
        padded = np.full((rows + rows % 2, cols + cols % 2), -np.inf, np.float32)
        padded[:rows, :cols] = a
        r2, c2 = padded.shape
        levels.append(padded.reshape(r2 // 2, 2, c2 // 2, 2).max(axis=(1, 3)))
    return levels
