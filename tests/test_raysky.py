"""The Embree ray bake: sampling, reproducibility, AO distance, inside texels, hybrid."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import bake_instances, world_positions

from baker import shapes
from baker.config import config_from_overrides
from baker.pipeline import bake
from baker.raysky import sample_directions


@pytest.mark.parametrize("normal", [(0, 0, 1.0), (1.0, 0, 0), (0, 0, -1.0), (0.6, 0, 0.8)])
def test_cosine_directions_are_cosine_distributed_about_the_normal(normal):
    n = np.array([normal])
    d, sky = sample_directions(n, np.arange(1), 4096, seed=3, weighting="cosine")
    d, sky = d[0], sky[0]
    np.testing.assert_array_equal(sky, d[:, 2] > 0)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    cos = d @ n[0]
    assert (cos > 0).all()
    assert cos.mean() == pytest.approx(2 / 3, abs=2e-3)       # E[cos] under cos/pi
    assert (cos**2).mean() == pytest.approx(1 / 2, abs=2e-3)  # E[cos^2]


def test_solid_angle_directions_are_uniform_over_the_upper_hemisphere():
    d = sample_directions(np.array([[0.0, 0, 1]]), np.arange(1), 4096, 0, "solid_angle")[0][0]
    assert (d[:, 2] > 0).all() and d[:, 2].mean() == pytest.approx(0.5, abs=2e-3)
    assert np.abs(d[:, :2].mean(axis=0)).max() < 5e-3


def _wall_scene():
    return [shapes.box("wall", (-0.2, -50, 0), (0.0, 50, 4.0)),
            shapes.plane("ground", 10, 20, centre=(5, 0, 0))]


def test_same_seed_same_bake_other_seed_other_noise():
    a = bake_instances(_wall_scene(), method="embree", samples=64, seed=11)
    b = bake_instances(_wall_scene(), method="embree", samples=64, seed=11)
    c = bake_instances(_wall_scene(), method="embree", samples=64, seed=12)
    np.testing.assert_array_equal(a.visibility, b.visibility)
    np.testing.assert_array_equal(a.pages, b.pages)
    # (a wall texel sees exactly half of its stratified samples, whatever the seed)
    pos = world_positions(a)
    ground = (a.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2]) < 1e-6) & (pos[:, 0] < 6)
    assert (a.visibility[ground] != c.visibility[ground]).mean() > 0.5
    assert abs(a.visibility[ground].mean() - c.visibility[ground].mean()) < 0.01


def test_max_distance_gives_ambient_occlusion():
    far = bake_instances(_wall_scene(), method="embree", samples=64)
    near = bake_instances(_wall_scene(), method="embree", samples=64, max_distance=1.0)
    pos = world_positions(far)
    ground = (far.texels.normal[:, 2] > 0.99) & (pos[:, 0] > 2) & (pos[:, 0] < 4) \
        & (np.abs(pos[:, 1]) < 8)
    # beyond reach of 1 m the wall does not occlude; with infinite rays it does
    np.testing.assert_array_equal(near.visibility[ground], 1.0)
    assert far.visibility[ground].max() < 1.0


def test_texels_inside_geometry_are_flagged_and_refilled():
    """The ground under a closed box: every ray hits the box's inside faces.

    The footprint is off the texel grid: a texel centre exactly on a wall's foot
    gives rays that start in the wall's plane, which no flag can sort out.
    """
    result = bake_instances([shapes.box("block", (-2.13, -2.07, 0), (2.11, 1.93, 3)),
                             shapes.plane("ground", 12, 12)], method="embree", samples=32)
    pos = world_positions(result)
    under = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2]) < 1e-6) \
        & (np.abs(pos[:, 0]) < 1.8) & (np.abs(pos[:, 1]) < 1.8)
    assert under.sum() > 30 and result.inside[under].all()
    assert result.report["texels"]["inside_geometry"] == int(result.inside.sum())
    # refilled from the valid ground around the footprint, not left at 0
    assert (result.visibility[under] > 0.3).all()
    outside = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 0]) > 2.5)
    assert not result.inside[outside].any()


def test_hybrid_without_a_near_field_uses_rays_exactly_for_covered_texels():
    """A slab on the ground plane, plain columns: hybrid = Embree under it, = horizon
    search elsewhere."""
    scene = [shapes.box("slab", (-3, -3, 3), (3, 3, 3.3)), shapes.plane("ground", 20, 20)]
    horizon = bake_instances(scene, near_field=0)
    embree = bake_instances(scene, method="embree", samples=64)
    hybrid = bake_instances(scene, method="hybrid", samples=64, near_field=0)
    covered = hybrid.covered
    assert covered.sum() > 100 and (~covered).sum() > 100
    np.testing.assert_array_equal(hybrid.visibility[~covered], horizon.visibility[~covered])
    ok = covered & ~embree.inside
    np.testing.assert_array_equal(hybrid.visibility[ok], embree.visibility[ok])
    paths = hybrid.report["paths"]
    assert paths["horizon"]["texels"] == (~covered).sum()
    assert paths["rays"]["texels"] == covered.sum()
    assert paths["rays"]["reasons"] == {"covered, no near field": covered.sum(),
                                        "inside solid": 0}
    assert paths["rays"]["seconds"] > 0 and paths["horizon"]["seconds"] > 0


def test_hybrid_traces_what_the_search_cannot_answer():
    """The demo at default settings: the near field sees under its eaves, so the
    hybrid traces only the covered texels inside the buffer's solid (the ground in
    the closed building, which the rays flag inside)."""
    scene = shapes.demo_scene()
    horizon = bake(scene, config_from_overrides({}))
    hybrid = bake(scene, config_from_overrides({"method": "hybrid", "samples": 64}))
    paths = hybrid.report["paths"]
    reasons = paths["rays"]["reasons"]
    assert reasons["inside solid"] == paths["horizon"]["covered_in_solid"] > 1000
    assert paths["horizon"]["texels"] == len(hybrid.texels)
    assert paths["rays"]["texels"] == reasons["inside solid"]
    # the other texels are the horizon bake's, texel for texel (only traced ones change)
    changed = hybrid.visibility != horizon.visibility
    assert 0 < changed.sum() <= reasons["inside solid"]
    assert not changed[~hybrid.covered].any()
    # the rays find the ground inside the building inside (dilated over, as Embree does);
    # the rest were under the buffer's conservative solid only (a wall's foot by its eave)
    assert 0 < hybrid.report["texels"]["inside_geometry"] < reasons["inside solid"]


def test_the_report_counts_every_direction_traced_or_known_blocked():
    """Embree reported fewer rays than texels x samples (42.9 M for 251 k x 256 on delft):
    a wall's directions below the horizon are blocked without a ray, now counted apart."""
    result = bake(shapes.demo_scene(), config_from_overrides({"method": "embree",
                                                              "samples": 16}))
    rays = result.report["paths"]["rays"]
    assert rays["rays"] + rays["known_blocked"] == len(result.texels) * 16
    assert rays["known_blocked"] > 0  # the walls see half their hemisphere below the horizon
