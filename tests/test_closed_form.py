"""Closed-form cases (baker.closed_form, docs/method.md), baked through the whole pipeline.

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

import numpy as np
import pytest

from baker.closed_form import CASES, K, bake_case, canyon_reference, pit_reference

WEIGHTINGS = ["cosine", "solid_angle"]


def test_references_match_the_table():
    a = 2 * 6 / 10
    assert canyon_reference(5, 5, 6, "cosine") == pytest.approx(1 / np.sqrt(1 + a * a))
    assert canyon_reference(5, 5, 6, "solid_angle") == pytest.approx(1 - 2 / np.pi * np.arctan(a))
    assert pit_reference([0.0], 5, 3, "cosine")[0] == pytest.approx(25 / 34, abs=1e-12)
    assert pit_reference([0.0], 5, 3, "solid_angle")[0] == pytest.approx(
        1 - 3 / np.sqrt(34), abs=1e-12)


@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("name", list(CASES))
def test_horizon_bake_matches_closed_form(name, weighting):
    case = CASES[name]
    value, exact, result, _ = bake_case(case, weighting, directions=K)
    error = value - exact
    assert np.abs(error).max() <= case.horizon_max_error
    assert abs(error.mean()) <= case.horizon_max_bias
    if name == "open_plane":
        assert not result.covered.any()


@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("name", list(CASES))
def test_embree_bake_matches_closed_form(name, weighting):
    case, samples = CASES[name], 256
    value, exact, result, sel = bake_case(case, weighting, method="embree", samples=samples)
    error = value - exact
    se = np.sqrt(exact * (1 - exact) / samples)
    # 1e-4 absorbs the "infinite" walls' truncation (see the module docstring)
    assert (np.abs(error) <= 4 * se + 1e-4).all()
    assert abs(error.mean()) <= 4 * np.sqrt((se**2).mean() / len(se)) + 1e-4
    assert not result.inside[sel].any()


def test_canyon_error_shrinks_with_cell_size():
    """Columns converge with the cell; the near field (the default) is exact at any cell."""
    case = CASES["street_canyon"]
    coarse = bake_case(case, "cosine", directions=K, cell_size=0.5, near_field=0)
    fine = bake_case(case, "cosine", directions=K, cell_size=0.125, near_field=0)
    assert np.abs(fine[0] - fine[1]).mean() < np.abs(coarse[0] - coarse[1]).mean() / 2.5
    exact = bake_case(case, "cosine", directions=K, cell_size=0.5)
    assert np.abs(exact[0] - exact[1]).mean() < np.abs(fine[0] - fine[1]).mean() / 4


def test_embree_error_shrinks_at_least_like_one_over_sqrt_samples():
    case = CASES["long_wall"]
    rmse = {}
    for samples in (16, 256):
        value, exact, _, _ = bake_case(case, "cosine", method="embree", samples=samples)
        rmse[samples] = np.sqrt(((value - exact) ** 2).mean())
    # 1/sqrt(S) would give a factor 4 for 16x the samples; stratification gives more
    assert rmse[256] < rmse[16] / 4
