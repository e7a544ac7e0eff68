"""The bake as a function: stages, determinism, memory bound, covered texels."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import bake_instances, world_positions

from baker import shapes
from baker.bake import bake
from baker.config import config_from_dict
from baker.errors import BakerError


def test_stages_run_in_order_and_report_progress():
    events = []
    bake(shapes.demo_scene(), progress=events.append)
    starts = [e.stage for e in events if e.kind == "start"]
    assert starts == ["unwrap", "rasterise", "covered", "height buffer", "search", "dilate"]
    ends = [e for e in events if e.kind == "end"]
    assert [e.stage for e in ends] == starts and all(e.seconds >= 0 for e in ends)
    progress = [e for e in events if e.kind == "progress"]
    assert progress and progress[-1].done == progress[-1].total


def test_bake_is_reproducible_and_search_modes_agree():
    scene = shapes.demo_scene()
    a = bake(scene)
    b = bake(scene)
    np.testing.assert_array_equal(a.pages, b.pages)
    brute = bake(scene, config_from_dict({"horizon": {"search": "brute"}}))
    np.testing.assert_array_equal(a.visibility, brute.visibility)


def test_memory_bound_grows_an_automatic_cell_and_is_reported():
    cfg = config_from_dict({"atlas": {"texels_per_unit": 10}, "horizon": {"max_buffer_mb": 1}})
    result = bake(shapes.demo_scene(), cfg)
    info = result.report["paths"]["horizon"]["height_buffer"]
    assert info["capped_by_memory_bound"] and info["cell_size"] > 1 / 10
    assert info["megabytes"] <= 1.0
    assert result.buffer.nbytes <= 2**20


def test_ground_is_darker_near_the_building():
    result = bake(shapes.demo_scene(), config_from_dict({"horizon": {"directions": 32}}))
    pos = world_positions(result)
    ground = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2]) < 1e-6) & ~result.covered
    # along the building's south wall (y = -8), moving away from it
    strip = ground & (np.abs(pos[:, 0]) < 5)
    near = strip & (pos[:, 1] > -10) & (pos[:, 1] < -9)
    far = strip & (pos[:, 1] > -25) & (pos[:, 1] < -24)
    assert result.visibility[near].mean() < result.visibility[far].mean() - 0.1
    roof = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2] - 12) < 1e-6)
    np.testing.assert_allclose(result.visibility[roof], 1.0, atol=1e-9)


def test_texels_under_an_overhang_are_covered():
    """A slab on thin legs: the ground below it is covered, the ground around it is not."""
    slab = shapes.box("slab", (-3, -3, 3), (3, 3, 3.3))
    ground = shapes.plane("ground", 20, 20)
    result = bake_instances([slab, ground])
    pos = world_positions(result)
    on_ground = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2]) < 1e-6)
    inside = on_ground & (np.abs(pos[:, 0]) < 2.8) & (np.abs(pos[:, 1]) < 2.8)
    outside = on_ground & ((np.abs(pos[:, 0]) > 3.2) | (np.abs(pos[:, 1]) > 3.2))
    assert result.covered[inside].all() and not result.covered[outside].any()
    # the slab's underside faces down: covered too (by itself)
    underside = result.texels.normal[:, 2] < -0.99
    assert result.covered[underside].all()
    assert result.report["texels"]["covered"] == int(result.covered.sum())


def test_sky_colour_scales_rgb_only():
    cfg = config_from_dict({"sky": {"sky_color": [0.5, 1.0, 2.0]}})
    result = bake(shapes.demo_scene(), cfg)
    t = result.texels
    np.testing.assert_allclose(result.pages[t.page, t.y, t.x, :3],
                               result.visibility[:, None] * [0.5, 1.0, 2.0], rtol=1e-6)
    np.testing.assert_array_equal(result.pages[t.page, t.y, t.x, 3], 1.0)


def test_bakes_over_a_memory_bound_are_refused_before_any_work():
    events = []
    with pytest.raises(BakerError, match=r"height buffer of \d+ x \d+ cells of 0.01 m would "
                                         r"need .* MiB, over horizon.max_buffer_mb = 1; raise"):
        bake(shapes.demo_scene(), config_from_dict(
            {"horizon": {"cell_size": 0.01, "max_buffer_mb": 1}}), progress=events.append)
    with pytest.raises(BakerError, match=r"atlas would need about .* MiB .* over "
                                         r"atlas.max_memory_mb = 100; lower atlas.texels_per_unit"):
        bake(shapes.demo_scene(), config_from_dict(
            {"atlas": {"texels_per_unit": 100, "max_memory_mb": 100}}), progress=events.append)
    assert events == []  # not even the unwrap started
