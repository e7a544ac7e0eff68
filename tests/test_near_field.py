"""The near field: the cells a ray enters within it answered from their triangles."""

from __future__ import annotations

import numpy as np

from baker import shapes
from baker.closed_form import wall_reference
from baker.config import config_from_overrides
from baker.heightbuffer import buffer_grid, build_height_buffer
from baker.horizon import direction_offsets, horizon_profile
from baker.pipeline import bake
from baker.scene import Scene

TURN_30 = np.array([[np.cos(np.pi / 6), -np.sin(np.pi / 6), 0, 0],
                    [np.sin(np.pi / 6), np.cos(np.pi / 6), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _oblique_wall_errors(near_field):
    """Ground 5 cm to 3 m from a long 4 m wall turned 30 degrees off the grid axes."""
    scene = Scene([shapes.box("wall", (-0.2, -200, 0), (0.0, 200, 4.0)),
                   shapes.plane("ground", 30, 40, centre=(15, 0, 0))], name="wall")
    result = bake(scene.transformed(TURN_30),
                  config_from_overrides({"directions": 64, "near_field": near_field}))
    p = (result.texels.position + result.centre) @ TURN_30[:3, :3]  # the wall's own frame
    near = ((result.texels.normal[:, 2] > 0.999) & (np.abs(p[:, 2]) < 1e-6)
            & (p[:, 0] > 0.05) & (p[:, 0] < 3) & (np.abs(p[:, 1]) < 15))
    assert near.sum() > 300
    return result.visibility[near] - wall_reference(p[near, 0], 4.0, "cosine")


def test_ground_beside_an_oblique_wall():
    """0.5 m cells (the default density): columns put the oblique wall up to a cell too
    near, an error of up to 0.2 within 3 m; the shortest near field, four cells,
    cuts it to under 0.06, and the default (80 cells) to under 0.005."""
    columns = _oblique_wall_errors(0.0)
    assert np.abs(columns).max() > 0.18
    four_cells = _oblique_wall_errors(2.0)
    assert np.abs(four_cells).max() < 0.06 and abs(four_cells.mean()) < 0.035
    default = _oblique_wall_errors(None)
    assert np.abs(default).max() < 0.005


def test_a_wall_in_front_blocks_exactly_its_own_tangents():
    """A receiver 0.3 m from a 2 m wall, inside the receiver's own cell: the buffer skips
    that cell, the near field sees the wall at its true distance."""
    wall = np.array([[[0.3, -5, 0.0], [0.3, 5, 0.0], [0.3, 5, 2.0]],
                     [[0.3, -5, 0.0], [0.3, 5, 2.0], [0.3, -5, 2.0]]])
    origin, shape = buffer_grid(np.array([-4.0, -6.0]), np.array([4.0, 6.0]), 1.0, 2)
    point = np.array([[0.0, 0.2, 0.5]])
    up = np.array([[0.0, 0.0, 1.0]])
    phi0 = np.array([1e-3])  # direction 0 looks at the wall, nearly square on
    found = {}
    for near in (0.0, 1.0):
        buffer = build_height_buffer(wall, origin, 1.0, shape, near_field=near)
        found[near] = horizon_profile(buffer, point, up, phi0, 4).elevation[0, 0]
    exact = np.arctan((2.0 - 0.5) / (0.3 / np.cos(1e-3)))
    assert abs(found[1.0] - exact) < 1e-6
    assert found[0.0] < exact - 0.5  # the columns cannot see it


def test_hierarchical_equals_brute_with_the_near_field():
    rng = np.random.default_rng(11)
    boxes = [shapes.box(f"b{k}", (x, y, 0), (x + 0.7, y + 0.4, h))
             for k, (x, y, h) in enumerate(zip(rng.uniform(-9, 9, 40), rng.uniform(-9, 9, 40),
                                               rng.uniform(1, 8, 40)))]
    tri = np.concatenate([b.world_vertices()[b.faces] for b in boxes])
    origin, shape = buffer_grid(np.array([-10.0, -10.0]), np.array([10.0, 10.0]), 0.5, 2)
    buffer = build_height_buffer(tri, origin, 0.5, shape, max_gaps=4, near_field=1.5)
    points = np.column_stack([rng.uniform(-9, 9, (2000, 2)), rng.uniform(0, 3, 2000)])
    normals = np.tile([0.0, 0.0, 1.0], (2000, 1))
    phi0 = direction_offsets(np.arange(2000), 16)
    hier = horizon_profile(buffer, points, normals, phi0, 16, "hierarchical")
    brute = horizon_profile(buffer, points, normals, phi0, 16, "brute")
    for a, b in zip(hier, brute):
        np.testing.assert_array_equal(a, b)


def test_a_near_field_shorter_than_four_cells_is_four_cells():
    """Texels seen from the surface would be shadowed by the columns beside them."""
    scene = Scene([shapes.box("wall", (-0.2, -5, 0), (0.0, 5, 4.0)),
                   shapes.plane("ground", 12, 12, centre=(6, 0, 0))], name="wall")
    result = bake(scene, config_from_overrides({"near_field": 0.01, "cell_size": 0.5}))
    assert result.report["paths"]["horizon"]["height_buffer"]["near_field"] == 2.0
    plain = bake(scene, config_from_overrides({"near_field": 0, "cell_size": 0.5}))
    assert plain.report["paths"]["horizon"]["height_buffer"]["near_field"] == 0.0
