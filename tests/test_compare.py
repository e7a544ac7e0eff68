"""Comparisons: hybrid against rays on the village, and the ``baker compare`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import DATA, page_file, village_scene
from test_cli import run

from baker import shapes
from baker.pipeline import bake
from baker.compare import compare_bakes, format_table
from baker.config import config_from_overrides
from baker.images import read_exr
from baker.scene import Scene


@pytest.fixture(scope="module")
def village() -> Scene:
    return village_scene()


def _bake(scene, **settings):
    return bake(scene, config_from_overrides(settings))


def test_the_near_field_and_the_hybrid_fix_the_covered_texels_of_the_village(village):
    reference = _bake(village, method="embree", samples=512, seed=99)
    columns = _bake(village, directions=32, max_gaps=0, near_field=0)  # the seed paper's
    horizon = _bake(village, directions=32)  # layers and the near field
    embree = _bake(village, method="embree", samples=256)
    hybrid = _bake(village, method="hybrid", directions=32, samples=256)
    plain_hybrid = _bake(village, method="hybrid", directions=32, samples=256, near_field=0)
    covered = hybrid.covered
    assert 0.2 < covered.mean() < 0.8  # eaves, the tree's canopy, under the houses

    err = {name: compare_bakes(reference, r)["errors"]
           for name, r in (("columns", columns), ("horizon", horizon), ("hybrid", hybrid),
                           ("plain hybrid", plain_hybrid))}
    assert err["columns"]["covered"]["mean_abs"] > 0.05  # solid columns are blind under eaves
    for name in ("horizon", "hybrid", "plain hybrid"):
        assert err[name]["covered"]["mean_abs"] < 0.1 * err["columns"]["covered"]["mean_abs"]
    # the hybrid traces only the covered texels inside the buffer's solid (under the
    # houses); every other texel is the horizon bake's
    reasons = hybrid.report["paths"]["rays"]["reasons"]
    assert hybrid.report["paths"]["rays"]["texels"] == reasons["inside solid"] > 0
    changed = hybrid.visibility != horizon.visibility
    assert changed.sum() <= reasons["inside solid"] and not changed[~covered].any()

    # without a near field the hybrid traces every covered texel: the Embree bake's
    # rays of those texels...
    layered_columns = _bake(village, directions=32, near_field=0)
    np.testing.assert_array_equal(plain_hybrid.visibility[~covered],
                                  layered_columns.visibility[~covered])
    embree_rays = embree.report["paths"]["rays"]["rays"]
    hybrid_rays = plain_hybrid.report["paths"]["rays"]["rays"]
    assert hybrid_rays < embree_rays
    assert plain_hybrid.report["paths"]["rays"]["texels"] == covered.sum()
    # ...so its ray time is about the covered fraction of the Embree bake's (loose bound:
    # timings on a shared machine are noisy; benchmarks/ measures them properly)
    fraction = hybrid_rays / embree_rays
    assert (plain_hybrid.report["seconds"]["rays"]
            < 2.0 * fraction * embree.report["seconds"]["rays"] + 0.5)


def test_comparison_report_and_table():
    scene = shapes.demo_scene()
    a = _bake(scene, directions=8)
    b = _bake(scene, directions=64)
    summary = compare_bakes(a, b, ("k8", "k64"))
    overall = summary["errors"]["overall"]
    assert overall["texels"] == len(a.texels)
    diff = b.visibility - a.visibility
    assert overall["rmse"] == pytest.approx(np.sqrt((diff**2).mean()))
    assert overall["max_abs"] == pytest.approx(np.abs(diff).max())
    assert set(summary["errors"]["meshes"]) == {"ground", "L_building"}
    table = format_table(summary)
    assert "k64 - k8" in table and "height field" in table and "mesh L_building" in table


def test_compare_command_on_the_demo(tmp_path):
    out = tmp_path / "cmp"
    proc = run("compare", "-o", out, "--set", "samples=64", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "embree - horizon" in proc.stdout and "covered" in proc.stdout
    summary = json.loads((out / "demo.compare.json").read_text())
    assert summary["methods"] == ["horizon", "embree"]
    assert summary["errors"]["height_field"]["texels"] > 10000
    assert summary["errors"]["height_field"]["mean_abs"] < 0.05
    pixels, attrs = read_exr(page_file(out, kind="diff"))
    a = json.loads((out / "horizon" / "demo.bake.json").read_text())
    assert (pixels[..., 3] > 0).sum() == summary["errors"]["overall"]["texels"]
    assert a["method"] == "horizon" and page_file(out / "embree").is_file()
    assert page_file(out, kind="diff", suffix="png").read_bytes()[:4] == b"\x89PNG"


def test_against_set_alone_keeps_the_second_bake_on_rays(tmp_path):
    """--against-set samples=16 baked the second bake with the horizon search."""
    proc = run("compare", "-o", tmp_path / "out", "--against-set", "samples=16", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "out" / "demo.compare.json").read_text())
    assert summary["methods"] == ["horizon", "embree"]
    report = json.loads((tmp_path / "out" / "embree" / "demo.bake.json").read_text())
    assert report["settings"]["rays"]["samples"] == 16


def test_compare_two_configs_and_refuse_different_texels(tmp_path):
    proc = run("compare", DATA / "delft.glb", "-o", tmp_path / "k", "--set", "directions=4",
               "--against-set", "method=horizon", "--against-set", "directions=32",
               cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "k" / "delft.compare.json").read_text())
    assert summary["labels"] == ["a", "b"] and summary["errors"]["overall"]["texels"] > 400000
    proc = run("compare", "-o", tmp_path / "bad", "--against-set", "texels_per_unit=3",
               cwd=tmp_path)
    assert proc.returncode == 2
    assert "differ in 'atlas' settings" in proc.stderr and len(proc.stderr.splitlines()) == 1
    assert not (tmp_path / "bad").exists()
    # a bad value is named by the option it came from
    proc = run("compare", "-o", tmp_path / "bad", "--against-set", "near_field=-1",
               cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.startswith("baker: error: --against-set:")


def test_horizon_and_embree_agree_on_a_height_field():
    """Smooth terrain (no overhangs): the two methods agree texel by texel.

    Tolerance per texel: 0.015 for the height buffer (0.25 m cells: in hollows
    a cell's max, at its far corner, stands above the ground under the ray;
    measured worst 0.012) plus 4 binomial standard errors of the 1024-sample
    Embree estimate; over all texels the mean |difference| stays under 0.003.
    """
    from conftest import bake_instances

    y, x = np.mgrid[0:41, 0:41] * 1.0
    z = (3 * np.exp(-((x - 12) ** 2 + (y - 20) ** 2) / 20)
         + 5 * np.exp(-((x - 28) ** 2 + (y - 14) ** 2) / 30) + 0.8 * np.sin(x / 3) * np.cos(y / 4))
    terrain = [shapes.heightfield("terrain", z, 1.0)]
    horizon = bake_instances(terrain, directions=128, cell_size=0.25)
    rays = bake_instances(terrain, method="embree", samples=1024)
    assert not horizon.covered.any() and len(horizon.texels) > 5000
    d = horizon.visibility - rays.visibility
    se = np.sqrt(rays.visibility * (1 - rays.visibility) / 1024)
    assert (np.abs(d) <= 0.015 + 4 * se).all()
    assert np.percentile(np.abs(d), 99) < 0.01
    assert np.abs(d).mean() < 0.003 and abs(d.mean()) < 0.002
