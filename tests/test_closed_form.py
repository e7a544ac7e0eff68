"""Closed-form cases of DESIGN.md section 5, baked through the whole pipeline.

Each case bakes a generated mesh (unwrap, rasterise, height buffer, search,
integrate) at 64 directions and compares every selected texel with the exact
value at that texel's own position.  "Infinite" walls are 300-400 m long next
to receivers within 15 m of their middle: the sky they leave out lies below
1.2 degrees of elevation over under 3 degrees of azimuth, a truncation error
below 1e-4, far under the tolerances.

The remaining error is the height buffer's: a cell holds the max height over
its whole area and is seen at the middle of the ray's crossing, so a wall
appears up to half a cell (more for oblique rays) nearer or farther than it
is, by an offset set by where the wall falls in its cell.  The visibility
error this gives grows as the receiver nears the wall, so receivers start 16
cells (2 m) away; it shrinks with the cell size (asserted below).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import bake_instances, world_positions

from baker import shapes

K = 64


def _ground(result, pos):
    return (result.texels.normal[:, 2] > 0.999) & (np.abs(pos[:, 2]) < 1e-6)


def wall_reference(d, h, weighting):
    """Ground point at distance d from an infinite wall of height h."""
    if weighting == "cosine":
        return (1 + 1 / np.sqrt(1 + (h / d) ** 2)) / 2
    return 1 - np.arctan(h / d) / np.pi


def canyon_reference(d1, d2, h, weighting):
    """Ground point between two infinite walls of height h at distances d1 and d2.

    Each wall blocks its half of the sky below atan(h / d); at the centre this
    is the table's 1 / sqrt(1 + a^2) and 1 - (2 / pi) atan(a), a = 2H / W.
    """
    if weighting == "cosine":
        return 0.5 / np.sqrt(1 + (h / d1) ** 2) + 0.5 / np.sqrt(1 + (h / d2) ** 2)
    return 1 - (np.arctan(h / d1) + np.arctan(h / d2)) / np.pi


def pit_reference(r, radius, depth, weighting, samples=4096):
    """Floor point at distance r from the centre of a circular pit.

    The horizon in azimuth phi is the rim at distance rho(phi); the integral
    over phi is done numerically (midpoint rule, 4096 azimuths, error < 1e-9).
    At r = 0 it is the table's R^2 / (R^2 + D^2) and 1 - D / sqrt(R^2 + D^2).
    """
    phi = (np.arange(samples) + 0.5) * 2 * np.pi / samples
    r = np.asarray(r, float)[:, None]
    rho = -r * np.cos(phi) + np.sqrt(radius**2 - (r * np.sin(phi)) ** 2)
    if weighting == "cosine":
        return (rho**2 / (rho**2 + depth**2)).mean(axis=1)
    return (1 - depth / np.sqrt(rho**2 + depth**2)).mean(axis=1)


def test_pit_reference_matches_table_at_centre():
    assert pit_reference([0.0], 5, 3, "cosine")[0] == pytest.approx(25 / 34, abs=1e-12)
    assert pit_reference([0.0], 5, 3, "solid_angle")[0] == pytest.approx(
        1 - 3 / np.sqrt(34), abs=1e-12)


def test_canyon_reference_matches_table_at_centre():
    a = 2 * 6 / 10
    assert canyon_reference(5, 5, 6, "cosine") == pytest.approx(1 / np.sqrt(1 + a * a))
    assert canyon_reference(5, 5, 6, "solid_angle") == pytest.approx(1 - 2 / np.pi * np.arctan(a))


WEIGHTINGS = ["cosine", "solid_angle"]


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_open_plane_is_fully_visible(weighting):
    result = bake_instances([shapes.plane("open", 20, 20)], directions=K, weighting=weighting)
    np.testing.assert_allclose(result.visibility, 1.0, atol=1e-12)
    assert not result.covered.any()


@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("tilt", [0.3, 1.0])
def test_tilted_plane(weighting, tilt):
    result = bake_instances([shapes.plane("tilted", 20, 20, tilt=tilt)], directions=K,
                            weighting=weighting)
    exact = (1 + np.cos(tilt)) / 2 if weighting == "cosine" else 1 - tilt / np.pi
    # the plane itself never rises above its tangent plane (slope-scaled receiver
    # offset): only the sector rule's error remains, ~1e-4 at 64 directions
    np.testing.assert_allclose(result.visibility, exact, atol=1e-3)


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_vertical_wall_facing_open_ground(weighting):
    result = bake_instances([shapes.box("block", (-5, -5, 0), (5, 5, 10)),
                             shapes.plane("ground", 60, 60)], directions=K, weighting=weighting)
    pos = world_positions(result)
    wall = (np.abs(result.texels.normal[:, 2]) < 1e-9) & (pos[:, 2] > 0.5) & (pos[:, 2] < 9.5)
    assert wall.sum() > 1000
    np.testing.assert_allclose(result.visibility[wall], 0.5, atol=2e-3)


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_ground_beside_long_wall(weighting):
    h = 4.0
    result = bake_instances([shapes.box("wall", (-0.2, -200, 0), (0.0, 200, h)),
                             shapes.plane("ground", 30, 40, center=(15, 0, 0))],
                            directions=K, weighting=weighting, cell_size=0.125)
    pos = world_positions(result)
    sel = _ground(result, pos) & (pos[:, 0] > 2) & (pos[:, 0] < 28) & (np.abs(pos[:, 1]) < 15)
    assert sel.sum() > 3000
    error = result.visibility[sel] - wall_reference(pos[sel, 0], h, weighting)
    assert np.abs(error).max() < 0.01
    assert abs(error.mean()) < 0.002


def _canyon(weighting, cell):
    height, width = 6.0, 10.0
    result = bake_instances([
        shapes.box("west", (-width / 2 - 0.5, -150, 0), (-width / 2, 150, height)),
        shapes.box("east", (width / 2, -150, 0), (width / 2 + 0.5, 150, height)),
        shapes.plane("street", width, 20)], directions=K, weighting=weighting, cell_size=cell)
    pos = world_positions(result)
    sel = _ground(result, pos) & (np.abs(pos[:, 0]) < width / 2 - 1) & (np.abs(pos[:, 1]) < 8)
    exact = canyon_reference(width / 2 - pos[sel, 0], width / 2 + pos[sel, 0], height, weighting)
    return result.visibility[sel] - exact, pos[sel]


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_street_canyon(weighting):
    error, pos = _canyon(weighting, cell=0.125)
    assert len(error) > 400
    assert np.abs(error).max() < 0.01
    centre = np.abs(pos[:, 0]) < 0.5
    assert centre.any() and np.abs(error[centre]).max() < 0.005


def test_canyon_error_shrinks_with_cell_size():
    coarse = np.abs(_canyon("cosine", cell=0.5)[0]).mean()
    fine = np.abs(_canyon("cosine", cell=0.125)[0]).mean()
    assert fine < coarse / 2.5


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_circular_pit(weighting):
    radius, depth = 5.0, 3.0
    result = bake_instances([shapes.pit_rim("pit", radius, depth, outer=20.0)], directions=K,
                            weighting=weighting, texels_per_unit=4, cell_size=0.125)
    pos = world_positions(result)
    r = np.hypot(pos[:, 0], pos[:, 1])
    sel = _ground(result, pos) & (r < radius - 1)
    assert sel.sum() > 500
    error = result.visibility[sel] - pit_reference(r[sel], radius, depth, weighting)
    assert np.abs(error).max() < 0.01
    centre = r[sel] < 0.5
    assert centre.any() and np.abs(error[centre]).max() < 0.005
