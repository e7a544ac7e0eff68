"""Height buffer: conservative top-down rasterisation and its max pyramid."""

from __future__ import annotations

import numpy as np

from baker.heightbuffer import buffer_grid, build_height_buffer, max_pyramid


def test_pyramid_levels_hold_the_max_of_their_children():
    rng = np.random.default_rng(0)
    level0 = rng.normal(size=(37, 70)).astype(np.float32)
    levels = max_pyramid(level0)
    assert levels[-1].shape == (1, 1) and levels[-1][0, 0] == level0.max()
    for level, (upper, lower) in enumerate(zip(levels[1:], levels[:-1]), start=1):
        rows, cols = lower.shape
        for j, i in [(0, 0), (upper.shape[0] - 1, upper.shape[1] - 1), (3 % upper.shape[0], 1 % upper.shape[1])]:
            block = lower[2 * j:min(rows, 2 * j + 2), 2 * i:min(cols, 2 * i + 2)]
            assert upper[j, i] == block.max()
        # a level-L cell bounds every level-0 cell under it
        size = 2 ** level
        j, i = upper.shape[0] - 1, upper.shape[1] - 1
        assert upper[j, i] == level0[j * size:(j + 1) * size, i * size:(i + 1) * size].max()


def test_thin_wall_is_never_missed():
    """A zero-thickness vertical quad, thinner than a cell, at an arbitrary angle."""
    a = np.array([1.3, 1.1, 0.0])
    b = np.array([8.7, 6.2, 0.0])
    up = np.array([0, 0, 5.0])
    quad = np.array([[a, b, b + up], [a, b + up, a + up]])
    origin, shape = buffer_grid(np.zeros(2), np.array([10.0, 10.0]), 1.0, 0)
    buf = build_height_buffer(quad, origin, 1.0, shape)
    # every cell the segment a-b passes through holds the wall's height
    t = np.linspace(0, 1, 10001)
    xy = a[:2] + t[:, None] * (b - a)[:2]
    cells = np.floor((xy - origin) / 1.0).astype(int)
    assert (buf.levels[0][cells[:, 1], cells[:, 0]] == 5.0).all()
    assert np.isinf(buf.levels[0]).sum() > 0.5 * buf.levels[0].size  # and little else


def test_cell_bounds_a_sloped_triangle_from_above():
    """Cells hold an upper bound of the surface over them, within one cell's rise."""
    tri = np.array([[[0.0, 0, 0], [10, 0, 5], [0, 10, 0]]])  # z = x / 2
    origin, shape = buffer_grid(np.zeros(2), np.array([10.0, 10.0]), 0.5, 0)
    buf = build_height_buffer(tri, origin, 0.5, shape)
    h = buf.levels[0]
    rows, cols = np.nonzero(np.isfinite(h))
    x_far = origin[0] + (cols + 1) * 0.5
    assert (h[rows, cols] >= (origin[0] + cols * 0.5) / 2 - 1e-6).all()
    np.testing.assert_allclose(h[rows, cols], np.minimum(x_far / 2, 5.0), atol=1e-5)


def test_grid_covers_the_box_with_margin_and_is_centred():
    origin, (rows, cols) = buffer_grid(np.array([-3.0, 2.0]), np.array([5.0, 4.0]), 0.5, 4)
    assert origin[0] <= -3 - 4 * 0.5 and origin[1] <= 2 - 4 * 0.5
    assert origin[0] + cols * 0.5 >= 5 + 2.0 and origin[1] + rows * 0.5 >= 4 + 2.0
    # the box's centre (1, 3) is a cell centre: boundaries at half cells from it
    np.testing.assert_allclose(origin + np.array([cols, rows]) * 0.5 / 2, [1.0, 3.0])
    assert rows % 2 == 1 and cols % 2 == 1
    assert ((1.0 - origin[0]) / 0.5) % 1.0 == 0.5


def test_steep_triangles_get_their_exact_height_over_each_cell():
    """A vertical spike (4 m base on the ground, apex 10 m over its middle) rises
    5 m per metre: each cell holds the spike's own height over it, not the apex."""
    spike = np.array([[[0.0, 0.3, 0.0], [4.0, 0.3, 0.0], [2.0, 0.3, 10.0]]])
    origin, shape = buffer_grid(np.array([0.0, 0.0]), np.array([4.0, 0.6]), 0.5, 1)
    buf = build_height_buffer(spike, origin, 0.5, shape)
    row = buf.levels[0][int((0.3 - origin[1]) // 0.5)]
    x_lo = origin[0] + 0.5 * np.arange(len(row))
    # exact max of the spike over [x, x + 0.5]: at the point nearest its apex
    nearest = np.clip(2.0, x_lo, x_lo + 0.5)
    exact = np.where((x_lo + 0.5 > 0) & (x_lo < 4), 10.0 - 5.0 * np.abs(nearest - 2.0), -np.inf)
    np.testing.assert_allclose(row, exact, atol=1e-5)
    # a wall (a vertical quad of two triangles) keeps its full height in every cell
    a, b, up = np.array([0.2, 0.3, 0.0]), np.array([3.9, 0.3, 0.0]), np.array([0, 0, 6.0])
    wall = np.array([[a, b, b + up], [a, b + up, a + up]])
    row = build_height_buffer(wall, origin, 0.5, shape).levels[0][int((0.3 - origin[1]) // 0.5)]
    x_lo = origin[0] + 0.5 * np.arange(len(row))
    touched = (x_lo + 0.5 >= 0.2) & (x_lo <= 3.9)
    np.testing.assert_array_equal(row, np.where(touched, 6.0, -np.inf))
