"""Horizon search over the height buffer (docs/method.md, "Hierarchical search").

For every receiver and each of K azimuths the search returns the elevation of
the horizon, already clamped below by the receiver's tangent plane and by 0
(the lower limit of the sky it can see).  Two traversals give bit-identical
results:

* ``brute``: a 2-D DDA over every level-0 cell the ray crosses;
* ``hierarchical``: the same DDA, but whole pyramid blocks whose bound cannot
  beat the best tangent so far are jumped over.

A crossed level-0 cell is answered in one of two ways:

* in the near field (the ray enters it within ``buffer.near_field``), from
  the triangles over it: each meets the vertical half-plane of the azimuth in
  a segment, whose part within the near field blocks an exact band of
  tangents, sectioned once per ray however many of its cells the ray crosses;
  the receiver's own cell included;
* beyond, as a solid column seen at the middle of the ray's crossing,
  ``(H - z) / t_mid`` (the seed paper's buffer), or by the segment rule where
  the column has gaps.

The hierarchical bound uses the ray's entry into the block, which bounds
every such value (a cell's top bounds its triangles), and the jump lands on
exactly the cell the DDA would reach next, because both compute every
crossing time from the same boundary index with the same tie rule (an x
crossing goes first).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .heightbuffer import HeightBuffer
from .rays import surface_points
from .sequences import hash_uniform
from .sky import WEIGHTINGS, sector_sky, sky_visibility

SEARCH_MODES = ("hierarchical", "brute")

#: texel-direction queries per search chunk: bounds the (chunk, K) elevation
#: array to 16 MiB whatever the direction count
SEARCH_CHUNK_QUERIES = 1 << 22

#: blocked elevation bands kept per direction above the lowest one (layered
#: buffers); when they run out the closest two are joined, hiding a little more sky
BAND_CAPACITY = 8

#: default distance a texel sees from off its surface, in cells (see texel_sky_visibility)
SURFACE_OFFSET = 1e-3

#: near field of the bake when the config leaves it null, in cells (docs/method.md, "Near field")
NEAR_FIELD_CELLS = 80

#: shortest near field, in cells: texels seen from the surface need no slope-scaled
#: offset only if the columns right beside them are not used (measured on TestScene
#: against Embree: RMSE 0.158 at 0.02 cells, worse than plain columns' 0.124; 0.018 at 4)
NEAR_FIELD_MIN_CELLS = 4

#: slots of the per-receiver table of triangles already sectioned on the current ray
#: (a power of two; measured on delft: 32 and 64 alike, 256 5% slower)
SECTIONED_SLOTS = 64

#: bits of a ray's index in that table's keys (``id << RAY_BITS | ray``): the most
#: directions a search takes is 2**RAY_BITS
RAY_BITS = 16

#: receivers per work item of the parallel search (measured: 1024 beats static halves by 5-8%)
PARALLEL_CHUNK = 1024

# relative margin on the skip and early-out tests: a block is jumped only when
# its bound is below the best tangent by more than float rounding, so rounding
# can never make the two traversals disagree
_MARGIN = 1e-9


#: slope-scaled receiver offset, in cell diagonals per unit of n_h (see receiver_points)
SLOPE_BIAS = 2.0


def receiver_points(points: np.ndarray, normals: np.ndarray, cell_size: float,
                    face_normals: np.ndarray | None = None) -> np.ndarray:
    """Offset receivers along their normals before the search.

    The offset is ``cell_size * (1e-3 + b * sqrt(2) * n_h)`` along the normal,
    with n_h the horizontal part of the steeper of the shading and the face
    normal: a slope-scaled bias, as in shadow mapping.  A solid-column cell of
    a plane of slope s reaches up to a cell diagonal times tan s above the
    plane under the ray, and lifting the receiver by that much (one diagonal
    along the normal, b = 1) keeps a plane from shadowing itself exactly.
    Curved surfaces need more: the faces around a texel can be steeper than
    its own, so on gentle slopes b is ``SLOPE_BIAS`` (measured on a smooth
    terrain against Embree: the worst texel's error drops from 0.2 to 0.012),
    fading to 1 on a wall, which only has to leave its own columns (more would
    move it across the street: on delft.glb the walls' mean |error| against
    Embree is 0.078 this way, 0.097 with the full bias).  The face normal
    matters where smooth normals lie: at a sharp peak the interpolated normal
    points up while the faces are steep.  Level ground gets only the small
    epsilon, so horizons over flat ground stay exact.

    Parameters
    ----------
    points : (N, 3) float64
    normals : (N, 3) float64, unit shading normals
    cell_size : float, metres
    face_normals : (N, 3) float64, unit, optional
        Geometric normals of the texels' triangles.
    """
    slope = np.abs(normals[:, 2])
    if face_normals is not None:
        slope = np.minimum(slope, np.abs(face_normals[:, 2]))
    nh = np.sqrt(np.clip(1.0 - slope**2, 0.0, 1.0))
    # the extra bias fades out towards vertical: a wall only has to leave its columns
    bias = 1.0 + (SLOPE_BIAS - 1.0) * slope
    offset = cell_size * (1e-3 + bias * np.sqrt(2.0) * nh)
    return points + normals * offset[:, None]


def direction_offsets(texel_ids: np.ndarray, directions: int) -> np.ndarray:
    """Per-texel rotation of the direction set, in [0, 2 pi / K) radians.

    A deterministic hash of the texel id: the paper's banding along K fixed
    azimuths turns into fine noise, and a bake is reproducible bit for bit.
    """
    return hash_uniform(texel_ids) * (2.0 * np.pi / directions)


def texel_sky_visibility(buffer: HeightBuffer, positions: np.ndarray, normals: np.ndarray,
                         face_normals: np.ndarray, texel_ids: np.ndarray, directions: int,
                         search: str = "hierarchical", weighting: str = "cosine",
                         surface_offset: float | None = None, progress=None) -> np.ndarray:
    """Sky visibility of lightmap texels by the horizon search.

    Offsets the receivers (off the surface with a near field, as
    :func:`baker.rays.surface_points` moves ray origins; by
    :func:`receiver_points` for columns only), rotates each texel's
    direction set (:func:`direction_offsets`), orders the texels once in
    Morton order of their buffer cell (spatial locality keeps the pyramid in
    cache), and searches and integrates them in chunks that bound the
    (chunk, K) elevation array.

    Parameters
    ----------
    buffer : HeightBuffer
    positions, normals, face_normals : (N, 3) float64
        Texel positions (buffer frame, metres), unit shading and face normals.
    texel_ids : (N,) int64
        Stable texel ids (they seed the rotation of the direction set).
    directions : int
        K, azimuths per texel.
    search : {'hierarchical', 'brute'}
    weighting : {'cosine', 'solid_angle'}
        See :func:`baker.sky.sky_visibility`.
    surface_offset : float, optional
        How far off its surface a texel sees from when the buffer has a near
        field, metres: the ray bake's origin offset, so both see coplanar and
        touching geometry alike.  Default ``SURFACE_OFFSET`` cells.
    progress : callable(done, total), optional
        Called after each chunk.

    Returns
    -------
    visibility : (N,) float64 in [0, 1]
    merged : int
        Blocked bands joined because :data:`BAND_CAPACITY` ran out (each
        hides a little sky that is visible).
    """
    _check_search(search)
    normals = np.ascontiguousarray(normals, np.float64)
    phi0 = direction_offsets(texel_ids, directions)
    if surface_offset is None:
        surface_offset = SURFACE_OFFSET * buffer.cell_size
    # triangles are seen from the surface itself; the slope-scaled offset keeps
    # columns around a receiver from shadowing it, so only a buffer of columns needs it
    if buffer.near_field > 0:
        receivers = surface_points(positions, normals, face_normals, surface_offset)
    else:
        receivers = receiver_points(positions, normals, buffer.cell_size, face_normals)
    gx, gy = _grid_coordinates(buffer, receivers)
    order = _morton_order(gx, gy)
    visibility = np.empty(len(receivers))
    merged = 0
    chunk = max(1024, SEARCH_CHUNK_QUERIES // directions)
    for start in range(0, len(order), chunk):
        part = order[start:start + chunk]
        profile = _profile_in_order(buffer, receivers[part], gx[part], gy[part],
                                    normals[part], phi0[part], directions, search, weighting)
        visibility[part] = sky_visibility(profile.elevation, normals[part], phi0[part],
                                          weighting, profile.hidden)
        merged += int(profile.merged.sum())
        if progress is not None:
            progress(min(len(order), start + chunk), len(order))
    return visibility, merged


class HorizonProfile(NamedTuple):
    """What the search finds per receiver (see :func:`horizon_profile`)."""

    #: (N, K) float32 radians: top of the lowest blocked band per azimuth
    elevation: np.ndarray
    #: (N,) float64: sky hidden by the bands above it, as :func:`baker.sky.sector_sky` sums
    hidden: np.ndarray
    #: (N,) int64: bands joined because :data:`BAND_CAPACITY` ran out
    merged: np.ndarray


def horizon_profile(buffer: HeightBuffer, points: np.ndarray, normals: np.ndarray,
                    phi0: np.ndarray, directions: int, search: str = "hierarchical",
                    weighting: str = "cosine") -> HorizonProfile:
    """Horizon per receiver and azimuth.

    Parameters
    ----------
    buffer : HeightBuffer
    points : (N, 3) float64
        Receivers (already offset: just off the surface with a near field,
        by :func:`receiver_points` without), metres, same frame as the buffer.
    normals : (N, 3) float64
        Unit normals; they set the tangent-plane lower limit per azimuth.
    phi0 : (N,) float64
        Azimuth of direction 0 per receiver, radians (x axis = 0, counter-
        clockwise); direction k is ``phi0 + 2 pi k / K``.
    directions : int
        K, the number of azimuths.
    search : {'hierarchical', 'brute'}
    weighting : {'cosine', 'solid_angle'}
        How ``hidden`` weighs the sky (as :func:`baker.sky.sky_visibility`).

    Returns
    -------
    HorizonProfile
        ``elevation`` is ``max(horizon, tangent plane, 0)`` in [0, pi/2]
        (pi/2: no sky in that azimuth), the lower limit of the visible sky.
        Without layers that is the whole profile and ``hidden`` is 0; with
        layers, occluders floating above (a crown, a roof on posts) hide
        the further bands that ``hidden`` sums.

    Notes
    -----
    Receivers are processed in Morton order of their buffer cell (spatial
    locality keeps the pyramid in cache); results come back in input order.
    """
    _check_search(search)
    points = np.ascontiguousarray(points, np.float64)
    gx, gy = _grid_coordinates(buffer, points)
    order = _morton_order(gx, gy)
    found = _profile_in_order(buffer, points[order], gx[order], gy[order],
                              np.ascontiguousarray(normals, np.float64)[order],
                              np.ascontiguousarray(phi0, np.float64)[order], directions, search,
                              weighting)
    out = HorizonProfile(np.empty_like(found.elevation), np.empty_like(found.hidden),
                         np.empty_like(found.merged))
    for mine, theirs in zip(out, found):
        mine[order] = theirs
    return out


def horizon_elevation(buffer: HeightBuffer, points: np.ndarray, normals: np.ndarray,
                      phi0: np.ndarray, directions: int, search: str = "hierarchical"
                      ) -> np.ndarray:
    """(N, K) float32: the ``elevation`` of :func:`horizon_profile`."""
    return horizon_profile(buffer, points, normals, phi0, directions, search).elevation


def _check_search(search: str) -> None:
    if search not in SEARCH_MODES:
        raise ValueError(f"search must be one of {SEARCH_MODES}, got {search!r}")


def _profile_in_order(buffer, points, gx, gy, normals, phi0, directions, search, weighting):
    """:class:`HorizonProfile` of receivers (N, 3) with their grid coordinates, as ordered."""
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    if not 1 <= directions <= 1 << RAY_BITS:
        raise ValueError(f"directions must be 1 to {1 << RAY_BITS}, got {directions}")
    out = np.empty((len(gx), directions), np.float32)
    hidden = np.zeros(len(gx))
    merged = np.zeros(len(gx), np.int64)
    if len(gx) == 0:
        return HorizonProfile(out, hidden, merged)
    values, offsets, widths, heights = buffer.flat
    if buffer.layered:
        gap_start, gaps = buffer.gap_start, buffer.gaps
    else:
        gap_start, gaps = np.zeros(1, np.int32), np.zeros((0, 2), np.float32)
    if buffer.cell_triangles is not None:
        cell_start, cell_triangles, cell_tops, triangles = buffer.cell_triangles
    else:
        cell_start = np.zeros(1, np.int64)
        cell_triangles = np.zeros(0, np.int32)
        cell_tops = np.zeros(0)
        triangles = np.zeros((0, 3, 3))
    # chunks of receivers handed to threads as they free up: costs vary a lot
    # between open ground and street canyons, and static halves leave a core idle
    with numba.parallel_chunksize(PARALLEL_CHUNK):
        _search(values, offsets, widths, heights, buffer.cell_size, gap_start, gaps,
                np.ascontiguousarray(points, np.float64), np.ascontiguousarray(gx),
                np.ascontiguousarray(gy), np.ascontiguousarray(normals),
                np.ascontiguousarray(phi0), directions, search == "hierarchical",
                weighting == "cosine", buffer.near_field / buffer.cell_size, cell_start,
                cell_triangles, cell_tops, triangles, out, hidden, merged)
    return HorizonProfile(out, hidden, merged)


def _grid_coordinates(buffer: HeightBuffer, points: np.ndarray):
    """x and y of points in cells from the buffer's origin."""
    return ((points[:, 0] - buffer.origin[0]) / buffer.cell_size,
            (points[:, 1] - buffer.origin[1]) / buffer.cell_size)


def _morton_order(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Permutation sorting points by the Morton (Z-order) code of their buffer cell."""
    def spread(v):
        v = np.clip(v, 0, 65535).astype(np.uint64)
        v = (v | (v << np.uint64(8))) & np.uint64(0x00FF00FF)
        v = (v | (v << np.uint64(4))) & np.uint64(0x0F0F0F0F)
        v = (v | (v << np.uint64(2))) & np.uint64(0x33333333)
        return (v | (v << np.uint64(1))) & np.uint64(0x55555555)
    code = spread(np.floor(gx)) | (spread(np.floor(gy)) << np.uint64(1))
    return np.argsort(code, kind="stable")


@numba.njit(parallel=True, cache=True)
def _search(values, offsets, widths, heights, cell, gap_start, gaps, points, gx, gy, normals,
            phi0, K, hierarchical, cosine, near_cells, cell_start, cell_triangles, cell_tops,
            triangles, out, hidden, merged):
    dphi = 2.0 * np.pi / K
    cos_step = np.cos(dphi)
    sin_step = np.sin(dphi)
    chord = 2.0 * np.sin(dphi / 2.0)
    top = len(widths) - 1
    mroot = values[offsets[top]]
    layered = len(gaps) > 0
    for n in numba.prange(len(gx)):
        ox = gx[n]
        oy = gy[n]
        # never start exactly on a cell boundary (a zero crossing time)
        if ox == np.floor(ox):
            ox += 1e-7
        if oy == np.floor(oy):
            oy += 1e-7
        nx, ny, nz = normals[n, 0], normals[n, 1], normals[n, 2]
        bands = np.empty((BAND_CAPACITY, 2))
        sectioned = np.full(SECTIONED_SLOTS, -1, np.int64)
        hidden_sky = 0.0
        merges = 0
        # direction k by rotating direction k-1 by dphi: one cos/sin per receiver
        dx = np.cos(phi0[n])
        dy = np.sin(phi0[n])
        for k in range(K):
            if k > 0:
                dx, dy = dx * cos_step - dy * sin_step, dx * sin_step + dy * cos_step
            along = nx * dx + ny * dy  # horizontal part of the normal along the ray
            # best tangent so far starts at the lower limit of the visible sky
            if nz > 1e-12:
                tangent = max(0.0, -along / nz)
            else:
                # vertical or facing down: the tangent plane is an upper limit
                # (baker.sky applies it); no sky at all where it is below 0
                tangent = 0.0 if along > 0.0 else np.inf
            if tangent == np.inf:
                out[n, k] = np.pi / 2
                continue
            best, count, m = _march(values, offsets, widths, heights, top, mroot, cell,
                                    gap_start, gaps, layered, ox, oy, points[n], dx, dy,
                                    tangent, hierarchical, bands, near_cells, cell_start,
                                    cell_triangles, cell_tops, triangles, sectioned, k)
            out[n, k] = np.arctan(best)
            merges += m
            # the sky hidden by blocked bands above the lowest one (floating geometry)
            e_hi = np.arctan2(along, -nz) if nz < 0 else np.pi / 2
            for b in range(count):
                lo = np.arctan(bands[b, 0])
                hi = min(np.arctan(bands[b, 1]), e_hi)
                if hi > lo:
                    hidden_sky += sector_sky(lo, hi, nz, along, 1.0, dphi, chord, cosine)
        hidden[n] = hidden_sky
        merged[n] = merges


@numba.njit(cache=True)
def _march(values, offsets, widths, heights, top, mroot, cell, gap_start, gaps, layered,
           ox, oy, point, dx, dy, best, hierarchical, bands, near_cells, cell_start,
           cell_triangles, cell_tops, triangles, sectioned, ray):
    """March one ray (index ``ray`` of its receiver) from ``point`` (metres; (ox, oy)
    in cells): the tangent of the top of the lowest blocked band, from ``best``.

    Tangents are (height - z) / horizontal distance.  A cell the ray enters
    within ``near_cells`` blocks what its triangles do within the near field
    (:func:`_cell_sections`), from the receiver's own cell on.  Beyond, a solid column (a cell
    without gaps) blocks every tangent below (H - z) / t_mid, its top seen at
    the middle of the ray's crossing [t_in, t_out] (a wall anywhere in the
    cell is on average there).  A layered cell blocks exactly the tangents for
    which the ray meets its solid inside the cell: below (b0 - z) / t_in for
    its base up to the lowest gap, and [(b - z) / t_out, (t - z) / t_in] for
    each slab [b, t] above, so a thin sheet crossed over several cells blocks
    one contiguous band.  Blocked bands that do not touch the lowest one are
    kept in ``bands`` ((capacity, 2) tangents, ascending).

    Returns (best, bands in use, bands merged because the capacity ran out).
    """
    z = point[2]
    count = 0
    # keep off the grid axes: a zero component would give 0 * inf crossing times
    if abs(dx) < 1e-12:
        dx = 1e-12 if dx >= 0.0 else -1e-12
    if abs(dy) < 1e-12:
        dy = 1e-12 if dy >= 0.0 else -1e-12
    inv_dx = 1.0 / dx
    inv_dy = 1.0 / dy
    sx = 1 if dx > 0.0 else -1
    sy = 1 if dy > 0.0 else -1
    bx = 1 if dx > 0.0 else 0  # exit boundary of column i is i + bx
    by = 1 if dy > 0.0 else 0
    w0 = widths[0]
    h0 = heights[0]
    i = int(np.floor(ox))
    j = int(np.floor(oy))
    # without a near field the receiver's own column is skipped: it may hold
    # geometry beside the point
    if near_cells <= 0.0:
        if (i + bx - ox) * inv_dx <= (j + by - oy) * inv_dy:
            i += sx
        else:
            j += sy
    level = 0
    merged = 0
    # the near field ends at the exit of the cell the ray is in at near_cells: the
    # triangles' sections stop there, where the columns take over
    near_end = min((np.floor(ox + near_cells * dx) + bx - ox) * inv_dx,
                   (np.floor(oy + near_cells * dy) + by - oy) * inv_dy) * cell
    while i >= 0 and i < w0 and j >= 0 and j < h0:
        t_in = max((i + 1 - bx - ox) * inv_dx, (j + 1 - by - oy) * inv_dy)
        if hierarchical:
            gap = mroot - z
            if gap <= 0.0 or (best > 0.0 and best * t_in * cell >= gap * (1.0 + _MARGIN)):
                break  # nothing further along can rise above the best tangent
            jumped = False
            while level > 0:
                size = 1 << level
                bi = i >> level
                bj = j >> level
                gap = values[offsets[level] + bj * widths[level] + bi] - z
                if gap <= 0.0 or gap * (1.0 + _MARGIN) <= best * t_in * cell:
                    # jump to the first cell after the block, exactly as the DDA would
                    tx_out = ((bi + bx) * size - ox) * inv_dx
                    ty_out = ((bj + by) * size - oy) * inv_dy
                    if tx_out <= ty_out:
                        i = (bi + 1) * size if sx > 0 else bi * size - 1
                        j = min(max(int(np.floor(oy + tx_out * dy)), bj * size),
                                bj * size + size - 1)
                        while (j + by - oy) * inv_dy < tx_out:
                            j += sy
                        while (j - sy + by - oy) * inv_dy >= tx_out:
                            j -= sy
                    else:
                        j = (bj + 1) * size if sy > 0 else bj * size - 1
                        i = min(max(int(np.floor(ox + ty_out * dx)), bi * size),
                                bi * size + size - 1)
                        while (i + bx - ox) * inv_dx <= ty_out:
                            i += sx
                        while (i - sx + bx - ox) * inv_dx > ty_out:
                            i -= sx
                    if level < top:
                        level += 1
                    jumped = True
                    break
                level -= 1
            if jumped:
                continue
        c = j * w0 + i
        height = values[c]
        tx_exit = (i + bx - ox) * inv_dx
        ty_exit = (j + by - oy) * inv_dy
        t_out = min(tx_exit, ty_exit)
        if t_in < near_cells:
            t_in = max(t_in, 0.0)  # the receiver's own cell
            if height - z > best * t_in * cell:
                best, count, m = _cell_sections(cell_start[c], cell_start[c + 1],
                                                cell_triangles, cell_tops, triangles, point,
                                                dx, dy, t_in * cell, near_end, best, bands,
                                                count, sectioned, ray)
                merged += m
        elif height > -np.inf:
            first = gap_start[c] if layered else 0
            last = gap_start[c + 1] if layered else 0
            if last > first:
                # a layered cell follows the segment rule throughout: its solid
                # base seen from where the ray enters it
                tangent = (gaps[first, 0] - z) / (t_in * cell)
            else:
                tangent = (height - z) / (0.5 * (t_in + t_out) * cell)
            best, count, m = _block(-np.inf, tangent, best, bands, count)
            merged += m
            for g in range(first, last):
                slab_top = gaps[g + 1, 0] if g + 1 < last else height
                best, count, m = _block((gaps[g, 1] - z) / (t_out * cell),
                                        (slab_top - z) / (t_in * cell), best, bands, count)
                merged += m
        if tx_exit <= ty_exit:
            i += sx
        else:
            j += sy
        if hierarchical and level < top:
            level += 1
    return best, count, merged


@numba.njit(cache=True, inline="always")
def _block(lower, upper, best, bands, count):
    """Add the blocked tangent band [lower, upper] to the lowest band ``best`` and the
    bands above it.  Returns (best, bands in use, bands joined)."""
    if upper <= best:
        return best, count, 0
    if lower <= best:
        best, count = _absorb(upper, bands, count)
        return best, count, 0
    count, merged = _insert(lower, upper, bands, count)
    return best, count, merged


@numba.njit(cache=True, inline="always")
def _absorb(best, bands, count):
    """Raise the lowest band to ``best`` and swallow the bands it now reaches."""
    first = 0
    while first < count and bands[first, 0] <= best:
        best = max(best, bands[first, 1])
        first += 1
    if first > 0:
        for b in range(first, count):
            bands[b - first, 0] = bands[b, 0]
            bands[b - first, 1] = bands[b, 1]
    return best, count - first


@numba.njit(cache=True, inline="always")
def _insert(lower, upper, bands, count):
    """Add the band [lower, upper] (above the lowest) to the sorted disjoint list.

    Returns (count, merged): when the list is full, the two neighbours with
    the smallest gap between them are joined (that only hides more sky).
    """
    # skip the bands wholly below the new one, then swallow those it overlaps
    at = 0
    while at < count and bands[at, 1] < lower:
        at += 1
    end = at
    while end < count and bands[end, 0] <= upper:
        lower = min(lower, bands[end, 0])
        upper = max(upper, bands[end, 1])
        end += 1
    shift = 1 - (end - at)  # change in the number of bands
    if shift > 0:
        for b in range(count - 1, end - 1, -1):
            bands[b + shift, 0] = bands[b, 0]
            bands[b + shift, 1] = bands[b, 1]
    elif shift < 0:
        for b in range(end, count):
            bands[b + shift, 0] = bands[b, 0]
            bands[b + shift, 1] = bands[b, 1]
    bands[at, 0] = lower
    bands[at, 1] = upper
    count += shift
    merged = 0
    if count == len(bands):
        # keep a free slot: join the closest pair
        pick = 0
        for b in range(1, count - 1):
            if bands[b + 1, 0] - bands[b, 1] < bands[pick + 1, 0] - bands[pick, 1]:
                pick = b
        bands[pick, 1] = bands[pick + 1, 1]
        for b in range(pick + 1, count - 1):
            bands[b, 0] = bands[b + 1, 0]
            bands[b, 1] = bands[b + 1, 1]
        count -= 1
        merged = 1
    return count, merged


@numba.njit(cache=True, inline="always")
def _cell_sections(first, last, ids, tops, triangles, point, dx, dy, t_lo, near_end, best,
                   bands, count, sectioned, ray):
    """Blocked bands of one azimuth from the triangles ``ids[first:last]`` of a cell the
    ray enters at ``t_lo`` (metres).

    Each triangle blocks its whole section up to ``near_end`` (metres), the
    same band whichever of its cells the ray meets it in, so a triangle over
    several crossed cells is sectioned once: ``sectioned`` ((S,) int64, per
    receiver) remembers ``id << RAY_BITS | ray`` by ``id mod S`` (a collision only
    sections a triangle again, which adds nothing).  The band does not depend
    on the cell, so both traversals find the same bands.  Triangles come
    highest first by ``tops`` (their top over this cell), so the first whose top
    cannot rise above the best tangent ends the cell.  Returns (best, bands in
    use, bands joined).
    """
    merged = 0
    z = point[2]
    for e in range(first, last):
        if tops[e] - z <= best * t_lo:
            break
        f = ids[e]
        slot = f & (len(sectioned) - 1)
        key = (np.int64(f) << RAY_BITS) | ray
        if sectioned[slot] == key:
            continue
        sectioned[slot] = key
        found, lower, upper = _section(triangles[f], point, dx, dy, 1e-12, near_end)
        if found:
            best, count, m = _block(lower, upper, best, bands, count)
            merged += m
    return best, count, merged


@numba.njit(cache=True, inline="always")
def _section(tri, point, dx, dy, t_lo, t_hi):
    """The tangents a triangle blocks along one azimuth between horizontal
    distances t_lo and t_hi (metres, 0 < t_lo) from ``point``.

    The triangle meets the vertical half-plane of the azimuth in a segment;
    along it the tangent (z - z_p) / t is monotone, so its part in
    [t_lo, t_hi] blocks exactly the band between its ends' tangents.
    Returns (found, lower, upper).
    """
    px, py, pz = point[0], point[1], point[2]
    mx, my = -dy, dx  # normal of the vertical plane of the azimuth
    # signed distances of the corners from the plane, once each
    s0 = mx * (tri[0, 0] - px) + my * (tri[0, 1] - py)
    s1 = mx * (tri[1, 0] - px) + my * (tri[1, 1] - py)
    s2 = mx * (tri[2, 0] - px) + my * (tri[2, 1] - py)
    if (s0 > 0.0 and s1 > 0.0 and s2 > 0.0) or (s0 <= 0.0 and s1 <= 0.0 and s2 <= 0.0):
        return False, 0.0, 0.0
    # where the edges cross the plane: two points (t, z)
    found = 0
    t0 = z0 = t1 = z1 = 0.0
    for e in range(3):
        a = tri[e]
        b = tri[(e + 1) % 3]
        sa = s0 if e == 0 else (s1 if e == 1 else s2)
        sb = s1 if e == 0 else (s2 if e == 1 else s0)
        if (sa > 0.0) == (sb > 0.0):
            continue
        u = sa / (sa - sb)
        qt = dx * (a[0] + u * (b[0] - a[0]) - px) + dy * (a[1] + u * (b[1] - a[1]) - py)
        qz = a[2] + u * (b[2] - a[2])
        if found == 0:
            t0, z0 = qt, qz
        else:
            t1, z1 = qt, qz
        found += 1
    if found < 2:
        return False, 0.0, 0.0
    if t0 > t1:
        t0, z0, t1, z1 = t1, z1, t0, z0
    lo_t = max(t0, t_lo)
    hi_t = min(t1, t_hi)
    if hi_t < lo_t:
        return False, 0.0, 0.0
    if t1 - t0 > 1e-12 * hi_t:
        za = z0 + (z1 - z0) * (lo_t - t0) / (t1 - t0)
        zb = z0 + (z1 - z0) * (hi_t - t0) / (t1 - t0)
        ta = (za - pz) / lo_t
        tb = (zb - pz) / hi_t
    else:  # a vertical segment: one distance, a range of heights
        ta = (min(z0, z1) - pz) / lo_t
        tb = (max(z0, z1) - pz) / lo_t
    return True, min(ta, tb), max(ta, tb)
