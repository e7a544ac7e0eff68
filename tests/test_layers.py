"""The layered height buffer: the sky under floating geometry, exactly where closed forms exist.

Closed forms: a horizontal rectangle of known size at known height over open
ground hides, from a ground point below it, the sky inside its outline.  The
cosine-weighted part is the view factor from a point to a parallel
rectangle, the solid-angle part its solid angle over 2 pi; a point below the
rectangle splits it into four rectangles that each have a corner above the
point.  The slab's sides are above its bottom face, so they hide nothing more
from below.  Tolerances: with a near field over the whole slab only the 64
directions err, by under 1e-3 whatever the cell; with columns (layered, no
near field) the 0.25 m cells make the slab up to a cell larger, by up to 0.025.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import bake_instances, village_scene, world_positions
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from baker import shapes
from baker.config import config_from_overrides
from baker.heightbuffer import buffer_grid, build_height_buffer
from baker.horizon import direction_offsets, horizon_profile, receiver_points
from baker.pipeline import bake
from baker.sky import sky_visibility


def _corner_rectangle(a, b, weighting):
    """Sky share hidden by an a x b rectangle (in units of its height) with a corner
    straight above the point."""
    if weighting == "cosine":
        sa, sb = np.sqrt(1 + a * a), np.sqrt(1 + b * b)
        return (a / sa * np.arctan(b / sa) + b / sb * np.arctan(a / sb)) / (2 * np.pi)
    return np.arctan(a * b / np.sqrt(1 + a * a + b * b)) / (2 * np.pi)


def rectangle_visibility(x, y, lo, hi, height, weighting):
    """Sky visibility at ground points (x, y) below a horizontal rectangle lo..hi at ``height``."""
    hidden = sum(_corner_rectangle(np.abs(cx - x) / height, np.abs(cy - y) / height, weighting)
                 for cx in (lo[0], hi[0]) for cy in (lo[1], hi[1]))
    return 1.0 - hidden


SLABS = {
    # a 10 x 10 m slab 0.5 m thick, its underside at 3 m
    "square slab": ((-5, -5), (5, 5), 3.0),
    # a bridge deck, 8 m wide, 120 m long, its underside at 5 m
    "bridge deck": ((-4, -60), (4, 60), 5.0),
}


def _under_slab(name, cell, weighting="cosine", extra=(), near_field=200.0):
    """(baked, exact, result, mask) for ground texels under a slab, 1 m inside its edge."""
    lo, hi, height = SLABS[name]
    slab = shapes.box("slab", (*lo, height), (*hi, height + 0.5))
    ground = shapes.plane("ground", 160, 160)
    result = bake_instances([ground, slab, *extra], directions=64, cell_size=cell,
                            weighting=weighting, near_field=near_field)
    p = world_positions(result)
    under = ((np.abs(p[:, 2]) < 1e-6) & (p[:, 0] > lo[0] + 1) & (p[:, 0] < hi[0] - 1)
             & (p[:, 1] > lo[1] + 1) & (p[:, 1] < hi[1] - 1)
             & (np.abs(p[:, 1]) < 20))  # the deck is long: its middle suffices
    assert under.sum() > 100
    exact = rectangle_visibility(p[under, 0], p[under, 1], lo, hi, height, weighting)
    return result.visibility[under], exact, result, under


@pytest.mark.parametrize("weighting", ["cosine", "solid_angle"])
@pytest.mark.parametrize("name", list(SLABS))
def test_sky_under_a_floating_slab_matches_the_closed_form(name, weighting):
    """The near field over the whole slab: exact but for the directions, whatever the
    cell.  Layered columns, 0.25 m cells: the conservative cells make the slab up to
    a cell larger, so the bake is darker, by at most 0.025 (0.013 on average)."""
    baked, exact, _, under = _under_slab(name, 0.25, weighting)
    assert np.abs(baked - exact).max() < 1e-3
    coarse, _, _, _ = _under_slab(name, 1.0, weighting)
    np.testing.assert_allclose(coarse, baked, rtol=0, atol=1e-9)
    baked, exact, result, under = _under_slab(name, 0.25, weighting, near_field=0)
    error = baked - exact
    assert np.abs(error).max() < 0.025 and -0.016 < error.mean() < 0
    # the solid-column buffer of the seed paper sees no sky there: to it these
    # texels are inside solid
    columns = bake_instances(result.scene.instances, directions=64, cell_size=0.25,
                             weighting=weighting, max_gaps=0, near_field=0)
    assert columns.visibility[under].max() < 0.05
    assert columns.report["paths"]["horizon"]["covered_in_solid"] >= under.sum()
    gaps = result.report["paths"]["horizon"]["height_buffer"]["layers"]
    assert gaps["cells_with_gaps"] > 0 and gaps["enclosed_gaps_filled"] > 0  # the slab's inside
    # the ground under the slab is covered, and in open air
    assert result.covered[under].all()
    assert result.report["texels"]["covered_in_open_air"] >= under.sum()


def test_column_slab_error_halves_with_the_cell():
    coarse = _under_slab("bridge deck", 0.25, near_field=0)
    fine = _under_slab("bridge deck", 0.125, near_field=0)
    assert np.abs(fine[0] - fine[1]).max() < 0.6 * np.abs(coarse[0] - coarse[1]).max()


def test_thin_posts_do_not_seal_the_space_under_a_roof():
    """A roof on four 0.2 m posts: the posts hide a little low sky, the roof stays open."""
    posts = [shapes.box(f"post{k}", (x - 0.1, y - 0.1, 0), (x + 0.1, y + 0.1, 3.0))
             for k, (x, y) in enumerate([(-4.8, -4.8), (4.8, -4.8), (4.8, 4.8), (-4.8, 4.8)])]
    open_roof, exact, _, _ = _under_slab("square slab", 0.25)
    on_posts, _, result, _ = _under_slab("square slab", 0.25, extra=posts)
    assert (on_posts <= open_roof + 1e-12).all()  # posts only add solid
    assert on_posts.mean() > 0.9 * exact.mean()


def test_a_closed_building_has_no_gaps_and_bakes_as_columns():
    """Its inside is sealed: filled, so the demo costs and bakes what the plain buffer does."""
    scene = shapes.demo_scene()
    layered = bake_instances(scene.instances)
    plain = bake_instances(scene.instances, max_gaps=0)
    np.testing.assert_array_equal(layered.visibility, plain.visibility)
    info = layered.report["paths"]["horizon"]["height_buffer"]
    assert info["layers"]["gaps"] == 0 and info["layers"]["enclosed_gaps_filled"] > 0
    assert layered.buffer.gaps is None
    # the ground under it is inside the building, not under an overhang
    p = world_positions(layered)
    under = (np.abs(p[:, 2]) < 1e-6) & (p[:, 0] > -9) & (p[:, 0] < 9) & (p[:, 1] > -7) \
        & (p[:, 1] < -2)
    assert layered.covered[under].all()
    assert layered.report["paths"]["horizon"]["covered_in_solid"] >= under.sum()
    assert layered.report["texels"]["covered_in_open_air"] < 0.01 * len(layered.texels)


def test_a_height_field_bakes_identically_with_and_without_layers():
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:40, 0:40] * 1.0
    z = 3 * np.sin(x / 6) * np.cos(y / 9) + rng.normal(0, 0.2, x.shape)
    terrain = shapes.heightfield("terrain", z, 1.0)
    layered = bake_instances([terrain], near_field=0)
    plain = bake_instances([terrain], max_gaps=0, near_field=0)
    np.testing.assert_array_equal(layered.visibility, plain.visibility)
    assert layered.buffer.gaps is None


def _floating_boxes(rng, count):
    boxes = []
    for k in range(count):
        x, y = rng.uniform(-8, 8, 2)
        w, d = rng.uniform(0.3, 4, 2)
        z0 = rng.uniform(0.5, 6)
        boxes.append(shapes.box(f"b{k}", (x, y, z0), (x + w, y + d, z0 + rng.uniform(0.1, 3))))
    return boxes


def _triangles(instances):
    return np.concatenate([inst.world_vertices()[inst.faces] for inst in instances])


def _layered_buffer(instances, cell=0.3, max_gaps=4, near_field=0.0):
    tri = _triangles(instances)
    origin, shape = buffer_grid(np.array([-12.0, -12.0]), np.array([12.0, 12.0]), cell, 2)
    return build_height_buffer(tri, origin, cell, shape, max_gaps, near_field=near_field)


def _receivers(rng, n):
    xy = rng.uniform(-10, 10, (n, 2))
    normals = rng.normal(size=(n, 3))
    normals[:, 2] = np.abs(normals[:, 2]) + 0.3
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return np.column_stack([xy, rng.uniform(0.0, 2.0, n)]), normals


@pytest.mark.parametrize("near_field", [0.0, 4.0, 100.0])
def test_hierarchical_equals_brute_on_layered_buffers(near_field):
    rng = np.random.default_rng(7)
    ground = shapes.plane("ground", 30, 30)
    for trial in range(4):
        buffer = _layered_buffer([ground, *_floating_boxes(rng, 12)], max_gaps=1 + trial,
                                 near_field=near_field)
        assert buffer.layered
        points, normals = _receivers(rng, 3000)
        phi0 = direction_offsets(np.arange(len(points)), 24)
        hier = horizon_profile(buffer, points, normals, phi0, 24, "hierarchical")
        brute = horizon_profile(buffer, points, normals, phi0, 24, "brute")
        for a, b in zip(hier, brute):
            np.testing.assert_array_equal(a, b)
        assert (hier.hidden > 0).mean() > 0.3  # the floating bands are really there


def test_hierarchical_equals_brute_on_the_village():
    """The real houses' eaves and the tree, every texel, both traversals."""
    village = village_scene()
    hier = bake(village, config_from_overrides({"texels_per_unit": 2}))
    brute = bake(village, config_from_overrides({"texels_per_unit": 2, "search": "brute"}))
    np.testing.assert_array_equal(hier.visibility, brute.visibility)
    assert hier.buffer.layered


common = settings(max_examples=25, deadline=None, derandomize=True,
                  suppress_health_check=[HealthCheck.too_slow])


def _visibility(buffer, points, normals, k=16):
    phi0 = direction_offsets(np.arange(len(points)), k)
    profile = horizon_profile(buffer, points, normals, phi0, k)
    return sky_visibility(profile.elevation, normals, phi0, "cosine", profile.hidden)


@common
@given(seed=st.integers(0, 10_000), count=st.integers(1, 10),
       near_field=st.sampled_from([0.0, 100.0]))
def test_adding_geometry_never_raises_visibility(seed, count, near_field):
    rng = np.random.default_rng(seed)
    base = [shapes.plane("ground", 30, 30), *_floating_boxes(rng, count)]
    more = base + _floating_boxes(rng, 1)
    points, normals = _receivers(rng, 400)
    before = _layered_buffer(base, near_field=near_field)
    if not near_field:
        points = receiver_points(points, normals, before.cell_size)
    assert (_visibility(_layered_buffer(more, near_field=near_field), points, normals)
            <= _visibility(before, points, normals) + 1e-12).all()


@common
@given(seed=st.integers(0, 10_000), count=st.integers(2, 12))
def test_filling_a_gap_never_raises_visibility(seed, count):
    """Filling a gap (adding a solid interval) can only hide sky.

    One exception is by design (docs/method.md, "Layered height buffer"): a
    cell whose last gap is filled becomes a column again, whose top is seen
    at the middle of the crossing rather than at its entry; so the gap
    filled here is one of a cell's several.
    """
    rng = np.random.default_rng(seed)
    buffer = _layered_buffer([shapes.plane("ground", 30, 30), *_floating_boxes(rng, count)])
    per_cell = np.diff(buffer.gap_start) if buffer.layered else np.zeros(1)
    several = np.repeat(per_cell > 1, per_cell)
    if not several.any():
        return
    points, normals = _receivers(rng, 400)
    points = receiver_points(points, normals, buffer.cell_size)
    fill = np.zeros(len(buffer.gaps), bool)
    fill[rng.choice(np.flatnonzero(several))] = True
    fewer = buffer.with_gaps_filled(fill)
    assert (_visibility(fewer, points, normals) <= _visibility(buffer, points, normals)
            + 1e-12).all()
