"""Horizon search: the hierarchical traversal equals brute force exactly."""

from __future__ import annotations

import numpy as np
import pytest

from baker.heightbuffer import HeightBuffer, max_pyramid
from baker.horizon import SLOPE_BIAS, direction_offsets, horizon_elevation, receiver_points


def _random_buffer(rng, rows, cols, cell, empty_fraction=0.2):
    heights = rng.gamma(0.6, 4.0, (rows, cols)).astype(np.float32)
    # blocky "buildings" plus holes with nothing in them
    heights[rng.random((rows, cols)) < empty_fraction] = -np.inf
    heights += 20 * (rng.random((rows // 8 + 1, cols // 8 + 1)) < 0.1).repeat(8, 0).repeat(
        8, 1)[:rows, :cols].astype(np.float32)
    return HeightBuffer(origin=np.array([-3.0, 7.0]), cell_size=cell, levels=max_pyramid(heights))


def _random_receivers(rng, buffer, n):
    rows, cols = buffer.shape
    c = buffer.cell_size
    xy = buffer.origin + rng.random((n, 2)) * [cols * c, rows * c]
    # a quarter exactly on cell boundaries, to exercise the nudge off them
    on_edge = rng.random(n) < 0.25
    xy[on_edge] = buffer.origin + np.floor((xy[on_edge] - buffer.origin) / c) * c
    z = rng.uniform(-2, 30, n)
    normals = rng.normal(size=(n, 3))
    normals[: n // 3] = [0, 0, 1]  # many level receivers, some facing down
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return np.column_stack([xy, z]), normals


@pytest.mark.parametrize("seed,rows,cols,directions", [
    (0, 64, 64, 16), (1, 37, 101, 7), (2, 256, 128, 24), (3, 1, 1, 8), (4, 1, 300, 5),
    (5, 513, 3, 12)])
def test_hierarchical_equals_brute_on_random_fields(seed, rows, cols, directions):
    rng = np.random.default_rng(seed)
    buffer = _random_buffer(rng, rows, cols, cell=0.37)
    points, normals = _random_receivers(rng, buffer, 2000)
    phi0 = direction_offsets(np.arange(len(points)), directions)
    hier = horizon_elevation(buffer, points, normals, phi0, directions, "hierarchical")
    brute = horizon_elevation(buffer, points, normals, phi0, directions, "brute")
    np.testing.assert_array_equal(hier, brute)
    assert (hier >= 0).all() and (hier <= np.pi / 2).all()


def test_hierarchical_equals_brute_along_grid_axes():
    """Azimuths exactly along the axes and diagonals, receivers at cell centres and corners."""
    rng = np.random.default_rng(7)
    buffer = _random_buffer(rng, 128, 96, cell=1.0)
    g = np.arange(5, 90, 7, dtype=float)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    xy = np.concatenate([xy, xy + 0.5]) + buffer.origin
    points = np.column_stack([xy, np.full(len(xy), 3.0)])
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    phi0 = np.zeros(len(points))
    for k in (4, 8, 16):
        hier = horizon_elevation(buffer, points, normals, phi0, k, "hierarchical")
        brute = horizon_elevation(buffer, points, normals, phi0, k, "brute")
        np.testing.assert_array_equal(hier, brute)


def test_single_column_elevation():
    """One column of height h, seen along the x axis from the centre of a cell 10 cells away."""
    heights = np.full((21, 41), -np.inf, np.float32)
    heights[10, 30] = 5.0
    buffer = HeightBuffer(origin=np.zeros(2), cell_size=1.0, levels=max_pyramid(heights))
    point = np.array([[20.5, 10.5, 0.0]])
    up = np.array([[0.0, 0.0, 1.0]])
    e = horizon_elevation(buffer, point, up, np.array([1e-6]), 4, "hierarchical")
    # crossing [9.5, 10.5] -> seen at 10.0; the other three azimuths see nothing
    assert e[0, 0] == pytest.approx(np.arctan(5.0 / 10.0), abs=1e-6)
    np.testing.assert_array_equal(e[0, 1:], 0.0)


def test_tangent_plane_limits():
    """No sky below the tangent plane: facing down gives pi/2 everywhere it points into."""
    buffer = HeightBuffer(origin=np.zeros(2), cell_size=1.0,
                          levels=max_pyramid(np.full((8, 8), -np.inf, np.float32)))
    points = np.array([[4.5, 4.5, 0.0]] * 3)
    normals = np.array([[0, 0, -1.0], [1.0, 0, 0], [np.sin(0.4), 0, np.cos(0.4)]])
    phi0 = np.full(3, 1e-3)
    e = horizon_elevation(buffer, points, normals, phi0, 4, "brute")
    np.testing.assert_array_equal(e[0], np.float32(np.pi / 2))
    assert e[1, 0] == 0 and e[1, 2] == np.float32(np.pi / 2)  # wall: open ahead, closed behind
    assert e[2, 2] == pytest.approx(0.4, abs=1e-5) and e[2, 0] == 0  # tilted: plane behind


def test_direction_offsets_deterministic_and_in_range():
    a = direction_offsets(np.arange(100000), 16)
    b = direction_offsets(np.arange(100000), 16)
    np.testing.assert_array_equal(a, b)
    assert a.min() >= 0 and a.max() < 2 * np.pi / 16
    # roughly uniform: every tenth of the range is used
    assert len(np.unique(np.floor(a / (2 * np.pi / 16) * 10))) == 10


def test_receiver_offset_is_slope_scaled():
    points = np.zeros((3, 3))
    s = 0.3
    normals = np.array([[0, 0, 1.0], [1.0, 0, 0], [np.sin(s), 0, np.cos(s)]])
    moved = receiver_points(points, normals, cell_size=0.5)
    assert moved[0, 2] == pytest.approx(0.5e-3)  # level: only the epsilon
    assert moved[1, 0] == pytest.approx(0.5 * (1e-3 + np.sqrt(2)))  # a wall leaves its columns
    # a slope: SLOPE_BIAS diagonals (fading as it steepens) along the normal
    bias = 1 + (SLOPE_BIAS - 1) * np.cos(s)
    assert np.linalg.norm(moved[2]) == pytest.approx(0.5 * (1e-3 + bias * np.sqrt(2) * np.sin(s)))


def test_hierarchical_equals_brute_on_delft(delft_path):
    """The real scene: texels of a default bake, a spread subset for the brute force."""
    from baker.pipeline import bake
    from baker.scene import load_scene

    result = bake(load_scene(delft_path))
    texels = result.texels
    pick = np.random.default_rng(0).choice(len(texels), 20000, replace=False)
    points = receiver_points(texels.position[pick], texels.normal[pick], result.buffer.cell_size,
                             texels.face_normal[pick])
    phi0 = direction_offsets(pick, 16)
    hier = horizon_elevation(result.buffer, points, texels.normal[pick], phi0, 16, "hierarchical")
    brute = horizon_elevation(result.buffer, points, texels.normal[pick], phi0, 16, "brute")
    np.testing.assert_array_equal(hier, brute)
    assert (hier > 0).mean() > 0.3  # the scene really occludes
