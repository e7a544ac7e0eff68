"""The height buffer: a top-down max-height grid of the scene and its max-mip pyramid.

Cells are solid columns: a cell holds the largest height of any geometry
over its area (conservative rasterisation, so thin walls are never missed),
and -inf where there is nothing.  Level L of the pyramid holds the max of
the 2x2 level-(L-1) cells below it; odd sides are padded with -inf, so a
level-L cell always covers level-0 cells [i 2^L, (i+1) 2^L).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numba
import numpy as np

from .geometry2d import triangle_overlaps_box

#: bytes per level-0 cell including the pyramid (float32, 4/3 for the levels above)
BYTES_PER_CELL = 4 * 4 / 3


@dataclass
class HeightBuffer:
    """Max-height grid over the horizontal plane, with its pyramid.

    Attributes
    ----------
    origin : (2,) float64
        World x, y of the corner of cell (0, 0), metres (scene-centred frame).
    cell_size : float
        Cell side, metres.
    levels : list of (H_L, W_L) float32
        ``levels[0]`` is the height buffer (row = y index, column = x index);
        ``levels[-1]`` is 1 x 1.
    """

    origin: np.ndarray
    cell_size: float
    levels: list[np.ndarray]

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of level 0."""
        return self.levels[0].shape

    @property
    def nbytes(self) -> int:
        return sum(level.nbytes for level in self.levels)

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
                        shape: tuple[int, int]) -> HeightBuffer:
    """Rasterise triangles from above into a max-height buffer and build its pyramid.

    Parameters
    ----------
    triangles : (F, 3, 3) float64
        Corner positions, metres, z up, in the same frame as ``origin``.
    origin : (2,) float64
        x, y of the grid corner.
    cell_size : float
        Cell side, metres.
    shape : (rows, columns)
    """
    heights = np.full(shape, -np.inf, np.float32)
    _rasterise_heights(np.ascontiguousarray(triangles, np.float64), float(origin[0]),
                       float(origin[1]), float(cell_size), heights)
    return HeightBuffer(origin=np.asarray(origin, np.float64), cell_size=float(cell_size),
                        levels=max_pyramid(heights))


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


@numba.njit(cache=True)
def _rasterise_heights(tri, ox, oy, cell, heights):
    rows, cols = heights.shape
    for f in range(tri.shape[0]):
        ax, ay, az = tri[f, 0, 0] - ox, tri[f, 0, 1] - oy, tri[f, 0, 2]
        bx, by, bz = tri[f, 1, 0] - ox, tri[f, 1, 1] - oy, tri[f, 1, 2]
        cx, cy, cz = tri[f, 2, 0] - ox, tri[f, 2, 1] - oy, tri[f, 2, 2]
        if not (np.isfinite(ax + ay + az + bx + by + bz + cx + cy + cz)):
            continue
        # plane z = z0 + gx x + gy y, when the triangle is not vertical
        nx = (by - ay) * (cz - az) - (bz - az) * (cy - ay)
        ny = (bz - az) * (cx - ax) - (bx - ax) * (cz - az)
        nz = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        planar = abs(nz) > 1e-6 * norm
        gx = -nx / nz if planar else 0.0
        gy = -ny / nz if planar else 0.0
        z_top = max(az, bz, cz)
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
                h = z_top
                if planar:
                    # a plane's max over the cell is at a corner; it bounds the
                    # triangle's max over (cell and triangle) from above
                    corner = az + max(gx * (x0 - ax), gx * (x1 - ax)) \
                        + max(gy * (y0 - ay), gy * (y1 - ay))
                    h = min(h, corner)
                if h > heights[j, i]:
                    heights[j, i] = h
