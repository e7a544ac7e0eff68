"""Scene loading: formats, nodes, transforms, axes and scale."""

from __future__ import annotations

import re

import numpy as np
import pytest
import trimesh
from conftest import DATA
from gltf_files import GltfBuilder

from baker.errors import SceneError
from baker.scene import load_scene


def test_gltf_nodes_keep_identity_and_world_transforms():
    """One instance per node placing a mesh, named as the node, in the file's order;
    world vertices as trimesh places the same primitives."""
    scene = load_scene(DATA / "TestScene.gltf")
    names = [inst.name for inst in scene.instances]
    assert names == ["Cube", "Sphere", "Plane", "Cylinder", "d8 (1)", "Cube.2", "d8"]
    assert [inst.mesh_name for inst in scene.instances] == [
        "Cube", "Sphere", "Plane", "Cylinder", "d8 (1)", "Cube", "d8 (1)"]
    ref = trimesh.load(DATA / "TestScene.gltf", force="scene", process=False)
    expected = np.concatenate([trimesh.transform_points(ref.geometry[geometry].vertices, m)
                               for m, geometry in map(ref.graph.get,
                                                      ref.graph.nodes_geometry)])
    # internal frame is z up: (x, y, z)_gltf -> (x, -z, y)
    expected = expected[:, [0, 2, 1]] * [1, -1, 1]
    found = np.concatenate([inst.world_vertices() for inst in scene.instances])

    def rows(points):
        return points[np.lexsort(np.round(points, 5).T)]
    np.testing.assert_allclose(rows(found), rows(expected), atol=1e-6)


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


QUAD = [[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1]]  # y-up file: the unit square, up


def _quad_file(tmp_path, edit=None, name="quad.glb", faces=((0, 1, 2), (0, 2, 3)), **prim):
    builder = GltfBuilder()
    builder.mesh("quad", QUAD, faces, **prim)
    if edit is not None:
        edit(builder)
    return builder.write(tmp_path / name)


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_sparse_accessors_are_applied(tmp_path, suffix):
    """trimesh ignores glTF sparse accessors: a corner moved 10 m up by one stayed down."""
    def raise_corner(builder):
        builder.document["accessors"][0]["sparse"] = {
            "count": 1,
            "indices": {"bufferView": builder.view(np.array([2], np.uint16)),
                        "componentType": 5123},
            "values": {"bufferView": builder.view(np.array([[1, 10, -1]], np.float32))}}
    scene = load_scene(_quad_file(tmp_path, raise_corner, name=f"quad{suffix}"))
    world = scene.instances[0].world_vertices()
    np.testing.assert_allclose(world, [[0, 0, 0], [1, 0, 0], [1, 1, 10], [0, 1, 0]])


def test_a_triangle_fan_is_read_as_triangles(tmp_path):
    """trimesh drops TRIANGLE_FAN primitives: the file had nothing left to bake."""
    for faces in (None, [0, 1, 2, 3]):  # without indices and with them
        scene = load_scene(_quad_file(tmp_path, faces=faces, mode=6))
        assert scene.instances[0].faces.tolist() == [[0, 1, 2], [0, 2, 3]]
        assert scene.notes == []


def test_lines_skins_and_morph_targets_are_noted(tmp_path):
    def extras(builder):
        builder.mesh("wire", QUAD, None, mode=3)  # LINE_STRIP: no surface
        builder.document["nodes"][0]["skin"] = 0
        builder.document["skins"] = [{"joints": [0]}]
        builder.document["meshes"][0]["primitives"][0]["targets"] = [
            {"POSITION": builder.accessor(np.zeros((4, 3), np.float32))}]
    scene = load_scene(_quad_file(tmp_path, extras))
    assert [inst.name for inst in scene.instances] == ["quad"]
    assert scene.notes == [
        "mesh 'quad' is skinned: baked in its rest pose, without the skeleton's pose",
        "mesh 'quad' has morph targets: baked in its base shape, without their weights",
        "mesh 'wire': 1 primitive(s) of LINE_STRIP left out (no surface to bake)"]


@pytest.mark.parametrize("edit,message", [
    (lambda b: b.node("ghost", 5), "node 'ghost' names mesh 5, but the file has 1 meshes"),
    (lambda b: b.document["meshes"][0]["primitives"][0].update(indices=9),
     "mesh 'quad' names accessor 9, but the file has 2"),
    (lambda b: b.document["meshes"][0]["primitives"][0].update(material=8),
     "mesh 'quad' names material 8, but the file has 0"),
    (lambda b: b.document["nodes"][0].update(skin=3), "node 'quad' names skin 3, but the file "
     "has 0"),
    (lambda b: b.document["nodes"][0].update(children=1),
     "node 'quad' has children 1, not a list"),
    (lambda b: b.document["nodes"][0].update(rotation=[0, 0, 0, 0]),
     "node 'quad' has the rotation (0, 0, 0, 0), no unit quaternion"),
    (lambda b: b.document["meshes"][0].update(primitives=[]), "mesh 'quad' has no primitives"),
    (lambda b: b.document["meshes"][0]["primitives"][0].update(mode=42),
     "mesh 'quad' has a primitive of mode 42, not a glTF one (0 to 6)"),
    # a negative stride read memory before the buffer (a crash, or its bytes baked)
    (lambda b: b.document["bufferViews"][0].update(byteStride=-12),
     "mesh 'quad' cannot be read (buffer view 0 or its accessor has a byte offset, length "
     "or stride that is not a count of bytes)"),
    (lambda b: b.document["bufferViews"][0].update(byteStride=7),
     "mesh 'quad' cannot be read (buffer view 0's byteStride 7 is shorter than its elements "
     "(12 bytes))"),
    (lambda b: b.document["accessors"][0].update(type="VEC7"),
     "mesh 'quad' cannot be read (accessor 0 has componentType 5126 and type 'VEC7', not "
     "glTF's)"),
])
def test_references_to_nothing_are_refused(tmp_path, edit, message):
    with pytest.raises(SceneError, match=re.escape(f"quad.glb: {message}; the file is corrupt")):
        load_scene(_quad_file(tmp_path, edit))


@pytest.mark.parametrize("index", [7, 4_000_000_000])
def test_triangle_indices_past_the_vertices_are_refused(tmp_path, index):
    """They gave a traceback deep in the bake."""
    with pytest.raises(SceneError, match=f"mesh 'quad' has a triangle index {index} outside "
                                         "its 4 vertices; the file is corrupt"):
        load_scene(_quad_file(tmp_path, faces=((0, 1, index), (0, 2, 3))))


def test_a_node_that_flattens_its_mesh_bakes():
    """scale (1, 1, 0) (a decal, a shadow card) made the normals' inverse transpose a
    traceback: the cofactor matrix has no inverse to take."""
    from baker.scene import MeshInstance

    inst = MeshInstance(name="flat", mesh_name="flat", vertices=np.eye(3), faces=np.array(
        [[0, 1, 2]]), to_world=np.diag([1.0, 1.0, 0.0, 1.0]), normals=np.eye(3))
    normals = inst.world_normals()
    np.testing.assert_allclose(normals, [[0, 0, 0], [0, 0, 0], [0, 0, 1]])


def test_a_scene_far_from_the_origin_is_refused(tmp_path):
    from baker.errors import BakerError
    from baker.pipeline import bake

    scene = load_scene(_quad_file(tmp_path, lambda b: b.document["nodes"][0].update(
        translation=[1e20, 0, 0])))
    with pytest.raises(BakerError, match="the scene reaches 1e\\+20 m from the origin"):
        bake(scene)
