"""Property-based tests (hypothesis) on generated height fields and meshes."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from baker import shapes
from baker.heightbuffer import HeightBuffer, max_pyramid
from baker.horizon import direction_offsets, horizon_elevation
from baker.sky import sky_visibility

heights = st.integers(1, 40).flatmap(lambda rows: st.integers(1, 40).flatmap(
    lambda cols: arrays(np.float32, (rows, cols),
                        elements=st.floats(-5, 30, width=32) | st.just(-np.inf))))


@st.composite
def receivers(draw, count=st.integers(1, 40)):
    n = draw(count)
    xy = draw(arrays(np.float64, (n, 2), elements=st.floats(-0.2, 1.2)))
    z = draw(arrays(np.float64, n, elements=st.floats(-6, 35)))
    normals = draw(arrays(np.float64, (n, 3), elements=st.floats(-1, 1)))
    normals[np.linalg.norm(normals, axis=1) < 1e-3] = (0, 0, 1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return xy, z, normals


def _buffer(h, cell):
    return HeightBuffer(origin=np.array([-1.5, 2.0]), cell_size=cell, levels=max_pyramid(h))


def _points(buffer, xy, z):
    rows, cols = buffer.shape
    return np.column_stack([buffer.origin + xy * [cols * buffer.cell_size,
                                                  rows * buffer.cell_size], z])


# derandomized: the same examples on every run, so CI never meets a new one by chance
# (run with --hypothesis-seed=random to explore)
common = settings(max_examples=60, deadline=None, derandomize=True,
                  suppress_health_check=[HealthCheck.too_slow])


@common
@given(h=heights, rec=receivers(), k=st.integers(1, 24), cell=st.floats(0.05, 5))
def test_hierarchical_equals_brute(h, rec, k, cell):
    buffer = _buffer(h, cell)
    points = _points(buffer, rec[0], rec[1])
    phi0 = direction_offsets(np.arange(len(points)), k)
    np.testing.assert_array_equal(
        horizon_elevation(buffer, points, rec[2], phi0, k, "hierarchical"),
        horizon_elevation(buffer, points, rec[2], phi0, k, "brute"))


@common
@given(h=heights, rec=receivers(), k=st.integers(1, 24),
       weighting=st.sampled_from(["cosine", "solid_angle"]))
def test_visibility_in_unit_interval(h, rec, k, weighting):
    buffer = _buffer(h, 0.5)
    points = _points(buffer, rec[0], rec[1])
    phi0 = direction_offsets(np.arange(len(points)), k)
    e = horizon_elevation(buffer, points, rec[2], phi0, k)
    assert ((e >= 0) & (e <= np.float32(np.pi / 2))).all()
    v = sky_visibility(e, rec[2], phi0, weighting)
    assert ((v >= 0) & (v <= 1)).all()


@common
@given(h=heights, rec=receivers(), data=st.data(),
       weighting=st.sampled_from(["cosine", "solid_angle"]))
def test_an_occluder_never_raises_visibility(h, rec, data, weighting):
    occluder = data.draw(arrays(np.float32, h.shape,
                                elements=st.floats(-5, 40, width=32) | st.just(-np.inf)))
    base, more = _buffer(h, 0.5), _buffer(np.maximum(h, occluder), 0.5)
    points = _points(base, rec[0], rec[1])
    k = 12
    phi0 = direction_offsets(np.arange(len(points)), k)
    e0 = horizon_elevation(base, points, rec[2], phi0, k)
    e1 = horizon_elevation(more, points, rec[2], phi0, k)
    assert (e1 >= e0).all()
    assert (sky_visibility(e1, rec[2], phi0, weighting)
            <= sky_visibility(e0, rec[2], phi0, weighting) + 1e-12).all()


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(bumps=arrays(np.float64, (3, 4), elements=st.floats(0, 1)))
def test_horizon_and_embree_agree_on_generated_terrain(bumps):
    """Random smooth terrain (three Gaussian hills, slopes up to about 1): mean
    |difference| under 0.01.  Hills narrower than a few mesh cells are left out:
    on such spikes the interpolated normals point up while the faces are steep,
    and the two methods disagree about what the normals mean, not about the sky."""
    from conftest import bake_instances

    y, x = np.mgrid[0:25, 0:25] * 1.0
    z = sum(6 * b[0] * np.exp(-((x - 24 * b[1]) ** 2 + (y - 24 * b[2]) ** 2) / (12 + 40 * b[3]))
            for b in bumps)
    terrain = [shapes.heightfield("terrain", z, 1.0)]
    horizon = bake_instances(terrain, directions=64, cell_size=0.25)
    rays = bake_instances(terrain, method="embree", samples=256)
    d = horizon.visibility - rays.visibility
    assert np.abs(d).mean() < 0.01
    se = np.sqrt(rays.visibility * (1 - rays.visibility) / 256)
    assert (np.abs(d) <= 0.03 + 4 * se).all()
