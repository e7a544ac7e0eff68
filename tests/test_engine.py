"""A real engine: three.js's GLTFLoader in headless Chromium renders each baked GLB.

The page (tests/node/render.mjs) loads the GLB, reports any loader or page
error, and renders it three ways from one camera: with the file's materials
under a hemisphere light (``engine.png``, to look at), in white with the
lightmap as ``aoMap`` (``lit.png``: the occlusion itself, linear) and in
white without it (``unlit.png``).  ``lit.png`` is compared pixel by pixel
with :func:`baker.preview.lightmap_view` of the same camera, which reads the
same GLB with Embree rays: the lightmap lands on the texels it was baked for.
Screenshots are kept under ``test-artifacts/engine/`` (``$BAKER_TEST_ARTIFACTS``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA, village_scene

from baker import shapes
from baker.config import config_from_dict
from baker.images import decode_image
from baker.pipeline import bake, bake_file
from baker.preview import framing_camera, lightmap_view, read_lightmapped

RENDER = Path(__file__).parent / "node" / "render.mjs"
ARTIFACTS = Path(os.environ.get("BAKER_TEST_ARTIFACTS",
                                Path(__file__).parents[1] / "test-artifacts")) / "engine"
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")

#: a pixel agrees when three.js and the Embree view differ by less than this: the PNG's
#: 8 bits, interpolated in 8 bits by SwiftShader (measured: median 0.0007, p99 0.003)
PIXEL_TOLERANCE = 3 / 255


def _render(glb: Path, camera, out: Path) -> dict:
    if not (RENDER.parent / "node_modules" / "three").is_dir():
        pytest.fail("three.js is not installed: run tests/setup")
    if not Path(CHROMIUM).is_file():
        pytest.fail(f"{CHROMIUM} is missing: run tests/setup (Debian's chromium)")
    proc = subprocess.run(["node", str(RENDER), str(glb), str(out), json.dumps(camera.to_dict())],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _bake_demo(out: Path) -> Path:
    bake(shapes.demo_scene(), config_from_dict({"horizon": {"directions": 8}}), out_dir=out)
    return out / "demo.glb"


def _bake_village(out: Path) -> Path:
    scene = village_scene()
    bake(scene, config_from_dict({"horizon": {"directions": 8}}), out_dir=out)
    return out / f"{scene.name}.glb"


def _bake_file(name: str, settings: dict):
    def run(out: Path) -> Path:
        bake_file(DATA / name, config_from_dict(settings), out_dir=out)
        return out / f"{Path(name).stem}.glb"
    return run


SCENES = {
    "demo": _bake_demo,
    "village": _bake_village,
    "delft": _bake_file("delft.glb", {"horizon": {"directions": 8},
                                      "atlas": {"texels_per_unit": 0.5}}),
    "TestScene": _bake_file("TestScene.gltf", {"horizon": {"directions": 8},
                                               "atlas": {"texels_per_unit": 8}}),
}


@pytest.mark.parametrize("name", list(SCENES))
def test_three_js_renders_the_lightmap_where_baker_baked_it(tmp_path, name):
    glb = SCENES[name](tmp_path / "out")
    lightmapped = read_lightmapped(glb)
    camera = framing_camera(*lightmapped.bounds, width=640, height=480, elevation=45)
    shots = _render(glb, camera, tmp_path / "shots")
    expected = lightmap_view(lightmapped, camera)
    kept = ARTIFACTS / name
    shutil.rmtree(kept, ignore_errors=True)
    shutil.copytree(tmp_path / "shots", kept)

    assert shots["errors"] == [], shots["errors"]
    assert shots["meshes"] > 0
    assert set(shots["aoChannels"]) == {1}  # GLTFLoader put every lightmap on channel 1
    lit, unlit = (decode_image(Path(shots["files"][k]).read_bytes(), "image/png")
                  for k in ("lit", "unlit"))
    drawn = lit[..., 3] > 0.5
    hit = ~np.isnan(expected)
    # the same silhouette, up to the odd pixel on an edge
    assert (drawn == hit).mean() > 0.995
    both = drawn & hit
    difference = np.abs(lit[..., 0][both] - expected[both])
    assert np.median(difference) < 1 / 255
    # the rest lie on silhouettes and triangle edges, where the rasteriser and the ray
    # take different triangles (delft, its walls a pixel wide: 98.1% agree)
    agree = (difference < PIXEL_TOLERANCE).mean()
    assert agree > 0.97, (agree, np.percentile(difference, [50, 99]))
    # where the bake is dark, the lightmap darkens the render; unlit is white there
    dark = both & (expected < 0.6)
    assert dark.sum() > 0.005 * both.sum()
    np.testing.assert_allclose(unlit[..., 0][both], 1.0, atol=1 / 255)
    assert (lit[..., 0][dark] < unlit[..., 0][dark] - 0.3).mean() > 0.98
