"""Scene loading: formats, nodes, transforms, axes and scale."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import DATA

from baker.errors import SceneError
from baker.scene import load_scene


def test_gltf_nodes_keep_identity_and_world_transforms():
    scene = load_scene(DATA / "TestScene.gltf")
    names = [inst.name for inst in scene.instances]
    assert len(names) == len(set(names)) == 9
    assert names == [inst.name for inst in load_scene(DATA / "TestScene.gltf").instances]
    assert "d8/d8 (1)_1" in names  # primitives of a multi-primitive mesh: node/geometry
    ref = trimesh.load(DATA / "TestScene.gltf", force="scene", process=False)
    for inst, node in zip(scene.instances, ref.graph.nodes_geometry):
        transform, geometry = ref.graph[node]
        assert inst.mesh_name == geometry
        expected = trimesh.transform_points(ref.geometry[geometry].vertices, transform)
        # internal frame is z up: (x, y, z)_gltf -> (x, -z, y)
        np.testing.assert_allclose(inst.world_vertices(),
                                   expected[:, [0, 2, 1]] * [1, -1, 1], atol=1e-9)


def test_normals_only_when_the_file_has_them():
    assert load_scene(DATA / "delft.glb").instances[0].normals is None
    assert all(i.normals is not None for i in load_scene(DATA / "TestScene.gltf").instances)


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_obj_and_ply_with_z_up_and_scale(tmp_path, suffix):
    box = trimesh.creation.box(extents=(1, 2, 3))
    path = tmp_path / f"box{suffix}"
    box.export(path)
    scene = load_scene(path, up_axis="z", scale=10.0)
    lo, hi = scene.bounds()
    np.testing.assert_allclose(hi - lo, [10, 20, 30], atol=1e-6)
    assert scene.name == "box"


@pytest.mark.parametrize("content,match", [
    (None, "no such file"),
    (b"", "cannot read scene"),
    (b"glTF\x02\x00\x00\x00garbage", "cannot read scene"),
])
def test_bad_files_raise_one_line_scene_errors(tmp_path, content, match):
    path = tmp_path / "bad.glb"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(SceneError, match=match) as info:
        load_scene(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_unsupported_format(tmp_path):
    path = tmp_path / "scene.fbx"
    path.write_bytes(b"x")
    with pytest.raises(SceneError, match="unsupported scene format '.fbx'"):
        load_scene(path)
