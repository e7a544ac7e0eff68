"""Numerically stable at the extremes: each case asserts a result, not just 'no crash'."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import bake_instances, world_positions

from baker import shapes
from baker.pipeline import bake
from baker.config import config_from_overrides
from baker.scene import MeshInstance


def _bake(scene, **settings):
    return bake(scene, config_from_overrides(settings))


def _translation(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


@pytest.fixture(scope="module")
def demo():
    return shapes.demo_scene()


@pytest.mark.parametrize("method", ["horizon", "embree"])
@pytest.mark.parametrize("offset", [1e5, 1e6, 1e7])
def test_large_world_offsets_give_the_same_lightmap(demo, method, offset):
    """Geometry is centred in float64 before anything float32 (xatlas, Embree) sees it."""
    reference = _bake(demo, method=method, samples=32)
    moved = _bake(demo.transformed(_translation(offset, -0.7 * offset, 0.01 * offset)),
                  method=method, samples=32)
    np.testing.assert_array_equal(moved.texels.x, reference.texels.x)
    np.testing.assert_array_equal(moved.visibility, reference.visibility)


def test_delft_at_its_national_grid_coordinates(delft_path):
    """delft.glb placed at its real Dutch RD New position (about 85 km, 447 km)."""
    from baker.scene import load_scene

    scene = load_scene(delft_path)
    reference = _bake(scene)
    placed = _bake(scene.transformed(_translation(84_900.0, 447_200.0, 0.0)))
    np.testing.assert_array_equal(placed.visibility, reference.visibility)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_scale_with_matching_texel_density(demo, scale):
    scaled = demo.transformed(np.diag([scale, scale, scale, 1.0]))
    reference = _bake(demo)
    result = _bake(scaled, texels_per_unit=2.0 / scale)
    np.testing.assert_array_equal(result.texels.x, reference.texels.x)
    np.testing.assert_allclose(result.visibility, reference.visibility, atol=1e-5)
    # rays: the same to float32 rounding but where a texel's sample sits exactly on a
    # wall's foot (its rays start in the wall's plane; see the notes of issue 4)
    rays = _bake(scaled, method="embree", samples=32, texels_per_unit=2.0 / scale)
    rays_ref = _bake(demo, method="embree", samples=32)
    same = np.abs(rays.visibility - rays_ref.visibility) < 1e-6
    assert same.mean() > 0.99  # measured: 99.3% scaled by 1e-3


def test_rotation_about_up(demo):
    """A quarter turn maps the direction set (16 azimuths), the texel layout (the
    unwrap ignores node rotations) and the height buffer's grid (symmetric about
    the scene's centre) onto themselves: the same values to rounding."""
    turn = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    reference = _bake(demo)
    turned = _bake(demo.transformed(turn))
    np.testing.assert_array_equal(turned.texels.x, reference.texels.x)
    np.testing.assert_allclose(turned.texels.position[:, :2] @ turn[:2, :2],
                               reference.texels.position[:, :2], atol=1e-9)
    # (to 1e-6, not 1e-12: the near field's tangents (z - z_p) / t of triangles that
    # touch the texel amplify the rounding of the turned directions)
    np.testing.assert_allclose(turned.visibility, reference.visibility, rtol=0, atol=1e-6)
    # rays: each texel's directions are drawn about its own normal, so a turn draws
    # other directions: equal in distribution, not bit for bit
    rays = _bake(demo, method="embree", samples=64)
    rays_turned = _bake(demo.transformed(turn), method="embree", samples=64)
    d = rays_turned.visibility - rays.visibility
    assert np.abs(d).mean() < 0.01 and abs(d.mean()) < 0.001


def test_single_triangle():
    tri = MeshInstance("tri", "tri", np.array([[0.0, 0, 0], [5, 0, 0], [0, 5, 0]]),
                       np.array([[0, 1, 2]]), np.eye(4))
    result = bake_instances([tri])
    assert len(result.texels) > 20
    np.testing.assert_array_equal(result.visibility, 1.0)


@pytest.mark.parametrize("method", ["horizon", "embree"])
def test_vertical_only_geometry_sees_half_the_sky(method):
    """A lone vertical quad, no ground: both faces see exactly the upper half.

    Rays: exactly (stratified samples split evenly about the horizon).  Horizon:
    the sector rule's error where a sector straddles the wall's plane, 1e-3 at
    64 directions.
    """
    wall = shapes.plane("fence", 10, 4, centre=(0, 0, 2), tilt=np.pi / 2)
    result = bake_instances([wall], method=method, samples=64, directions=64)
    assert np.abs(result.texels.normal[:, 2]).max() < 1e-9
    np.testing.assert_allclose(result.visibility, 0.5, atol=1e-6 if method == "embree" else 1e-3)


@pytest.mark.parametrize("method", ["horizon", "embree"])
def test_downward_faces_see_no_sky(method):
    ceiling = shapes.plane("ceiling", 10, 10, centre=(0, 0, 3), tilt=np.pi)
    result = bake_instances([ceiling], method=method, samples=16)
    assert (result.texels.normal[:, 2] < -0.999).all()
    np.testing.assert_array_equal(result.visibility, 0.0)


def test_tower_of_aspect_1000():
    """1 x 1 x 1000 m on open ground: its walls see half the sky, the ground a sliver less."""
    tower = shapes.box("tower", (-0.5, -0.5, 0), (0.5, 0.5, 1000))
    ground = shapes.plane("ground", 40, 40)
    result = bake_instances([tower, ground], directions=64, cell_size=0.1)
    pos = world_positions(result)
    walls = (np.abs(result.texels.normal[:, 2]) < 1e-9) & (pos[:, 2] > 1) & (pos[:, 2] < 999)
    assert walls.sum() > 10000
    np.testing.assert_allclose(result.visibility[walls], 0.5, atol=2e-3)
    r = np.hypot(pos[:, 0], pos[:, 1])
    ground_texels = (result.texels.normal[:, 2] > 0.99) & (r > 5)
    # the tower blocks the azimuths of its width (1 m face, 1.41 m diagonal, +1 cell of
    # the buffer), up to nearly 90 degrees: between 1 - atan(0.45 / r) / pi and
    # 1 - atan(0.9 / r) / pi of the sky stays visible.  Per texel the sector rule
    # quantises that to whole sectors (1/64 each), which the per-texel rotation of the
    # direction set averages out over many texels.
    v, r = result.visibility[ground_texels], r[ground_texels]
    assert (v >= 1 - np.arctan(0.9 / r) / np.pi - 1 / 64).all()
    # on average a square of side 1 m shows a width of 4 / pi = 1.27 m, plus the cells
    loss = (1 - v) * np.pi / np.arctan(0.5 / r)  # in units of a 1 m wide tower's loss
    assert 4 / np.pi < loss.mean() < 1.6
    assert (0 <= result.visibility).all() and (result.visibility <= 1).all()


def test_grazing_horizon_near_zero():
    """A 5 cm kerb seen from 5-20 m: elevations of 0.15-0.6 degrees, which hide
    1e-4 to 6e-6 of the sky; the hidden part is resolved to 15%."""
    from baker.closed_form import wall_reference

    kerb = shapes.box("kerb", (-0.2, -300, 0), (0.0, 300, 0.05))
    ground = shapes.plane("ground", 20, 20, centre=(12, 0, 0))
    result = bake_instances([kerb, ground], directions=64, cell_size=0.125)
    pos = world_positions(result)
    sel = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2]) < 1e-9) & (pos[:, 0] > 5) \
        & (np.abs(pos[:, 1]) < 8)
    hidden = 1 - wall_reference(pos[sel, 0], 0.05, "cosine")
    assert hidden.min() > 1e-6 and sel.sum() > 1000
    np.testing.assert_allclose(1 - result.visibility[sel], hidden, rtol=0.15)


def test_grazing_horizon_near_ninety_degrees():
    """Floor of a well 2 m wide and 100 m deep: the rim at 89 degrees all round,
    4e-4 of the sky left; resolved to 10% (the rim's cells sit up to half a 5 cm
    cell nearer)."""
    from baker.closed_form import pit_reference

    well = shapes.pit_rim("well", radius=1.0, depth=100.0, outer=6.0)
    result = bake_instances([well], directions=64, cell_size=0.05, texels_per_unit=8)
    pos = world_positions(result)
    r = np.hypot(pos[:, 0], pos[:, 1])
    sel = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2]) < 1e-9) & (r < 0.5)
    exact = pit_reference(r[sel], 1.0, 100.0, "cosine")
    assert exact.max() < 2e-4 and sel.sum() > 10
    np.testing.assert_allclose(result.visibility[sel], exact, rtol=0.1)


@pytest.mark.parametrize("directions", [1, 4, 1024])
def test_direction_count_limits(demo, directions):
    result = _bake(demo, directions=directions)
    assert (0 <= result.visibility).all() and (result.visibility <= 1).all()
    roof = (result.texels.normal[:, 2] > 0.99) & (world_positions(result)[:, 2] > 11.9)
    np.testing.assert_allclose(result.visibility[roof], 1.0, atol=1e-9)
    if directions == 1024:  # converged: close to the 64-direction bake
        np.testing.assert_allclose(result.visibility, _bake(demo, directions=64).visibility,
                                   atol=0.1)


def test_one_cell_height_buffer(demo):
    """A cell bigger than the scene: the buffer is the margin plus a block or two."""
    result = _bake(demo, cell_size=500.0)
    assert result.buffer.shape[0] * result.buffer.shape[1] <= 100
    assert (0 <= result.visibility).all() and (result.visibility <= 1).all()


def test_one_texel_per_chart(demo):
    result = _bake(demo, texels_per_unit=0.02)  # a 60 m ground plane: ~1 texel
    assert 0 < len(result.texels) < 200
    assert (0 <= result.visibility).all() and (result.visibility <= 1).all()


def test_mesh_defects_are_survived_and_counted():
    """Zero-area, duplicate and non-manifold triangles in one mesh."""
    v = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [5, 5, 0], [5, 5, 0],
                  [5, 0, 3]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3],      # a square
                      [0, 2, 3],                 # a duplicate
                      [4, 5, 4], [0, 4, 5],      # zero area
                      [0, 1, 6], [1, 0, 6]])     # a fin sharing edge 0-1 three times
    result = bake_instances([MeshInstance("messy", "messy", v, faces, np.eye(4))])
    assert (0 <= result.visibility).all() and (result.visibility <= 1).all()
    assert result.report["texels"]["degenerate_faces"] >= 2
