"""The error estimate of every bake: its interval holds the error against a full reference."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DATA

from baker.config import config_from_dict
from baker.error_estimate import estimate_error, sample_texels
from baker.pipeline import bake
from baker.scene import load_scene


def test_the_estimate_is_unbiased_by_the_references_own_noise():
    """A bake exactly right, against noisy rays: the RMSE estimate is about 0, not the
    noise's 0.05 (the mean |d| is an upper estimate and shows the noise)."""
    rng = np.random.default_rng(1)
    truth = rng.uniform(0.2, 0.9, 4000)
    first, second = (truth + rng.normal(0, 0.07, 4000) for _ in range(2))
    found = estimate_error(truth, first, second)
    assert found.rmse < 0.01 and found.rmse_low <= found.rmse <= found.rmse_high
    assert found.mean_abs > 0.03
    off = estimate_error(truth + 0.1, first, second)
    assert abs(off.rmse - 0.1) < 0.01 and off.rmse_low < 0.1 < off.rmse_high


def test_texels_are_sampled_from_every_mesh():
    mesh = np.repeat([0, 1, 2], [10_000, 300, 5])
    chosen = sample_texels(mesh, 1000, seed=3)
    counts = np.bincount(mesh[chosen])
    assert counts[2] == 5 and counts[1] >= 20 and abs(counts[0] - 971) < 5
    assert len(np.unique(chosen)) == len(chosen)


@pytest.fixture(scope="module")
def house():
    scene = load_scene(DATA / "village" / "house1-1.glb")
    settings = {"atlas": {"texels_per_unit": 2}, "horizon": {"directions": 8},
                "estimate": {"texels": 0}}
    baked = bake(scene, config_from_dict(settings))
    # the full reference: every texel by 2 x 512 rays, its own noise taken out as the
    # estimate takes it out
    halves = [bake(scene, config_from_dict({**settings, "shading": {"method": "embree"},
                                            "rays": {"samples": 512, "seed": seed}}))
              for seed in (101, 102)]
    keep = ~(halves[0].inside | halves[1].inside)
    a, b = (h.visibility[keep] for h in halves)
    d = baked.visibility[keep] - (a + b) / 2
    true_rmse = float(np.sqrt(np.mean(d * d - (a - b) ** 2 / 4)))
    return scene, settings, true_rmse


def test_the_interval_holds_the_full_error_in_19_of_20_seeded_runs(house):
    """Measured: 20 of 20, the full RMSE 0.0204 (house1-1, 8 directions, 2 texels/m)."""
    scene, settings, true_rmse = house
    held = 0
    for seed in range(20):
        config = config_from_dict({**settings, "estimate": {
            "texels": 600, "estimate_samples": 256, "estimate_seed": seed}})
        found = bake(scene, config).report["error_estimate"]["overall"]
        held += found["rmse_low"] <= true_rmse <= found["rmse_high"]
    assert held >= 19, (held, true_rmse)


def test_every_horizon_bake_reports_its_estimate_overall_and_per_mesh():
    result = bake(load_scene(DATA / "village" / "house1-1.glb"),
                  config_from_dict({"horizon": {"directions": 4}}))
    estimate = result.report["error_estimate"]
    assert estimate["overall"]["texels"] > 1000
    assert set(estimate["meshes"]) == {"house_type01"}
    assert 0 < estimate["overall"]["rmse"] < 0.3
    assert "estimate" in result.report["seconds"]
    embree = bake(load_scene(DATA / "village" / "house1-1.glb"),
                  config_from_dict({"shading": {"method": "embree"}, "rays": {"samples": 16}}))
    assert embree.report["error_estimate"] == {} and "estimate" not in embree.report["seconds"]
