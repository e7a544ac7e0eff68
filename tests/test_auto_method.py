"""``shading.method: auto``: the ladders, the pick, and bakes to an error budget."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import village_scene
from test_cli import run

from baker import shapes
from baker.auto_method import Candidate, choose, pick
from baker.compare import compare_bakes
from baker.config import config_from_overrides
from baker.error_estimate import ErrorEstimate
from baker.pipeline import bake
from baker.scene import Scene


def _estimate(rmse, spread=0.001):
    return ErrorEstimate(2000, rmse, rmse - spread, rmse + spread, rmse, rmse, rmse)


def _fake(table):
    """measure() from {label: (rmse, seconds)}."""
    def measure(candidate):
        rmse, seconds = table[candidate.label]
        candidate.estimate, candidate.predicted_seconds = _estimate(rmse), seconds
    return measure


HORIZON = {f"horizon directions={k}": (r, s) for k, r, s in
           [(8, 0.08, 1.0), (16, 0.03, 2.0), (32, 0.015, 4.0), (64, 0.012, 8.0),
            (128, 0.011, 16.0)]}
EMBREE = {f"embree samples={n}": (0.16 / np.sqrt(n), 0.5 * n / 16) for n in
          (16, 32, 64, 128, 256, 512, 1024)}


def test_each_ladder_stops_at_its_first_setting_that_meets_the_target():
    chosen, reason, measured = choose(_fake({**HORIZON, **EMBREE}), 0.02)
    # horizon reaches 0.015 at 32 directions (4 s); rays reach 0.0141 at 128 (4 s: not
    # cheaper), so the ray ladder stops there too
    assert [c.label for c in measured] == [
        "horizon directions=8", "horizon directions=16", "horizon directions=32",
        "embree samples=16", "embree samples=32", "embree samples=64", "embree samples=128"]
    assert chosen.label == "horizon directions=32" and "meets the target 0.02" in reason


def test_a_ladder_stops_where_it_costs_more_than_the_best_so_far():
    slow_rays = {label: (rmse, 10 * seconds) for label, (rmse, seconds) in EMBREE.items()}
    chosen, _, measured = choose(_fake({**HORIZON, **slow_rays}), 0.02)
    # 16 rays are predicted 5 s, over the horizon's 4 s: no more rays are weighed
    assert measured[-1].label == "embree samples=16" and chosen.label == "horizon directions=32"


def test_the_cheapest_setting_meeting_the_target_wins_and_none_meeting_is_said():
    fast_rays = {label: (rmse, seconds / 10) for label, (rmse, seconds) in EMBREE.items()}
    chosen, _, _ = choose(_fake({**HORIZON, **fast_rays}), 0.02)
    assert chosen.label == "embree samples=128"
    chosen, reason, measured = choose(_fake({**HORIZON, **EMBREE}), 0.001)
    assert len(measured) == 12 and chosen.label == "embree samples=1024"
    assert reason.startswith("no candidate's estimated RMSE meets the target 0.001")
    # the interval's upper end decides: a mean below the target is not enough
    wide = Candidate("horizon", {"directions": 8}, _estimate(0.019, 0.005), 1.0)
    narrow = Candidate("embree", {"samples": 64}, _estimate(0.019, 0.0005), 3.0)
    assert pick([wide, narrow], 0.02)[0] is narrow


def _terrain() -> Scene:
    y, x = np.mgrid[0:41, 0:41] * 0.5
    heights = 1.5 * np.sin(x / 3.0) * np.cos(y / 4.0)
    return Scene([shapes.heightfield("terrain", heights, 0.5)], name="terrain")


@pytest.mark.parametrize("scene, target", [(_terrain, 0.01), (village_scene, 0.03)])
def test_auto_meets_its_target_against_a_full_ray_reference(scene, target):
    scene = scene()
    result = bake(scene, config_from_overrides({"method": "auto", "target_rmse": target}))
    choice = result.report["auto"]
    assert result.config.shading.method == choice["method"] != "auto"
    assert result.report["settings"]["shading"]["method"] == choice["method"]
    weighed = choice["candidates"]
    assert weighed[0]["settings"] == {"directions": 8}
    chosen = next(c for c in weighed if c["method"] == choice["method"]
                  and c["settings"] == choice["settings"])
    assert chosen["estimate"]["rmse_high"] <= target
    assert chosen["predicted_seconds"] == min(
        c["predicted_seconds"] for c in weighed if c["estimate"]["rmse_high"] <= target)
    reference = bake(scene, config_from_overrides({"method": "embree", "samples": 1024,
                                                   "seed": 7}))
    rmse = compare_bakes(reference, result)["errors"]["overall"]["rmse"]
    assert rmse <= 1.25 * target, (choice["chosen"], rmse)


def test_baker_bake_says_what_auto_chose(tmp_path):
    proc = run("bake", "-o", tmp_path / "out", "--set", "method=auto", "--set",
               "target_rmse=0.05", "--set", "texels_per_unit=1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "[5/" in proc.stderr and "choose" in proc.stderr
    report = json.loads((tmp_path / "out" / "demo.bake.json").read_text())
    assert f"method auto chose {report['auto']['chosen']}: the cheapest" in proc.stdout
    assert report["method"] in ("horizon", "embree")
    assert "went unused" not in proc.stderr


def test_settings_auto_chooses_itself_are_said_to_go_unused(tmp_path):
    proc = run("bake", "-o", tmp_path / "out", "--set", "method=auto", "--set",
               "directions=8", "--set", "samples=99", "--set", "texels_per_unit=1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert ("baker: note: method auto chooses horizon.directions and rays.samples itself; "
            "horizon.directions 8 and rays.samples 99 went unused") in proc.stderr


def test_auto_refuses_ambient_occlusion_before_any_work():
    from baker.errors import BakerError

    with pytest.raises(BakerError, match="rays.max_distance .ambient occlusion. needs method"):
        bake(shapes.demo_scene(), config_from_overrides({"method": "auto",
                                                          "max_distance": 5.0}))
