"""UV-space rasterisation: coverage, interpolation, conservative edge texels."""

from __future__ import annotations

import numpy as np

from baker.raster import EDGE_INSET, rasterise_atlas


def _square(size_texels, page_size, offset=2.0):
    """Two triangles covering [offset, offset + size]^2 texels, world = 1 m per texel."""
    s, o = size_texels, offset
    uv = np.array([[[o, o], [o + s, o], [o + s, o + s]], [[o, o], [o + s, o + s], [o, o + s]]])
    world = np.concatenate([uv, np.zeros((2, 3, 1))], axis=2)  # x = u, y = v, z = 0
    normals = np.tile([0.0, 0, 1], (2, 3, 1))
    return uv / page_size, world, normals


def test_exact_square_covers_its_texels_with_centre_samples():
    uv, world, normals = _square(8, 16)
    tex = rasterise_atlas(uv, np.zeros(2, int), world, normals, 1, 16, 16)
    assert len(tex) == 64 and tex.centre_inside.all()
    # each texel's world position is its centre, but for centres on the shared
    # diagonal edge, which move inside their triangle by EDGE_INSET of its size
    on_edge = tex.x == tex.y
    np.testing.assert_allclose(tex.position[~on_edge, 0], tex.x[~on_edge] + 0.5)
    np.testing.assert_allclose(tex.position[~on_edge, 1], tex.y[~on_edge] + 0.5)
    shift = np.abs(tex.position[on_edge, :2] - (np.column_stack([tex.x, tex.y])[on_edge] + 0.5))
    assert (shift > 0).all() and (shift < 8 * EDGE_INSET).all()
    np.testing.assert_allclose(tex.normal, np.tile([0, 0, 1.0], (64, 1)))
    assert tex.degenerate_faces == 0


def test_partly_covered_texels_are_clamped_inside():
    uv, world, normals = _square(7.5, 16, offset=2.75)  # edges cut through texels
    tex = rasterise_atlas(uv, np.zeros(2, int), world, normals, 1, 16, 16)
    assert len(tex) == 9 * 9  # every texel it shares area with, not only those with centres inside
    assert (~tex.centre_inside).sum() == 9 * 9 - 7 * 7
    lo, hi = 2.75, 2.75 + 7.5
    assert (tex.position[:, :2] >= lo - 1e-9).all() and (tex.position[:, :2] <= hi + 1e-9).all()


def test_degenerate_triangles_are_counted_and_skipped():
    uv, world, normals = _square(4, 16)
    uv = np.concatenate([uv, [[[0.1, 0.1], [0.2, 0.2], [0.3, 0.3]]]])  # collinear
    world = np.concatenate([world, world[:1]])
    normals = np.concatenate([normals, normals[:1]])
    tex = rasterise_atlas(uv, np.zeros(3, int), world, normals, 1, 16, 16)
    assert tex.degenerate_faces == 1 and len(tex) == 16


def test_faces_go_to_their_page():
    uv, world, normals = _square(4, 8)
    tex = rasterise_atlas(np.concatenate([uv, uv]), np.array([0, 0, 1, 1]),
                          np.concatenate([world, world]), np.concatenate([normals, normals]),
                          2, 8, 8)
    assert (np.bincount(tex.page) == [16, 16]).all()
    assert set(tex.face[tex.page == 1]) == {2, 3}
