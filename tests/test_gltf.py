"""The glTF output keeps the user's scene whole: checked against the input with pygltflib."""

from __future__ import annotations

import collections
import warnings
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from conftest import DATA, validate
from gltf_files import GltfBuilder

from baker.config import config_from_dict
from baker.pipeline import bake_file

ROUND_TRIP = ["TestScene.gltf", *(f"village/{name}.glb" for name in (
    "house1-1", "house-3-0", "house-4-2", "house-5-3", "tree-lime-2-0"))]

_DTYPE = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
          5126: np.float32}
_COLUMNS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def _load(path: Path) -> pygltflib.GLTF2:
    gltf = pygltflib.GLTF2().load(str(path))
    with warnings.catch_warnings():  # "will leave TestScene.bin orphaned": it reads only
        warnings.simplefilter("ignore")
        gltf.convert_buffers(pygltflib.BufferFormat.BINARYBLOB)
    return gltf


def _accessor(gltf: pygltflib.GLTF2, index: int) -> np.ndarray:
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    dtype, columns = np.dtype(_DTYPE[acc.componentType]), _COLUMNS[acc.type]
    stride = view.byteStride or dtype.itemsize * columns
    raw = np.frombuffer(gltf.binary_blob(), np.uint8,
                        count=(acc.count - 1) * stride + dtype.itemsize * columns,
                        offset=(view.byteOffset or 0) + (acc.byteOffset or 0))
    rows = np.lib.stride_tricks.as_strided(raw, (acc.count, dtype.itemsize * columns),
                                           (stride, 1))
    return rows.copy().view(dtype).reshape(acc.count, columns)


def _triangles(gltf: pygltflib.GLTF2, primitives, rename) -> collections.Counter:
    """Every triangle of the primitives as the values of all its corners' attributes
    (renamed by ``rename``; None drops one), turned to start at its smallest corner:
    a multiset that the vertex split, the page split and the order do not change."""
    found = collections.Counter()
    for prim in primitives:
        # a dropped lightmap set also drops the TEXCOORD_0 that only repeats it
        dropped = prim.attributes.TEXCOORD_1 if rename("TEXCOORD_1") is None else None
        attributes = {rename(k): v for k, v in prim.attributes.__dict__.items()
                      if v is not None and rename(k) is not None and v != dropped}
        values = np.concatenate([_accessor(gltf, attributes[k]).astype(np.float64)
                                 for k in sorted(attributes)], axis=1)
        order = _accessor(gltf, prim.indices).ravel() if prim.indices is not None \
            else np.arange(len(values))
        for corners in values[order.reshape(-1, 3)]:
            keys = [c.tobytes() for c in corners]
            first = keys.index(min(keys))
            found[(tuple(sorted(attributes)), *(keys[first:] + keys[:first]))] += 1
    return found


@pytest.fixture(scope="module", params=ROUND_TRIP)
def round_trip(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("round_trip")
    bake_file(DATA / request.param, config_from_dict({"horizon": {"directions": 4},
                                                      "atlas": {"texels_per_unit": 2}}),
              out_dir=out, cache_dir=out / "cache")
    return _load(DATA / request.param), _load(out / f"{Path(request.param).stem}.glb")


def test_nodes_names_transforms_and_hierarchy_are_kept(round_trip):
    source, baked = round_trip
    assert len(baked.nodes) == len(source.nodes)
    for a, b in zip(source.nodes, baked.nodes):
        assert (a.name, a.children, a.matrix, a.translation, a.rotation, a.scale, a.extras,
                a.camera, a.skin) == (b.name, b.children, b.matrix, b.translation, b.rotation,
                                      b.scale, b.extras, b.camera, b.skin)
        if a.mesh is not None:
            assert baked.meshes[b.mesh].name == source.meshes[a.mesh].name
    assert [s.nodes for s in baked.scenes] == [s.nodes for s in source.scenes]
    assert baked.scene == source.scene


def test_meshes_placed_twice_get_a_lightmap_space_each(round_trip):
    source, baked = round_trip
    uses = collections.Counter(n.mesh for n in source.nodes if n.mesh is not None)
    placed = [b.mesh for a, b in zip(source.nodes, baked.nodes) if a.mesh is not None]
    assert len(set(placed)) == len(placed)  # every placement its own mesh
    if max(uses.values()) > 1:  # TestScene places 'Cube' and 'd8 (1)' twice
        assert len(baked.meshes) == len(source.meshes) + sum(n - 1 for n in uses.values())


def test_every_corner_keeps_every_attribute_value(round_trip):
    """POSITION, NORMAL, TANGENT, TEXCOORD_0 and an input TEXCOORD_1 (now TEXCOORD_2)
    of every triangle corner are the input's, bit for bit."""
    source, baked = round_trip

    def shifted_back(name):
        if name == "TEXCOORD_1":
            return None  # the lightmap's
        if name.startswith("TEXCOORD_") and int(name[9:]) >= 2:
            return f"TEXCOORD_{int(name[9:]) - 1}"
        return name

    for a, b in zip(source.nodes, baked.nodes):
        if a.mesh is None:
            continue
        expected = _triangles(source, source.meshes[a.mesh].primitives, lambda k: k)
        assert _triangles(baked, baked.meshes[b.mesh].primitives, shifted_back) == expected
        for prim in baked.meshes[b.mesh].primitives:
            uv = _accessor(baked, prim.attributes.TEXCOORD_1)
            assert uv.min() >= 0 and uv.max() <= 1


def test_materials_textures_and_images_are_kept(round_trip):
    source, baked = round_trip
    assert [m.name for m in baked.materials[:len(source.materials)]] == \
        [m.name for m in source.materials]
    names = {m.name for m in source.materials}
    for material in baked.materials:
        if material.name not in names:  # a plain material for primitives without one
            assert material.name.startswith("lightmap.")
            continue
        original = next(m for m in source.materials if m.name == material.name)
        assert material.occlusionTexture.texCoord == 1
        assert baked.textures[material.occlusionTexture.index].name.startswith("lightmap.")
        for field in ("pbrMetallicRoughness", "normalTexture", "emissiveTexture",
                      "emissiveFactor", "alphaMode", "alphaCutoff", "doubleSided",
                      "extensions"):
            assert getattr(material, field) == getattr(original, field), field
    for i, image in enumerate(source.images):
        assert baked.images[i].name == image.name
        assert baked.images[i].mimeType == image.mimeType
        view = baked.bufferViews[baked.images[i].bufferView]
        original = source.bufferViews[image.bufferView]
        blob_a, blob_b = source.binary_blob(), baked.binary_blob()
        assert blob_b[view.byteOffset:view.byteOffset + view.byteLength] == \
            blob_a[original.byteOffset:original.byteOffset + original.byteLength]
    assert baked.textures[:len(source.textures)] == source.textures
    assert baked.samplers[:len(source.samplers)] == source.samplers


def test_the_output_validates_with_no_issue_the_input_does_not_have(round_trip, tmp_path):
    source, baked = round_trip
    baked.save_binary(str(tmp_path / "baked.glb"))
    report = validate(tmp_path / "baked.glb")["issues"]
    assert report["numErrors"] == report["numWarnings"] == 0, report["messages"]
    # TestScene's own material carries a property glTF does not define: kept, in extras
    # (where it was, the validator warned of it)
    if any(m.name == "ConstantMat" for m in source.materials):
        constant = next(m for m in baked.materials if m.name == "ConstantMat")
        assert "commonConstant" in constant.extras


def _bake(builder: GltfBuilder, tmp_path: Path, suffix=".glb") -> pygltflib.GLTF2:
    path = builder.write(tmp_path / f"scene{suffix}")
    bake_file(path, config_from_dict({"horizon": {"directions": 4},
                                      "atlas": {"texels_per_unit": 4}}),
              out_dir=tmp_path / "out", cache_dir=tmp_path / "cache")
    report = validate(tmp_path / "out" / "scene.glb")["issues"]
    assert report["numErrors"] == report["numWarnings"] == 0, report["messages"]
    return _load(tmp_path / "out" / "scene.glb")


_QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1]], np.float32)


def test_strips_fans_and_mirrored_nodes_are_written_as_the_file_winds_them(tmp_path):
    builder = GltfBuilder()
    builder.mesh("strip", _QUAD[[0, 1, 3, 2]], None, mode=5)
    builder.mesh("fan", _QUAD + [2, 0, 0], None, mode=6)
    builder.mesh("list", _QUAD + [4, 0, 0], [[0, 1, 2], [0, 2, 3]])
    builder.node("mirror", 2, scale=[-1, 1, 1])
    baked = _bake(builder, tmp_path)
    assert [n.name for n in baked.nodes] == ["strip", "fan", "list", "mirror"]
    for node in baked.nodes:
        prim = baked.meshes[node.mesh].primitives[0]
        corners = _accessor(baked, prim.attributes.POSITION)[
            _accessor(baked, prim.indices).reshape(-1, 3)].astype(np.float64)
        normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        # every quad faces +y in its mesh's own frame, as the file wound it
        assert (normal[:, 1] > 0).all(), node.name
        assert prim.mode in (None, 4)


def test_a_line_primitive_is_kept_as_it_was_with_its_material(tmp_path):
    builder = GltfBuilder()
    builder.document["materials"] = [{"name": "ink"}, {"name": "paint"}]
    builder.mesh("quad", _QUAD, [[0, 1, 2], [0, 2, 3]], material=1)
    lines = builder.accessor(np.array([0, 1, 1, 2], np.uint32))
    builder.document["meshes"][0]["primitives"].append(
        {"attributes": {"POSITION": 0}, "indices": lines, "mode": 1, "material": 0})
    baked = _bake(builder, tmp_path, ".gltf")
    surface, line = baked.meshes[0].primitives
    assert (line.mode, line.material) == (1, 0)
    assert baked.materials[0].name == "ink" and baked.materials[0].occlusionTexture is None
    assert _accessor(baked, line.indices).ravel().tolist() == [0, 1, 1, 2]
    assert baked.materials[surface.material].name == "paint"
    assert baked.materials[surface.material].occlusionTexture.texCoord == 1


def test_a_material_occlusion_texture_is_kept_beside_the_lightmap(tmp_path):
    builder = GltfBuilder()
    png = (DATA / "village" / "tree-lime-2-0.glb").read_bytes()  # any bytes: not decoded
    builder.document["images"] = [{"bufferView": builder.view(np.frombuffer(png[:64], np.uint8)),
                                   "mimeType": "image/png"}]
    builder.document["textures"] = [{"source": 0}]
    builder.document["materials"] = [{"name": "stone", "occlusionTexture": {
        "index": 0, "texCoord": 1, "strength": 0.5}}]
    uv = builder.accessor(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32))
    builder.mesh("quad", _QUAD, [[0, 1, 2], [0, 2, 3]], material=0)
    builder.document["meshes"][0]["primitives"][0]["attributes"].update(
        TEXCOORD_0=uv, TEXCOORD_1=uv)
    path = builder.write(tmp_path / "scene.glb")
    result = bake_file(path, config_from_dict({"horizon": {"directions": 4}}),
                       out_dir=tmp_path / "out")
    # its image is no image: the lightmap PNG is the sky's alone, and the report says so
    assert [n.split(" (")[0] for n in result.report["notes"]] == [
        "occlusion texture 0: its image cannot be decoded"]
    baked = _load(tmp_path / "out" / "scene.glb")
    material = baked.materials[0]
    # its own occlusion was on the input's TEXCOORD_1, which is now TEXCOORD_2
    assert material.extras["material_occlusionTexture"] == {"index": 0, "texCoord": 2,
                                                            "strength": 0.5}
    assert material.occlusionTexture.texCoord == 1
    assert baked.meshes[0].primitives[0].attributes.__dict__.get("TEXCOORD_2") is not None
