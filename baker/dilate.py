"""Dilation of lightmap charts into their padding.

Bilinear filtering near a chart's edge reads texels just outside it; they
must hold that chart's values, never a neighbour chart's nor black.  Each
pass fills every empty texel that touches a filled one (8-neighbourhood)
with the mean of those neighbours, taking only the neighbours of one chart
(the smallest chart id present), so charts never bleed into each other.
"""

from __future__ import annotations

import numba
import numpy as np


def dilate_charts(image: np.ndarray, chart: np.ndarray, passes: int,
                  holes: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Grow each chart ``passes`` texels into the empty space around it.

    Parameters
    ----------
    image : (P, H, W, C) float32
        Values of the baked texels (anything elsewhere).
    chart : (P, H, W) int64
        Chart id of each baked texel, -1 where empty.
    passes : int
        Texels to grow by (the atlas padding is enough).
    holes : (P, H, W) bool, optional
        Baked texels whose values are invalid (inside geometry): they are
        refilled first from their valid neighbours, however far that takes.

    Returns
    -------
    image, chart : the dilated copies (dilated texels carry their chart's id).
    """
    image = np.ascontiguousarray(image, np.float32).copy()
    chart = np.ascontiguousarray(chart, np.int64).copy()
    if holes is not None and holes.any():
        owner = chart[holes]
        chart[holes] = -1
        while _dilate_once(image, chart, holes):
            pass
        # holes with no valid texel in reach keep their value and chart
        left = holes & (chart < 0)
        chart[left] = owner[left[holes]]
    everywhere = np.ones(chart.shape, np.bool_)
    for _ in range(passes):
        if not _dilate_once(image, chart, everywhere):
            break
    return image, chart


@numba.njit(parallel=True, cache=True)
def _dilate_once(image, chart, eligible):
    pages, height, width, channels = image.shape
    src_image = image.copy()
    src_chart = chart.copy()
    changed = np.zeros(height, np.bool_)
    for row in numba.prange(pages * height):
        p = row // height
        y = row % height
        for x in range(width):
            if src_chart[p, y, x] >= 0 or not eligible[p, y, x]:
                continue
            owner = -1
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    yy, xx = y + dy, x + dx
                    if 0 <= yy < height and 0 <= xx < width:
                        c = src_chart[p, yy, xx]
                        if c >= 0 and (owner < 0 or c < owner):
                            owner = c
            if owner < 0:
                continue
            count = 0
            for ch in range(channels):
                image[p, y, x, ch] = 0.0
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    yy, xx = y + dy, x + dx
                    if 0 <= yy < height and 0 <= xx < width and src_chart[p, yy, xx] == owner:
                        count += 1
                        for ch in range(channels):
                            image[p, y, x, ch] += src_image[p, yy, xx, ch]
            for ch in range(channels):
                image[p, y, x, ch] /= count
            chart[p, y, x] = owner
            changed[y] = True
    return changed.any()
