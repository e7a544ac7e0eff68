"""Where texels see from (baker.rays.surface_points), for rays and the horizon search alike."""

from __future__ import annotations

import numpy as np

from baker.config import config_from_overrides
from baker.pipeline import bake
from baker.rays import surface_points
from baker.scene import MeshInstance, Scene


def test_points_move_along_the_face_normal_to_the_shading_side():
    points = np.zeros((3, 3))
    face = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    # leaning 60 degrees; the face wound the other way; lying in the face's plane
    shading = np.array([[np.sin(1.0), 0.0, np.cos(1.0)], [0.0, 0.0, 1.0], [0.0, 0.6, 0.8]])
    moved = surface_points(points, shading, face, 1e-3)
    np.testing.assert_allclose(moved, [[0, 0, 1e-3], [0, 0, 1e-3], [-1e-3, 0, 0]], atol=1e-18)


def _gable_wall() -> Scene:
    """A 100 m x 50 m vertical wall facing -x whose vertex normals point straight up (a
    gable carrying its roof's normals): they lie in the wall's own plane."""
    corners = np.array([[0.0, -50, 0], [0.0, -50, 50], [0.0, 50, 50], [0.0, 50, 0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    assert np.cross(corners[1] - corners[0], corners[2] - corners[0])[0] < 0  # faces -x
    wall = MeshInstance(name="wall", mesh_name="wall", vertices=corners, faces=faces,
                        normals=np.tile([0.0, 0.0, 1.0], (4, 1)), to_world=np.eye(4))
    return Scene([wall], name="gable")


def test_a_shading_normal_in_its_face_plane_sees_the_open_half():
    """Seen from on the wall's plane, every ray met the wall at once (visibility 0).
    Moved off along the face normal, the wall hides exactly the half of the sky
    behind it from an upward normal (cosine-weighted: 0.5), for rays and for the
    horizon search (its 32 directions split evenly; one that grazes the wall can
    pass its end, 2.5 mm off it: 0.5 to 1e-3)."""
    found = {}
    for method in ("embree", "horizon"):
        result = bake(_gable_wall(), config_from_overrides(
            {"method": method, "samples": 256, "texels_per_unit": 0.5}))
        p = result.texels.position + result.centre
        middle = (np.abs(p[:, 1]) < 30) & (p[:, 2] > 10) & (p[:, 2] < 40)
        assert middle.sum() > 200
        found[method] = result.visibility[middle]
    assert abs(found["embree"].mean() - 0.5) < 0.01
    assert found["embree"].min() > 0.35  # 256 rays: a few standard deviations of 0.031
    np.testing.assert_allclose(found["horizon"], 0.5, atol=1e-3)
