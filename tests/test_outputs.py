"""Output files: EXR and glTF round trips through the real formats, and the validator."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from conftest import DATA, page_file, validate

from baker import shapes
from baker.atomic import atomic_path
from baker.pipeline import bake
from baker.config import config_from_dict
from baker.images import read_exr

@pytest.fixture(scope="module")
def demo_bake(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    result = bake(shapes.demo_scene(), config_from_dict({"output": {"exr_dtype": "float"}}),
                  out_dir=out)
    return result, out


def test_exr_round_trip(demo_bake):
    result, out = demo_bake
    pixels, attributes = read_exr(page_file(out))
    np.testing.assert_array_equal(pixels, result.pages[0])  # float EXR is lossless
    t = result.texels
    np.testing.assert_array_equal(pixels[t.y, t.x, 3], 1.0)
    np.testing.assert_allclose(pixels[t.y, t.x, 0], result.visibility, atol=1e-7)
    assert attributes["directions"] == 32 and attributes["search"] == "hierarchical"
    assert json.loads(attributes["settings"]) == result.config.to_dict()


def test_half_exr_keeps_half_precision(tmp_path):
    result = bake(shapes.demo_scene(), out_dir=tmp_path)
    pixels, _ = read_exr(page_file(tmp_path))
    np.testing.assert_allclose(pixels, result.pages[0], rtol=1e-3, atol=1e-4)


def test_report_lists_stages_and_counts(demo_bake):
    result, out = demo_bake
    report = json.loads((out / "demo.bake.json").read_text())
    assert list(report["seconds"]) == ["unwrap", "rasterise", "covered", "height buffer",
                                       "search", "estimate", "dilate", "seams", "export"]
    assert report["texels"]["baked"] == len(result.texels)
    assert report["texels"]["covered"] == int(result.covered.sum()) > 0
    assert report["files"]["exr"] == [page_file(out).name]
    assert set(report["meshes"]) == {"ground", "L_building"}
    assert 0 < report["visibility"]["mean"] < 1
    assert report["atlas"]["texels_per_unit_achieved"] == pytest.approx(2.0, rel=0.1)


def test_glb_carries_lightmap_uvs_and_occlusion_texture(demo_bake):
    result, out = demo_bake
    gltf = pygltflib.GLTF2().load(str(out / "demo.glb"))
    assert [n.name for n in gltf.nodes] == [i.name for i in result.scene.instances]
    for mesh in gltf.meshes:
        for prim in mesh.primitives:
            assert prim.attributes.TEXCOORD_1 is not None
            material = gltf.materials[prim.material]
            assert material.occlusionTexture.texCoord == 1
            assert material.extras["lightmap_exr"] == page_file(out).name
    image = gltf.images[gltf.textures[0].source]
    assert image.mimeType == "image/png"


def _accessor(gltf, index):
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    data = gltf.binary_blob()[view.byteOffset:view.byteOffset + view.byteLength]
    dtype = np.uint32 if acc.componentType == pygltflib.UNSIGNED_INT else np.float32
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[acc.type]
    return np.frombuffer(data, dtype).reshape(acc.count, width)


def test_texcoord1_addresses_the_texel_baked_for_that_point(demo_bake):
    """Sample the EXR at TEXCOORD_1 of face centroids: the texel there was baked at that point."""
    result, out = demo_bake
    gltf = pygltflib.GLTF2().load(str(out / "demo.glb"))
    pixels, _ = read_exr(page_file(out))
    height, width = pixels.shape[:2]
    t = result.texels
    index = np.full((height, width), -1)
    index[t.y, t.x] = np.arange(len(t))
    to_gltf = result.scene.output_frame
    texel_gltf = (t.position + result.centre) @ to_gltf[:3, :3].T + to_gltf[:3, 3]
    checked = 0
    for node, mesh in zip(gltf.nodes, gltf.meshes):
        matrix = np.eye(4) if node.matrix is None else np.array(node.matrix).reshape(4, 4).T
        for prim in mesh.primitives:
            faces = _accessor(gltf, prim.indices).reshape(-1, 3)
            pos = _accessor(gltf, prim.attributes.POSITION)[faces].mean(axis=1)
            uv = _accessor(gltf, prim.attributes.TEXCOORD_1)[faces].mean(axis=1)
            world = pos @ matrix[:3, :3].T + matrix[:3, 3]
            x = np.floor(uv[:, 0] * width).astype(int)
            y = np.floor(uv[:, 1] * height).astype(int)
            hit = index[y, x]
            assert (hit >= 0).all()
            # the texel's sample point lies within a texel diagonal of the centroid
            texel = 1 / result.config.atlas.texels_per_unit
            assert np.linalg.norm(texel_gltf[hit] - world, axis=1).max() < 1.5 * texel
            np.testing.assert_allclose(pixels[y, x, 0], result.visibility[hit], atol=1e-6)
            checked += len(faces)
    assert checked == sum(len(i.faces) for i in result.scene.instances)


def test_glb_passes_the_khronos_validator(demo_bake):
    _, out = demo_bake
    report = validate(out / "demo.glb")
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"]


def test_multi_page_glb_passes_the_validator(tmp_path):
    scene = shapes.demo_scene()
    result = bake(scene, config_from_dict({"atlas": {"max_page_size": 64}}), out_dir=tmp_path)
    assert result.atlas.pages > 1
    report = validate(tmp_path / "demo.glb")
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"]
    gltf = pygltflib.GLTF2().load(str(tmp_path / "demo.glb"))
    assert len(gltf.materials) == result.atlas.pages == len(list(tmp_path.glob("*.exr")))


@pytest.mark.parametrize("name", ["TestScene.gltf", "delft.glb", *(
    f"village/{house}.glb" for house in ("house1-1", "house-3-0", "house-4-2", "house-5-3",
                                         "tree-lime-2-0"))])
def test_every_real_scene_bakes_to_a_glb_the_validator_passes(tmp_path, name):
    from baker.pipeline import bake_file

    bake_file(DATA / name, config_from_dict({"horizon": {"directions": 4},
                                              "atlas": {"texels_per_unit": 0.5}}),
              out_dir=tmp_path, cache_dir=tmp_path / "cache")
    glb = tmp_path / f"{Path(name).stem}.glb"
    report = validate(glb)
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"]


def test_zero_area_faces_never_name_a_missing_material(tmp_path):
    """xatlas leaves zero-area faces out of every chart (page 2**32 - 1): the house's 7
    such faces gave primitives with material 4294967295, which three.js's GLTFLoader
    throws on, and every later bake called its own unwrap cache entry damaged."""
    from baker.scene import load_scene

    scene = load_scene(DATA / "village" / "house-5-3.glb")
    config = config_from_dict({"horizon": {"directions": 4}})
    first = bake(scene, config, out_dir=tmp_path, cache_dir=tmp_path / "cache")
    assert first.report["texels"]["degenerate_faces"] > 0
    report = validate(tmp_path / "house-5-3.glb")
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"]
    gltf = pygltflib.GLTF2().load(str(tmp_path / "house-5-3.glb"))
    # each of the house's five materials, none missing
    assert {p.material for m in gltf.meshes for p in m.primitives} == set(range(5))
    assert len(gltf.materials) == 5
    again = bake(scene, config, cache_dir=tmp_path / "cache")
    assert again.atlas.cached and again.atlas.cache_problem is None


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "a.exr"
    target.write_bytes(b"old good result")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half written")
            raise RuntimeError("interrupted")
    assert target.read_bytes() == b"old good result"
    assert [p.name for p in tmp_path.iterdir()] == ["a.exr"]


def test_validator_catches_a_broken_file(tmp_path):
    """The validator check is not vacuous: a glb with a dangling accessor fails it."""
    scene = shapes.demo_scene()
    bake(scene, out_dir=tmp_path)
    gltf = pygltflib.GLTF2().load(str(tmp_path / "demo.glb"))
    gltf.meshes[0].primitives[0].attributes.TEXCOORD_1 = 999
    gltf.save_binary(str(tmp_path / "broken.glb"))
    assert validate(tmp_path / "broken.glb")["issues"]["numErrors"] > 0
