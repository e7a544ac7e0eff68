"""``baker tradeoff``: the grid, the Pareto front, the reference cache and the command."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from hypothesis import given, strategies as st
from test_cli import run

from baker.config import BakeConfig, config_from_overrides
from baker.errors import ConfigError
from baker.images import decode_image, written_by_baker
from baker.shapes import demo_scene
from baker.tradeoff import (default_grid, grid_points, pareto_front, reference_config, sweep)


def _dominated(seconds, error, n) -> bool:
    return any(seconds[m] <= seconds[n] and error[m] <= error[n]
               and (seconds[m] < seconds[n] or error[m] < error[n]) for m in range(len(seconds)))


def test_the_pareto_front_of_a_known_set():
    seconds = [1.0, 2.0, 3.0, 2.0, 4.0, 1.0]
    error = [0.5, 0.2, 0.1, 0.3, 0.1, 0.5]
    # (2, 0.3) loses to (2, 0.2); (4, 0.1) to (3, 0.1); the two (1, 0.5) tie and both stay
    assert pareto_front(seconds, error).tolist() == [True, True, True, False, False, True]
    assert not pareto_front([1.0, 2.0], [np.nan, 0.1])[0]


@given(st.lists(st.tuples(st.integers(1, 20), st.integers(1, 20)), min_size=1, max_size=30))
def test_no_front_point_is_dominated_and_every_other_point_is(pairs):
    seconds, error = (np.array(v, float) for v in zip(*pairs))
    front = pareto_front(seconds, error)
    assert front.any()
    for n in range(len(pairs)):
        assert front[n] != _dominated(seconds, error, n)


def test_the_grid_is_every_combination_of_each_series_once():
    base = BakeConfig()
    points = grid_points([{"method": "horizon", "directions": [8, 16], "cell_size": [0.25, 1]},
                          {"method": "horizon", "directions": 16, "cell_size": 0.25},
                          {"method": "embree", "samples": [4, 16], "directions": [8, 32]}],
                         base)
    assert [p.label for p in points] == [
        "method=horizon directions=8 cell_size=0.25", "method=horizon directions=8 cell_size=1",
        "method=horizon directions=16 cell_size=0.25", "method=horizon directions=16 cell_size=1",
        "method=embree samples=4 directions=8", "method=embree samples=16 directions=8"]
    assert points[2].config.horizon.cell_size == 0.25 and points[-1].config.rays.samples == 16
    # the default grid spans 4 to 128 directions and 4 to 1024 rays, half and twice the cell
    default = grid_points(default_grid(base), base)
    directions = {p.config.horizon.directions for p in default
                  if p.config.shading.method == "horizon"}
    samples = {p.config.rays.samples for p in default if p.config.shading.method == "embree"}
    cells = {p.config.horizon.cell_size for p in default}
    assert directions == {4, 8, 16, 24, 32, 48, 64, 128} and samples == {4, 16, 64, 256, 1024}
    assert cells == {None, 0.25, 1.0}


@pytest.mark.parametrize("grid, message", [
    ([], "a grid is a non-empty list of series"),
    ({"directions": [4]}, "a grid is a non-empty list of series"),
    ([["directions"]], "series 1: expected a mapping"),
    ([{"directions": []}], "series 1: directions has no values"),
    ([{"directions": [8]}, {"directoins": [4]}], "series 2: unknown key 'directoins'"),
    ([{"samples": [0]}], "series 1: rays.samples = 0 is invalid"),
    ([{"texels_per_unit": [1, 2]}], "series 1: changes 'atlas' settings"),
    ([{"weighting": "solid_angle"}], "series 1: changes 'sky' settings"),
])
def test_a_bad_grid_is_one_clear_error(grid, message):
    with pytest.raises(ConfigError, match=message):
        grid_points(grid, BakeConfig(), "grid.yaml")


def test_the_reference_shares_the_texels_and_the_sky():
    base = config_from_overrides({"texels_per_unit": 1})
    ref = reference_config(base, {"samples": 512})
    assert (ref.shading.method, ref.rays.samples, ref.atlas) == ("embree", 512, base.atlas)
    with pytest.raises(ConfigError, match="--reference-set: changes 'atlas' settings"):
        reference_config(base, {"texels_per_unit": 2})


def test_the_sweep_measures_every_point_against_a_cached_reference(tmp_path):
    scene = demo_scene()
    base = config_from_overrides({"texels_per_unit": 1})
    points = grid_points([{"method": "horizon", "directions": [4, 32]},
                          {"method": "embree", "samples": [4, 64]}], base)
    reference = reference_config(base, {"samples": 256})
    first = sweep(scene, points, reference, cache_dir=tmp_path)
    assert not first["reference"]["cached"]
    assert [p.name for p in (tmp_path / "reference").iterdir()][0].endswith(".npz")
    second = sweep(scene, points, reference, cache_dir=tmp_path)
    assert second["reference"]["cached"]
    for a, b in zip(first["points"], second["points"]):
        assert a["errors"] == b["errors"]  # the same reference, read back
    rmse = {r["label"]: r["errors"]["overall"]["rmse"] for r in first["points"]}
    assert rmse["method=horizon directions=32"] < 0.7 * rmse["method=horizon directions=4"]
    assert rmse["method=embree samples=64"] < 0.5 * rmse["method=embree samples=4"]
    for row in first["points"]:
        assert row["seconds"] == pytest.approx(sum(row["stage_seconds"].values()))
        assert row["peak_memory_mb"] is None or row["peak_memory_mb"] >= 0
        assert set(row["errors"]) == {"overall", "height_field", "covered", "meshes"}
        assert set(row["errors"]["meshes"]) == {inst.name for inst in scene.instances}
    # another scene content misses the cache
    moved = demo_scene()
    moved.instances[0].vertices[:, 2] += 0.5
    assert not sweep(moved, points[:1], reference, cache_dir=tmp_path)["reference"]["cached"]


def test_baker_tradeoff_writes_the_tables_the_plot_and_the_front(tmp_path):
    grid = tmp_path / "grid.yaml"
    grid.write_text("- {method: horizon, directions: [4, 8, 32]}\n"
                    "- {method: embree, samples: [4, 16, 64]}\n")
    args = ("tradeoff", "-o", tmp_path / "out", "--grid", grid, "--set", "texels_per_unit=1",
            "--reference-set", "samples=256")
    proc = run(*args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "reference baked" in proc.stderr and "[6/6] method=embree samples=64" in proc.stderr
    out = tmp_path / "out"
    summary = json.loads((out / "demo.tradeoff.json").read_text())
    rows = summary["points"]
    assert len(rows) == 6 and summary["reference"]["settings"]["rays"]["samples"] == 256

    with open(out / "demo.tradeoff.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [r["label"] for r in table] == [r["label"] for r in rows]
    for line, row in zip(table, rows):
        assert float(line["all_rmse"]) == pytest.approx(row["errors"]["overall"]["rmse"],
                                                       rel=1e-5)
        assert float(line["seconds"]) == pytest.approx(row["seconds"], rel=1e-5)
        assert int(line["pareto"]) == row["pareto"]
        assert float(line["seconds_dilate"]) > 0
    # no point on the front is dominated, every point off it is
    seconds = [r["seconds"] for r in rows]
    error = [r["errors"]["overall"]["rmse"] for r in rows]
    for n, row in enumerate(rows):
        assert row["pareto"] != _dominated(seconds, error, n)
    # error falls as directions and rays rise
    by = {r["label"]: r["errors"]["overall"]["rmse"] for r in rows}
    assert (by["method=horizon directions=4"] > by["method=horizon directions=8"]
            > by["method=horizon directions=32"])
    assert (by["method=embree samples=4"] > by["method=embree samples=16"]
            > by["method=embree samples=64"])

    markdown = (out / "demo.tradeoff.md").read_text()
    front = [r["label"] for r in rows if r["pareto"]]
    section = markdown.split("## Pareto front")[1].split("## Every point")[0]
    assert all(f"| {label} |" in section for label in front)
    assert sum(line.startswith("| method=") for line in section.splitlines()) == len(front)
    picture = decode_image((out / "demo.tradeoff.png").read_bytes(), "image/png")
    assert picture.shape[0] > 400 and picture.shape[1] > 600
    assert written_by_baker(out / "demo.tradeoff.png")

    again = run(*args, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "reference from the cache" in again.stderr
    assert json.loads((out / "demo.tradeoff.json").read_text())["reference"]["cached"]


@pytest.mark.parametrize("extra, message", [
    (["--grid", "missing.yaml"], "missing.yaml: cannot read grid"),
    (["--grid", "bad.yaml"], "bad.yaml:2:3: series 2: unknown key 'direction'"),
    (["--reference-set", "samples=0"], "--reference-set: rays.samples = 0 is invalid"),
    (["--repeat", "0"], "--repeat 0: expected 1 to 100"),
])
def test_tradeoff_bad_input_is_one_line_and_writes_nothing(tmp_path, extra, message):
    (tmp_path / "bad.yaml").write_text("- {directions: [4]}\n- {direction: [4]}\n")
    proc = run("tradeoff", "-o", tmp_path / "out", *extra, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"baker: error: {proc.stderr.split(': ', 2)[2]}"
                                                .strip()]
    assert message in proc.stderr
    assert not (tmp_path / "out").exists()


def test_tradeoff_never_replaces_a_file_baker_did_not_write(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "demo.tradeoff.csv").write_text("my own table\n")
    grid = tmp_path / "grid.yaml"
    grid.write_text("- {samples: 4, method: embree}\n")
    proc = run("tradeoff", "-o", out, "--grid", grid, "--reference-set", "samples=16",
               "--set", "texels_per_unit=1", cwd=tmp_path)
    assert proc.returncode == 2 and "demo.tradeoff.csv" in proc.stderr
    assert (out / "demo.tradeoff.csv").read_text() == "my own table\n"
