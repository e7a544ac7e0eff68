"""Seam stitching: the step across the sphere's chart seams, before and after."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DATA

from baker import shapes
from baker.config import config_from_dict
from baker.pipeline import bake
from baker.scene import load_scene
from baker.seams import seam_samples, seam_step, stitch


@pytest.fixture(scope="module")
def sphere_bakes():
    scene = load_scene(DATA / "TestScene.gltf")
    bakes = {stitched: bake(scene, config_from_dict({
        "horizon": {"directions": 16}, "atlas": {"texels_per_unit": 8},
        "output": {"stitch_seams": stitched}})) for stitched in (False, True)}
    sphere = next(i for i, inst in enumerate(scene.instances) if inst.name == "Sphere")
    atlas = bakes[True].atlas
    samples = seam_samples([scene.instances[sphere]], [atlas.meshes[sphere]], atlas.width,
                           atlas.height)
    return bakes, samples


def test_the_step_across_the_sphere_seams_falls_twentyfold(sphere_bakes):
    """Measured: mean step 0.0171 as baked, 0.0009 stitched (TestScene, 8 texels/m)."""
    bakes, samples = sphere_bakes
    assert samples.edges > 50  # the sphere's UV cut, a meridian, and its poles
    before = seam_step(bakes[False].page_visibility.reshape(-1), samples)
    after = seam_step(bakes[True].page_visibility.reshape(-1), samples)
    assert before > 0.01
    assert after < before / 10
    report = bakes[True].report["seams"]
    assert report["step_before"] > 10 * report["step_after"]


def test_stitching_moves_only_texels_a_seam_touches(sphere_bakes):
    bakes, _ = sphere_bakes
    scene, atlas = bakes[True].scene, bakes[True].atlas
    every = seam_samples(scene.instances, atlas.meshes, atlas.width, atlas.height)
    touched = np.zeros(bakes[True].page_visibility.size, bool)
    touched[np.concatenate([every.texels_a, every.texels_b]).ravel()] = True
    plain, stitched = (bakes[k].page_visibility.reshape(-1) for k in (False, True))
    np.testing.assert_array_equal(plain[~touched], stitched[~touched])
    assert not np.array_equal(plain[touched], stitched[touched])
    # the bake's own per-texel answer is not a picture: it stays as baked
    np.testing.assert_array_equal(bakes[True].visibility, bakes[False].visibility)


def test_creases_keep_their_step():
    """The demo's walls meet the ground and each other at right angles: no seam is smooth,
    so nothing is stitched."""
    result = bake(shapes.demo_scene(), config_from_dict({"horizon": {"directions": 4}}))
    assert result.report["seams"]["edges"] == 0


def test_stitch_closes_a_two_texel_seam_exactly_enough():
    """Two texels read by one sample each: they meet near their mean, and a third
    texel no sample reads keeps its value."""
    from baker.seams import HOLD_WEIGHT, SeamSamples

    samples = SeamSamples(texels_a=np.array([[0, 0, 0, 0]]), texels_b=np.array([[1, 1, 1, 1]]),
                          weights_a=np.array([[1.0, 0, 0, 0]]),
                          weights_b=np.array([[1.0, 0, 0, 0]]), edges=1)
    touched, out = stitch([np.array([0.2, 0.8, 0.5])], samples)
    # minimising (a - b)^2 + w ((a - 0.2)^2 + (b - 0.8)^2): a and b end 0.6 w / (2 + w) apart
    gap = 0.6 * HOLD_WEIGHT / (2 + HOLD_WEIGHT)
    assert touched.tolist() == [0, 1]
    np.testing.assert_allclose(out[:, 0], [0.5 - gap / 2, 0.5 + gap / 2], atol=1e-9)


@pytest.mark.parametrize("name", ["village/house-4-2.glb", "TestScene.gltf"])
def test_stitched_values_stay_within_what_was_baked(name):
    """The least-squares solve overshot where a seam's sides differ much: unclipped,
    house-4-2 had a baked texel at -0.156 and TestScene one at -0.037."""
    result = bake(load_scene(DATA / name))
    baked = result.pages[..., 3] > 0
    assert result.page_visibility[baked].min() >= 0.0
    assert result.page_visibility[baked].max() <= 1.0
    assert result.pages[..., :3][baked].min() >= 0.0
