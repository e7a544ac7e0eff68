"""atlas.unwrap: keep bakes into the file's own TEXCOORD_1; a baked GLB bakes again."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DATA, validate
from gltf_files import GltfBuilder
from test_gltf import _accessor, _load
from test_cli import run

from baker.config import config_from_dict
from baker.errors import BakerError
from baker.kept_atlas import kept_atlas
from baker.pipeline import bake_file
from baker.scene import load_scene

_QUADS = np.array([[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1],
                   [2, 0, 0], [3, 0, 0], [3, 0, -1], [2, 0, -1]], np.float32)
_FACES = [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]]


def _two_quads(tmp_path, uv1) -> object:
    builder = GltfBuilder()
    builder.mesh("quads", _QUADS, _FACES)
    builder.document["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = \
        builder.accessor(np.asarray(uv1, np.float32))
    return builder.write(tmp_path / "quads.glb")


_SIDE_BY_SIDE = [[0.05, 0.05], [0.45, 0.05], [0.45, 0.45], [0.05, 0.45],
                 [0.55, 0.05], [0.95, 0.05], [0.95, 0.45], [0.55, 0.45]]


def test_the_files_layout_is_the_atlas_with_its_islands_as_charts(tmp_path):
    scene = load_scene(_two_quads(tmp_path, _SIDE_BY_SIDE))
    atlas = kept_atlas(scene.instances, texels_per_unit=32, max_page_size=512)
    uv = atlas.meshes[0]
    np.testing.assert_array_equal(uv.uv, np.asarray(_SIDE_BY_SIDE, np.float32))
    assert atlas.pages == 1 and atlas.from_file
    # 2 m^2 of surface on 0.32 of the page at 32 texels/m: a side of 32 * sqrt(2 / 0.32)
    assert atlas.width == atlas.height == int(np.ceil(32 * np.sqrt(2 / 0.32)))
    assert len(set(uv.chart[:4])) == 1 and len(set(uv.chart[4:])) == 1
    assert uv.chart[0] != uv.chart[4]


@pytest.mark.parametrize("uv1,message", [
    ([[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]] * 2,
     "mesh 'quads': TEXCOORD_1 overlaps itself at"),
    ([[p[0], p[1] + 0.6] for p in _SIDE_BY_SIDE],
     "mesh 'quads': TEXCOORD_1 (0.45, 1.05) is outside [0, 1]"),
])
def test_a_layout_that_is_none_is_refused_in_one_line(tmp_path, uv1, message):
    path = _two_quads(tmp_path, uv1)
    proc = run("bake", path, "-o", tmp_path / "out", "--set", "unwrap=keep", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and message in proc.stderr, proc.stderr
    assert not (tmp_path / "out").exists()


def test_a_mesh_without_texcoord_1_is_refused():
    with pytest.raises(BakerError, match="mesh 'house_type01' has no TEXCOORD_1 to keep"):
        bake_file(DATA / "village" / "house1-1.glb", config_from_dict(
            {"atlas": {"unwrap": "keep"}}))


def test_a_baked_glb_bakes_again_into_its_own_lightmap_uvs(tmp_path):
    config = {"horizon": {"directions": 4}, "atlas": {"texels_per_unit": 4}}
    bake_file(DATA / "TestScene.gltf", config_from_dict(config), out_dir=tmp_path / "first")
    first = tmp_path / "first" / "TestScene.glb"
    bake_file(first, config_from_dict({**config, "atlas": {"unwrap": "keep"}}),
              out_dir=tmp_path / "kept")
    kept = tmp_path / "kept" / "TestScene.glb"
    a, b = _load(first), _load(kept)
    for mesh_a, mesh_b in zip(a.meshes, b.meshes):
        for pa, pb in zip(mesh_a.primitives, mesh_b.primitives):
            np.testing.assert_array_equal(_accessor(a, pa.attributes.TEXCOORD_1),
                                          _accessor(b, pb.attributes.TEXCOORD_1))
            assert pb.attributes.__dict__.get("TEXCOORD_3") is None  # nothing moved up
    assert len(b.images) == len(a.images)  # the old lightmap replaced, not kept beside
    report = validate(kept)["issues"]
    assert report["numErrors"] == 0


def test_baking_a_baked_glb_again_replaces_its_lightmap(tmp_path):
    """Each bake of the last one's output: the same UV sets and images, not one more each."""
    source = DATA / "TestScene.gltf"
    sizes = []
    for n in range(3):
        bake_file(source, config_from_dict({"horizon": {"directions": 4}}),
                  out_dir=tmp_path / str(n))
        source = tmp_path / str(n) / "TestScene.glb"
        gltf = _load(source)
        sizes.append((len(gltf.images), len(gltf.textures), max(
            int(k[9:]) for m in gltf.meshes for p in m.primitives
            for k, v in p.attributes.__dict__.items() if k.startswith("TEXCOORD_") and v
            is not None)))
    assert sizes[0] == sizes[1] == sizes[2] == (1, 1, 2)
