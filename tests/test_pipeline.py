"""The bake as a function: stages, determinism, memory bound, covered texels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import DATA, bake_instances, world_positions

from baker import shapes
import trimesh

from baker.config import config_from_dict, config_from_overrides
from baker.errors import BakeCancelled, BakerError
from baker.pipeline import bake, bake_file
from baker.scene import load_scene


def test_stages_run_in_order_and_report_progress():
    events = []
    bake(shapes.demo_scene(), progress=events.append)
    starts = [e.stage for e in events if e.kind == "start"]
    assert starts == ["unwrap", "rasterise", "covered", "height buffer", "search", "estimate",
                      "dilate", "seams"]
    ends = [e for e in events if e.kind == "end"]
    assert [e.stage for e in ends] == starts and all(e.seconds >= 0 for e in ends)
    progress = [e for e in events if e.kind == "progress"]
    assert progress and progress[-1].done == progress[-1].total


def test_bake_is_reproducible_and_search_modes_agree():
    scene = shapes.demo_scene()
    a = bake(scene)
    b = bake(scene)
    np.testing.assert_array_equal(a.pages, b.pages)
    brute = bake(scene, config_from_dict({"horizon": {"search": "brute"}}))
    np.testing.assert_array_equal(a.visibility, brute.visibility)


def test_memory_bound_grows_an_automatic_cell_and_is_reported():
    cfg = config_from_dict({"atlas": {"texels_per_unit": 10}, "horizon": {"max_buffer_mb": 1}})
    result = bake(shapes.demo_scene(), cfg)
    info = result.report["paths"]["horizon"]["height_buffer"]
    assert info["capped_by_memory_bound"] and info["cell_size"] > 1 / 10
    assert info["megabytes"] <= 1.0
    assert result.buffer.nbytes <= 2**20


def test_ground_is_darker_near_the_building():
    result = bake(shapes.demo_scene(), config_from_dict({"horizon": {"directions": 32}}))
    pos = world_positions(result)
    ground = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2]) < 1e-6) & ~result.covered
    # along the building's south wall (y = -8), moving away from it
    strip = ground & (np.abs(pos[:, 0]) < 5)
    near = strip & (pos[:, 1] > -10) & (pos[:, 1] < -9)
    far = strip & (pos[:, 1] > -25) & (pos[:, 1] < -24)
    assert result.visibility[near].mean() < result.visibility[far].mean() - 0.1
    roof = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2] - 12) < 1e-6)
    np.testing.assert_allclose(result.visibility[roof], 1.0, atol=1e-9)


def test_texels_under_an_overhang_are_covered():
    """A slab on thin legs: the ground below it is covered, the ground around it is not."""
    slab = shapes.box("slab", (-3, -3, 3), (3, 3, 3.3))
    ground = shapes.plane("ground", 20, 20)
    result = bake_instances([slab, ground])
    pos = world_positions(result)
    on_ground = (result.texels.normal[:, 2] > 0.99) & (np.abs(pos[:, 2]) < 1e-6)
    inside = on_ground & (np.abs(pos[:, 0]) < 2.8) & (np.abs(pos[:, 1]) < 2.8)
    outside = on_ground & ((np.abs(pos[:, 0]) > 3.2) | (np.abs(pos[:, 1]) > 3.2))
    assert result.covered[inside].all() and not result.covered[outside].any()
    # the slab's underside faces down: covered too (by itself)
    underside = result.texels.normal[:, 2] < -0.99
    assert result.covered[underside].all()
    assert result.report["texels"]["covered"] == int(result.covered.sum())


def test_sky_colour_scales_rgb_only():
    cfg = config_from_dict({"sky": {"sky_color": [0.5, 1.0, 2.0]}})
    result = bake(shapes.demo_scene(), cfg)
    t = result.texels
    np.testing.assert_allclose(result.pages[t.page, t.y, t.x, :3],
                               result.visibility[:, None] * [0.5, 1.0, 2.0], rtol=1e-6)
    np.testing.assert_array_equal(result.pages[t.page, t.y, t.x, 3], 1.0)


def test_bakes_over_a_memory_bound_are_refused_before_any_work():
    events = []
    with pytest.raises(BakerError, match=r"height buffer of \d+ x \d+ cells of 0.01 m would "
                                         r"need .* MiB, over horizon.max_buffer_mb = 1; raise"):
        bake(shapes.demo_scene(), config_from_dict(
            {"horizon": {"cell_size": 0.01, "max_buffer_mb": 1}}), progress=events.append)
    with pytest.raises(BakerError, match=r"atlas would need about .* MiB .* over "
                                         r"atlas.max_memory_mb = 100; lower atlas.texels_per_unit"):
        bake(shapes.demo_scene(), config_from_dict(
            {"atlas": {"texels_per_unit": 100, "max_memory_mb": 100}}), progress=events.append)
    assert events == []  # not even the unwrap started


@pytest.mark.parametrize("method,out,stages", [
    ("horizon", False, ["unwrap", "rasterise", "covered", "height buffer", "search",
                        "estimate", "dilate", "seams"]),
    ("embree", False, ["unwrap", "rasterise", "covered", "rays", "dilate", "seams"]),
    ("hybrid", True, ["unwrap", "rasterise", "covered", "height buffer", "search", "rays",
                      "estimate", "dilate", "seams", "export"]),
])
def test_stages_are_declared_up_front_and_counted(tmp_path, method, out, stages):
    events = []
    bake(shapes.demo_scene(), config_from_overrides({"method": method, "samples": 8}),
         out_dir=tmp_path if out else None, progress=events.append)
    starts = [e for e in events if e.kind == "start"]
    assert [e.stage for e in starts] == stages
    assert [(e.index, e.count) for e in starts] == [(k + 1, len(stages))
                                                     for k in range(len(stages))]
    ends = [e for e in events if e.kind == "end"]
    assert [e.stage for e in ends] == stages and all(e.seconds >= 0 for e in ends)
    # the search and the rays report their own progress, ending at their total
    for stage in {"search", "rays"} & set(stages):
        advance = [e for e in events if e.kind == "progress" and e.stage == stage]
        assert advance and advance[-1].done == advance[-1].total > 0


@pytest.mark.parametrize("when", ["rasterise", "search"])
def test_cancel_between_and_inside_stages_writes_nothing(tmp_path, when):
    seen = []

    def progress(event):
        seen.append(event)

    def cancel():
        # between stages: once rasterise has ended; inside one: at the search's first chunk
        return any(e.stage == when and e.kind == ("end" if when == "rasterise" else "progress")
                   for e in seen)

    with pytest.raises(BakeCancelled, match="cancelled at stage"):
        bake(shapes.demo_scene(), out_dir=tmp_path / "out", progress=progress, cancel=cancel)
    started = [e.stage for e in seen if e.kind == "start"]
    assert started == (["unwrap", "rasterise"] if when == "rasterise"
                       else ["unwrap", "rasterise", "covered", "height buffer", "search"])
    assert not (tmp_path / "out").exists()


def test_thread_count_is_a_parameter_and_changes_no_result():
    import numba

    before = numba.get_num_threads()
    one = bake(shapes.demo_scene(), config_from_overrides({"method": "hybrid", "samples": 16}),
               threads=1)
    assert numba.get_num_threads() == before  # restored for the caller
    every = bake(shapes.demo_scene(), config_from_overrides({"method": "hybrid",
                                                             "samples": 16}))
    np.testing.assert_array_equal(one.visibility, every.visibility)


def test_bake_file_applies_the_scene_settings(tmp_path):
    """The library entry reads the file as the config says (the CLI calls it too)."""
    path = tmp_path / "tower.ply"
    shapes_scene = shapes.box("tower", (0, 0, 0), (2, 2, 6))
    trimesh.Trimesh(shapes_scene.vertices, shapes_scene.faces).export(path)
    config = config_from_overrides({"up_axis": "z", "scale": 0.5})
    result = bake_file(path, config)
    direct = bake(load_scene(path, up_axis="z", scale=0.5), config)
    np.testing.assert_array_equal(result.visibility, direct.visibility)
    top = result.texels.position[:, 2] + result.centre[2]
    assert top.max() == pytest.approx(3.0)  # 6 file units of 0.5 m
    # a scene read one way cannot be baked with settings that say another
    with pytest.raises(BakerError, match="the scene was read with"):
        bake(load_scene(path, up_axis="z"), config)


def test_library_entry_is_the_function_whatever_was_imported_first():
    import baker
    import baker.pipeline  # noqa: F401  (once made `baker.bake` the module)

    assert callable(baker.bake) and baker.bake is baker.pipeline.bake


def test_report_has_statistics_of_every_result_channel():
    result = bake(shapes.demo_scene())
    assert list(result.channels) == ["visibility"]
    assert result.report["visibility"]["count"] == len(result.texels)
    assert result.atlas_pages["visibility"].shape == result.pages.shape[:3]


def test_the_readme_library_example_runs_in_a_fresh_interpreter(tmp_path):
    """The README's example, as written, on a real scene: the names it imports are the
    functions (``from baker import bake`` once returned the module baker.bake)."""
    import re
    import subprocess
    import sys

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    code = re.search(r"## Library\n\n```python\n(.*?)```", readme, re.S).group(1)
    code = code.replace('"city.glb"', repr(str(DATA / "TestScene.gltf")))
    code = code.replace('out_dir="out"', f"out_dir={str(tmp_path / 'out')!r}")
    code += "\nassert result.channels['visibility'].size == len(result.texels)\n"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "TestScene.glb").is_file()
    assert "StageEvent" in proc.stdout  # progress=print saw the stages
