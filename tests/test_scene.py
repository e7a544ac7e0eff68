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


def test_a_mirrored_node_keeps_its_faces_outward(tmp_path):
    """A node with scale (-1, 1, 1) turns its triangles clockwise (glTF 2.0): without
    normals in the file, a ground plane mirrored so once baked black, every texel
    'covered'.  Its faces are wound back, and it bakes as the unmirrored plane."""
    from baker.config import config_from_overrides
    from baker.pipeline import bake

    ground = trimesh.Trimesh([[-5, 0, -5], [5, 0, -5], [5, 0, 5], [-5, 0, 5]],
                             [[0, 2, 1], [0, 3, 2]], process=False)  # faces up (+y)
    baked = {}
    for name, mirror in (("plain", 1.0), ("mirrored", -1.0)):
        scene = trimesh.Scene()
        scene.add_geometry(ground, node_name="ground", geom_name="ground",
                           transform=np.diag([mirror, 1, 1, 1]))
        path = tmp_path / f"{name}.glb"
        scene.export(path)
        loaded = load_scene(path)
        assert loaded.instances[0].normals is None
        corners = loaded.instances[0].world_vertices()[loaded.instances[0].faces]
        up = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])[:, 2]
        assert (up > 0).all()  # face normals point up in the internal frame (z up)
        baked[name] = bake(loaded, config_from_overrides({"directions": 8}),
                           out_dir=tmp_path / name)
        # the output GLB keeps the file's winding: read back, its faces point up again
        again = load_scene(tmp_path / name / f"{name}.glb").instances[0]
        corners = again.world_vertices()[again.faces]
        assert (np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])[:, 2]
                > 0).all()
    assert not baked["mirrored"].covered.any()
    np.testing.assert_allclose(np.sort(baked["mirrored"].visibility),
                               np.sort(baked["plain"].visibility), atol=1e-9)
    assert baked["mirrored"].visibility.min() > 0.99
