"""Closed-form cases of DESIGN.md section 5, baked through the whole pipeline.

Each case bakes a generated mesh (unwrap, rasterise, then the horizon search
or Embree rays) and compares every selected texel with the exact value at
that texel's own position.  "Infinite" walls are 300-400 m long next to
receivers within 15 m of their middle: the sky they leave out lies below
1.2 degrees of elevation over under 3 degrees of azimuth, a truncation error
below 1e-4, far under the tolerances.

Horizon search (64 directions): the remaining error is the height buffer's.
A cell holds the max height over its whole area and is seen at the middle of
the ray's crossing, so a wall appears up to half a cell (more for oblique
rays) nearer or farther than it is, by an offset set by where the wall falls
in its cell.  The visibility error this gives grows as the receiver nears the
wall, so receivers start 8-16 cells away; it shrinks with the cell size
(asserted below).

Embree rays: unbiased Monte Carlo.  Each texel must lie within 4 binomial
standard errors sqrt(V (1 - V) / S) of the exact value (stratified sampling
only does better), and the mean over the texels within 4 standard errors of
that mean.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pytest
from conftest import bake_instances, world_positions

from baker import shapes

K = 64
WEIGHTINGS = ["cosine", "solid_angle"]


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


def test_references_match_the_table():
    a = 2 * 6 / 10
    assert canyon_reference(5, 5, 6, "cosine") == pytest.approx(1 / np.sqrt(1 + a * a))
    assert canyon_reference(5, 5, 6, "solid_angle") == pytest.approx(1 - 2 / np.pi * np.arctan(a))
    assert pit_reference([0.0], 5, 3, "cosine")[0] == pytest.approx(25 / 34, abs=1e-12)
    assert pit_reference([0.0], 5, 3, "solid_angle")[0] == pytest.approx(
        1 - 3 / np.sqrt(34), abs=1e-12)


@dataclass
class Case:
    """A generated scene, which texels to check, and their exact values."""

    build: Callable[[], list]
    select: Callable[[object, np.ndarray], np.ndarray]
    exact: Callable[[np.ndarray, str], np.ndarray]
    horizon_max_error: float
    horizon_max_bias: float = 1.0
    settings: dict | None = None
    min_texels: int = 100


def _ground(result, pos):
    return (result.texels.normal[:, 2] > 0.999) & (np.abs(pos[:, 2]) < 1e-6)


def _tilt_exact(s):
    return lambda pos, w: np.full(len(pos), (1 + np.cos(s)) / 2 if w == "cosine" else 1 - s / np.pi)


H_WALL, H_CANYON, W_CANYON, R_PIT, D_PIT = 4.0, 6.0, 10.0, 5.0, 3.0

CASES = {
    "open_plane": Case(
        build=lambda: [shapes.plane("open", 20, 20)],
        select=lambda r, p: np.ones(len(p), bool),
        exact=lambda p, w: np.ones(len(p)), horizon_max_error=1e-12),
    # the plane never rises above its own tangent plane (slope-scaled receiver
    # offset): only the sector rule's error remains, ~1e-4 at 64 directions
    "tilted_plane_0.3": Case(
        build=lambda: [shapes.plane("tilted", 20, 20, tilt=0.3)],
        select=lambda r, p: np.ones(len(p), bool), exact=_tilt_exact(0.3), horizon_max_error=1e-3),
    "tilted_plane_1.0": Case(
        build=lambda: [shapes.plane("tilted", 20, 20, tilt=1.0)],
        select=lambda r, p: np.ones(len(p), bool), exact=_tilt_exact(1.0), horizon_max_error=1e-3),
    "vertical_wall_open_ground": Case(
        build=lambda: [shapes.box("block", (-5, -5, 0), (5, 5, 10)),
                       shapes.plane("ground", 60, 60)],
        select=lambda r, p: (np.abs(r.texels.normal[:, 2]) < 1e-9) & (p[:, 2] > 0.5)
        & (p[:, 2] < 9.5),
        exact=lambda p, w: np.full(len(p), 0.5), horizon_max_error=2e-3, min_texels=1000),
    "long_wall": Case(
        build=lambda: [shapes.box("wall", (-0.2, -200, 0), (0.0, 200, H_WALL)),
                       shapes.plane("ground", 30, 40, center=(15, 0, 0))],
        select=lambda r, p: _ground(r, p) & (p[:, 0] > 2) & (p[:, 0] < 28) & (np.abs(p[:, 1]) < 15),
        exact=lambda p, w: wall_reference(p[:, 0], H_WALL, w),
        horizon_max_error=0.01, horizon_max_bias=0.002, settings={"cell_size": 0.125},
        min_texels=3000),
    "street_canyon": Case(
        build=lambda: [
            shapes.box("west", (-W_CANYON / 2 - 0.5, -150, 0), (-W_CANYON / 2, 150, H_CANYON)),
            shapes.box("east", (W_CANYON / 2, -150, 0), (W_CANYON / 2 + 0.5, 150, H_CANYON)),
            shapes.plane("street", W_CANYON, 20)],
        select=lambda r, p: _ground(r, p) & (np.abs(p[:, 0]) < W_CANYON / 2 - 1)
        & (np.abs(p[:, 1]) < 8),
        exact=lambda p, w: canyon_reference(W_CANYON / 2 - p[:, 0], W_CANYON / 2 + p[:, 0],
                                            H_CANYON, w),
        horizon_max_error=0.01, horizon_max_bias=0.006, settings={"cell_size": 0.125},
        min_texels=400),
    "circular_pit": Case(
        build=lambda: [shapes.pit_rim("pit", R_PIT, D_PIT, outer=20.0)],
        select=lambda r, p: _ground(r, p) & (np.hypot(p[:, 0], p[:, 1]) < R_PIT - 1),
        exact=lambda p, w: pit_reference(np.hypot(p[:, 0], p[:, 1]), R_PIT, D_PIT, w),
        horizon_max_error=0.01, horizon_max_bias=0.006,
        settings={"texels_per_unit": 4, "cell_size": 0.125}, min_texels=500),
}


def _bake_case(case: Case, weighting: str, **settings):
    result = bake_instances(case.build(), weighting=weighting,
                            **{**(case.settings or {}), **settings})
    pos = world_positions(result)
    sel = case.select(result, pos)
    assert sel.sum() >= case.min_texels
    return result.visibility[sel], case.exact(pos[sel], weighting), result, sel


@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("name", list(CASES))
def test_horizon_bake_matches_closed_form(name, weighting):
    case = CASES[name]
    value, exact, result, _ = _bake_case(case, weighting, directions=K)
    error = value - exact
    assert np.abs(error).max() <= case.horizon_max_error
    assert abs(error.mean()) <= case.horizon_max_bias
    if name == "open_plane":
        assert not result.covered.any()


@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("name", list(CASES))
def test_embree_bake_matches_closed_form(name, weighting):
    case, samples = CASES[name], 256
    value, exact, result, sel = _bake_case(case, weighting, method="embree", samples=samples)
    error = value - exact
    se = np.sqrt(exact * (1 - exact) / samples)
    # 1e-4 absorbs the "infinite" walls' truncation (see the module docstring)
    assert (np.abs(error) <= 4 * se + 1e-4).all()
    assert abs(error.mean()) <= 4 * np.sqrt((se**2).mean() / len(se)) + 1e-4
    assert not result.inside[sel].any()


def test_canyon_error_shrinks_with_cell_size():
    case = CASES["street_canyon"]
    coarse = _bake_case(case, "cosine", directions=K, cell_size=0.5)
    fine = _bake_case(case, "cosine", directions=K, cell_size=0.125)
    assert np.abs(fine[0] - fine[1]).mean() < np.abs(coarse[0] - coarse[1]).mean() / 2.5


def test_embree_error_shrinks_at_least_like_one_over_sqrt_samples():
    case = CASES["long_wall"]
    rmse = {}
    for samples in (16, 256):
        value, exact, _, _ = _bake_case(case, "cosine", method="embree", samples=samples)
        rmse[samples] = np.sqrt(((value - exact) ** 2).mean())
    # 1/sqrt(S) would give a factor 4 for 16x the samples; stratification gives more
    assert rmse[256] < rmse[16] / 4
