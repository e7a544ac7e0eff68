"""The real ``baker`` command on the demo and on real scenes, and its refusals."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import DATA, page_file
from gltf_files import GltfBuilder

import baker
from baker.errors import ANOTHER_FOLDER

BAKER = Path(sys.executable).with_name("baker")


def run(*args, cwd=None, cache=None):
    env = dict(os.environ, BAKER_CACHE_DIR=str(cache or Path(cwd or ".") / "cache"))
    return subprocess.run([str(BAKER), *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=env)


def test_demo_bake(tmp_path):
    proc = run("bake", "-o", tmp_path / "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    names = sorted(p.name for p in (tmp_path / "out").iterdir() if not p.name.startswith("."))
    assert names[:2] == ["demo.bake.json", "demo.glb"] and len(names) == 3
    assert re.fullmatch(r"demo\.lightmap\.0\.[0-9a-f]{12}\.exr", names[2])
    for name in names:  # regular files (baker.publish): pipelines copy and commit them
        assert (tmp_path / "out" / name).is_file() and not (tmp_path / "out" / name).is_symlink()
    for stage in ("unwrap", "rasterise", "height buffer", "covered", "search", "dilate", "export"):
        assert stage in proc.stderr
    assert "wrote" in proc.stdout
    # the ground under the closed building is inside it, not under an overhang: no note
    assert "baker: note" not in proc.stderr


def test_a_cache_folder_that_is_a_file_is_a_warning(tmp_path):
    blocker = tmp_path / "cache"
    blocker.write_text("not a folder")
    proc = run("bake", "-o", tmp_path / "out", "--set", "texels_per_unit=1", cwd=tmp_path,
               cache=blocker)
    assert proc.returncode == 0, proc.stderr
    warning = [line for line in proc.stderr.splitlines() if "warning" in line]
    assert len(warning) == 1 and "cannot write the unwrap cache" in warning[0], proc.stderr
    assert page_file(tmp_path / "out").is_file()


def test_delft_bake_with_config_and_overrides(tmp_path):
    config = tmp_path / "job.yaml"
    config.write_text("horizon:\n  directions: 8\nsky:\n  weighting: solid_angle\n")
    out = tmp_path / "out"
    proc = run("bake", DATA / "delft.glb", "-o", out, "--config", config,
               "--set", "exr_dtype=float", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "delft.bake.json").read_text())
    assert report["settings"]["horizon"]["directions"] == 8
    assert report["settings"]["sky"]["weighting"] == "solid_angle"
    assert report["settings"]["output"]["exr_dtype"] == "float"
    assert report["texels"]["baked"] > 400000 and len(report["meshes"]) == 7
    assert (out / "delft.glb").stat().st_size > 100000
    # a second bake of the same scene reuses the cached unwrap
    proc = run("bake", DATA / "delft.glb", "-o", out, "--set", "directions=4", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "delft.bake.json").read_text())["atlas"]["from_cache"] is True


def _bad(tmp_path, content=None, name="job.yaml"):
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    return path


#: a billion laughs: 9 levels of 9 aliases each
_ALIAS_BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + k)}: &{chr(98 + k)} [{', '.join(['*' + chr(97 + k)] * 9)}]\n" for k in range(8))


def _truncated(t):
    path = t / "truncated.glb"
    path.write_bytes((DATA / "delft.glb").read_bytes()[:300_000])
    return path


def _binary(t, name):
    path = t / name
    path.write_bytes(bytes(range(256)) * 8)
    return path


#: bad input -> the one-line message it must give (every case: exit 2, nothing written)
def _requiring(tmp_path, extension, suffix):
    """A one-triangle glTF (or GLB) whose extensionsRequired names ``extension``."""
    import base64
    import json
    import struct

    data = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
    document = {
        "asset": {"version": "2.0"}, "extensionsUsed": [extension],
        "extensionsRequired": [extension], "scenes": [{"nodes": [0]}], "scene": 0,
        "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0, 0, 0], "max": [1, 1, 0]}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "buffers": [{"byteLength": 36}]}
    path = tmp_path / f"needs{suffix}"
    if suffix == ".gltf":
        document["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                         + base64.b64encode(data).decode())
        path.write_text(json.dumps(document))
    else:
        text = json.dumps(document).encode().ljust(4 * -(-len(json.dumps(document)) // 4))
        body = (struct.pack("<II", len(text), 0x4E4F534A) + text
                + struct.pack("<II", len(data), 0x004E4942) + data)
        path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return path


def _quad(tmp_path, faces=((0, 1, 2), (0, 2, 3)), ghost=False):
    """A one-square GLB, with the triangle indices given, and a node naming no mesh."""
    builder = GltfBuilder()
    builder.mesh("quad", [[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1]], faces)
    if ghost:
        builder.node("ghost", 3)
    return builder.write(tmp_path / "quad.glb")


BAD_INPUT = [
    (lambda t: ["bake", _quad(t, faces=((0, 1, 9), (0, 2, 3)))],
     "quad.glb: mesh 'quad' has a triangle index 9 outside its 4 vertices; the file is corrupt"),
    (lambda t: ["bake", _quad(t, ghost=True)],
     "quad.glb: node 'ghost' names mesh 3, but the file has 1 meshes; the file is corrupt"),
    (lambda t: ["bake", _requiring(t, "KHR_draco_mesh_compression", ".glb")],
     "needs.glb: requires the glTF extension KHR_draco_mesh_compression (Draco-compressed "
     "meshes), which baker cannot read"),
    (lambda t: ["bake", _requiring(t, "KHR_mesh_quantization", ".gltf")],
     "requires the glTF extension KHR_mesh_quantization (quantized vertex attributes)"),
    (lambda t: ["bake", _requiring(t, "EXT_meshopt_compression", ".glb")],
     "EXT_meshopt_compression (meshopt-compressed buffers)"),
    (lambda t: ["bake", _requiring(t, "VENDOR_made_up", ".gltf")],
     "VENDOR_made_up (an extension baker does not know)"),
    (lambda t: ["bake", t / "missing.glb"], "missing.glb: no such file"),
    (lambda t: ["bake", t], "is a folder; give a scene file (.glb, .gltf, .obj, .ply)"),
    (lambda t: ["bake", "/dev/null"], "/dev/null: not a regular file (a pipe or device)"),
    (lambda t: ["bake", _bad(t, "", "empty.glb")], "empty.glb: cannot read scene"),
    (lambda t: ["bake", _truncated(t)], "truncated.glb: cannot read scene"),
    (lambda t: ["bake", _bad(t, "glTF garbage", "corrupt.glb")], "corrupt.glb: cannot read scene"),
    # (which of the two depends on whether trimesh finds a text-encoding detector)
    (lambda t: ["bake", _binary(t, "corrupt.obj")],
     re.compile(r"corrupt\.obj: (cannot read scene \(not valid OBJ text|the scene has no "
                r"triangles)")),
    (lambda t: ["bake", _bad(t, "ply\nformat ascii 1.0\nelement vertex 3\n", "cut.ply")],
     re.compile(r"cut\.ply: (cannot read scene|the scene has no triangles)")),
    (lambda t: ["bake", _bad(t, "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "nan.obj")],
     "has non-finite vertex coordinates"),
    (lambda t: ["bake", _bad(t, "v 0 0 0\n", "points.obj")], "the scene has no triangles"),
    (lambda t: ["bake", _bad(t, "x", "scene.fbx")], "unsupported scene format '.fbx'"),
    (lambda t: ["bake", "--config", _bad(t, "horizon:\n  directions: 8\n   search: brute\n")],
     "YAML syntax error at line 3, column 10"),
    (lambda t: ["bake", "--config", _bad(t, "horizon: [1,\n  directions: 8\n")],
     "YAML syntax error at line"),
    (lambda t: ["bake", "--config", t / "nope.yaml"], "nope.yaml: cannot read config"),
    (lambda t: ["bake", "--config", _bad(t, "horizon:\n  directons: 8\n")],
     "unknown key 'horizon.directons' (did you mean 'directions'?)"),
    (lambda t: ["bake", "--config", _bad(t, "horizn:\n  directions: 8\n")],
     "unknown section 'horizn' (did you mean 'horizon'?)"),
    (lambda t: ["bake", "--set", "direction=8"], "unknown key 'direction' (did you mean"),
    (lambda t: ["bake", "--config", _bad(t, "near_feild: 3\n")],
     "unknown section 'near_feild' (did you mean 'horizon.near_field'?)"),
    (lambda t: ["bake", "--set", "near_field="],
     "--set near_field=: no value; give one (--set near_field=null for the default)"),
    (lambda t: ["bake", "--set", "directions=true"], "horizon.directions = true is invalid"),
    (lambda t: ["bake", _bad(t, "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 4\n", "past.obj")],
     "past.obj: cannot read scene (a face names a vertex the file does not have; the file "
     "is corrupt"),
    (lambda t: ["compare", "--against-set", "directons=4"],
     "--against-set: unknown key 'directons' (did you mean 'directions'?)"),
    (lambda t: ["bake", _box_glb(t / f"{'a' * 230}.glb")],
     "the name is too long for its outputs' names (over 224 bytes"),
    # its stem '.' made the store of its results the store of every scene in OUT
    (lambda t: ["bake", _box_glb(t / "..glb")],
     "..glb: outputs named after it would be hidden files ('..glb'); rename the scene file"),
    (lambda t: ["bake", "--config", _bad(t, "horizon:\n  directions: many\n")],
     "horizon.directions = 'many' is invalid; expected an integer >= 1 and <= 1024"),
    (lambda t: ["bake", "--set", "directions=0"], "horizon.directions = 0 is invalid"),
    (lambda t: ["bake", "--set", "scale=-2"], "scene.scale = -2 is invalid; expected a finite number > 0"),
    (lambda t: ["bake", "--set", "sky_color=[1,2]"], "three finite non-negative numbers"),
    (lambda t: ["bake", "--set", "weighting"], "expected KEY=VALUE"),
    (lambda t: ["bake", "--set", "search=fastest"], "one of hierarchical, brute"),
    (lambda t: ["bake", "--set", "cell_size=0.001", "--set", "max_buffer_mb=1"],
     "over horizon.max_buffer_mb = 1"),
    # hostile YAML: each bounded and answered in one line
    (lambda t: ["bake", "--config", _bad(t, _ALIAS_BOMB)],
     "aliases (*name) are not supported in a config"),
    (lambda t: ["bake", "--config", _bad(t, "[" * 20000 + "]" * 20000)],
     "nested too deeply to be a config"),
    (lambda t: ["bake", "--config", _bad(t, "horizon:\n  directions: " + "9" * 5000 + "\n")],
     "a number of thousands of digits; no setting takes one"),
    (lambda t: ["bake", "--config", _binary(t, "job.yaml")], "not UTF-8 text"),
    (lambda t: ["bake", "--config", _bad(t, "x: 1\n" * 300000)], "is too large for a config"),
    (lambda t: ["bake", "--config", _bad(t, "horizon:\n  directions: 8\n  directions: 9\n")],
     "duplicate key 'directions'"),
    (lambda t: ["bake", "--config", _bad(t, "horizon: {directions: 8}\nhorizon: {}\n")],
     "duplicate key 'horizon'"),
    (lambda t: ["bake", "--set", "sky_color=[.inf, 1, 1]"],
     "three finite non-negative numbers"),
    (lambda t: ["bake", "--set", "scale=.inf"], "scene.scale = inf is invalid"),
    (lambda t: ["bake", "--set", "cell_size=.inf"], "horizon.cell_size = inf is invalid"),
    (lambda t: ["bake", "--set", "max_buffer_mb=.inf"], "horizon.max_buffer_mb = inf is invalid"),
]


@pytest.mark.parametrize("make_args,message", BAD_INPUT)
def test_bad_input_is_one_line_nonzero_and_writes_nothing(tmp_path, make_args, message):
    out = tmp_path / "out"
    args = make_args(tmp_path)
    inputs = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    proc = run(*args, "-o", out, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("baker: error: "), proc.stderr
    assert (message.search(lines[0]) if isinstance(message, re.Pattern) else message in lines[0])
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    assert {p: p.read_bytes() for p in inputs} == inputs  # the input untouched


def test_a_required_extension_that_changes_no_geometry_is_read(tmp_path):
    path = _requiring(tmp_path, "KHR_materials_unlit", ".glb")
    proc = run("bake", path, "-o", tmp_path / "out", "-q", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "needs.glb").is_file()


def test_what_is_not_baked_as_the_file_has_it_is_noted(tmp_path):
    builder = GltfBuilder()
    builder.mesh("quad", [[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1]], ((0, 1, 2), (0, 2, 3)))
    builder.mesh("wire", [[0, 0, 0], [1, 1, 1]], None, mode=1)
    proc = run("bake", builder.write(tmp_path / "lines.glb"), "-o", tmp_path / "out",
               "--set", "directions=4", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    note = "mesh 'wire': 1 primitive(s) of LINES left out (no surface to bake)"
    assert f"baker: note: {note}" in proc.stderr.splitlines()
    assert json.loads((tmp_path / "out" / "lines.bake.json").read_text())["notes"] == [note]


def test_version():
    proc = run("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"baker {baker.__version__}"


def test_output_folder_that_is_a_dangling_link(tmp_path):
    """It gave exit 1, 'File exists'."""
    (tmp_path / "gone").symlink_to("nowhere/x")
    proc = run("bake", "-o", tmp_path / "gone", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"baker: error: {tmp_path / 'gone'}: a link to nowhere/x, "
                                   "which does not exist; create that folder or choose "
                                   f"another {ANOTHER_FOLDER}")
    assert (tmp_path / "gone").is_symlink() and not (tmp_path / "nowhere").exists()


def test_output_folder_that_is_not_writable(tmp_path):
    """/proc takes no new folders, even from root (permission bits would not stop root)."""
    proc = run("bake", "-o", "/proc/baker-out", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("baker: error: /proc/baker-out: the output folder is not "
                                   f"writable; choose another {ANOTHER_FOLDER}")


def test_meshes_without_faces_are_skipped_and_reported(tmp_path):
    import trimesh

    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(extents=(4, 4, 4)), node_name="box",
                       geom_name="box")
    scene.add_geometry(trimesh.PointCloud([[0, 0, 0], [1, 1, 1]]), node_name="points",
                       geom_name="points")
    path = tmp_path / "mixed.glb"
    scene.export(path)
    proc = run("bake", path, "-o", tmp_path / "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "out" / "mixed.bake.json").read_text())
    assert report["skipped_meshes"] == ["points"] and list(report["meshes"]) == ["box"]


def test_output_folder_that_is_a_file(tmp_path):
    blocker = tmp_path / "out"
    blocker.write_text("not a folder")
    proc = run("bake", "-o", blocker, cwd=tmp_path)
    assert proc.returncode == 2 and "cannot create the output folder" in proc.stderr
    assert blocker.read_text() == "not a folder"


def test_quiet_prints_nothing_but_errors(tmp_path):
    """The shrunk-charts warning of the next test, silenced by -q."""
    import trimesh

    path = tmp_path / "field.ply"
    trimesh.Trimesh([[0, 0, 0], [2000, 0, 0], [2000, 2000, 0], [0, 2000, 0]],
                    [[0, 1, 2], [0, 2, 3]]).export(path)
    proc = run("bake", path, "-o", tmp_path / "out", "-q", "--set", "up_axis=z",
               "--set", "max_page_size=256", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout == "" and proc.stderr == ""


def test_warns_when_charts_are_shrunk_to_fit_the_page(tmp_path):
    """A 2 km ground plane cannot keep 2 texels per metre on one 256-texel page."""
    import trimesh

    path = tmp_path / "field.ply"
    trimesh.Trimesh([[0, 0, 0], [2000, 0, 0], [2000, 2000, 0], [0, 2000, 0]],
                    [[0, 1, 2], [0, 2, 3]]).export(path)
    proc = run("bake", path, "-o", tmp_path / "out", "--set", "up_axis=z",
               "--set", "max_page_size=256", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "baker: warning: charts were shrunk to fit 256-texel pages" in proc.stderr
    report = json.loads((tmp_path / "out" / "field.bake.json").read_text())
    assert report["atlas"]["texels_per_unit_achieved"] < 0.15


def _box_glb(path):
    import trimesh

    trimesh.Scene(trimesh.creation.box(extents=(4, 4, 4))).export(path)
    return path


@pytest.mark.parametrize("command,blocker", [
    ("bake", "city.glb"),  # the input itself: `baker bake d/city.glb -o d`
    ("bake", "city.bake.json"),
    ("bake", "city.lightmap.3.0123456789ab.exr"),
    ("compare", "city.compare.json"),
    ("compare", "city.diff.0.0123456789ab.png"),
])
def test_outputs_never_replace_files_baker_did_not_write(tmp_path, command, blocker):
    folder = tmp_path / "d"
    folder.mkdir()
    if blocker == "city.glb":
        scene = _box_glb(folder / "city.glb")
    else:
        scene = _box_glb(tmp_path / "city.glb")
        (folder / blocker).write_bytes(b"the user's own file")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    proc = run(command, scene, "-o", folder, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    copied = ("; a result copied without its .baker folder is no longer known as baker's"
              if "0123456789ab" in blocker else "")
    assert lines == [f"baker: error: {folder / blocker}: a file baker did not write has the name "
                     f"of an output; bake into another folder {ANOTHER_FOLDER}; baker never "
                     f"replaces files it did not write{copied}"]
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # nothing touched
    assert not (folder / blocker).is_symlink()


def test_a_bake_replaces_its_own_earlier_result(tmp_path):
    scene = _box_glb(tmp_path / "city.glb")
    for directions in (4, 5):
        proc = run("bake", scene, "-o", tmp_path / "out", "--set", f"directions={directions}",
                   cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
    out = tmp_path / "out"
    assert (out / "city.glb").is_file() and not (out / "city.glb").is_symlink()
    assert json.loads((out / "city.bake.json").read_text())["settings"]["horizon"][
        "directions"] == 5
    assert page_file(out, "city").is_file()  # the first bake's page is gone


def test_a_baked_scene_rebaked_into_its_own_folder_is_refused(tmp_path):
    """baker wrote out/city.glb, so it may replace it, but not while reading it."""
    out = tmp_path / "out"
    assert run("bake", _box_glb(tmp_path / "city.glb"), "-o", out, cwd=tmp_path).returncode == 0
    before = (out / "city.glb").read_bytes()
    proc = run("bake", out / "city.glb", "-o", out, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"baker: error: {out / 'city.glb'}: the output would replace "
                                   f"the scene being baked; bake into another folder "
                                   f"{ANOTHER_FOLDER}")
    assert (out / "city.glb").read_bytes() == before


def test_numbers_in_exponent_form_are_numbers(tmp_path):
    """PyYAML alone reads 1e-3 as a string; a config reads it as the number."""
    from baker_cli.main import load_config

    config = _bad(tmp_path, "horizon:\n  cell_size: 2.5e-1\nrays:\n  max_distance: 1E2\n")
    cfg = load_config(str(config), ["min_gap=1e-3"])
    assert (cfg.horizon.cell_size, cfg.rays.max_distance, cfg.horizon.min_gap) == (0.25, 100.0,
                                                                                   0.001)


def test_the_library_refuses_what_the_command_line_refuses():
    from baker import shapes
    from baker.config import HorizonOptions, SkyOptions
    from baker.errors import ConfigError
    from baker.pipeline import bake
    from baker.scene import load_scene

    with pytest.raises(ConfigError, match="horizon.directions = 0 is invalid"):
        HorizonOptions(directions=0)
    with pytest.raises(ConfigError, match="sky.sky_color"):
        SkyOptions(sky_color=(float("inf"), 1, 1))
    with pytest.raises(ConfigError, match="scene.up_axis = 'x' is invalid"):
        load_scene(DATA / "delft.glb", up_axis="x")
    # a nested mapping is a config, validated like a YAML file
    result = bake(shapes.demo_scene(), {"horizon": {"directions": 4}})
    assert result.config.horizon.directions == 4
    with pytest.raises(ConfigError, match="unknown key 'horizon.directons'"):
        bake(shapes.demo_scene(), {"horizon": {"directons": 4}})


def test_empty_output_folder_is_refused(tmp_path):
    proc = run("bake", "-o", "", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("baker: error: -o '': the output folder is empty; name one "
                                   "(-o . for the current folder)")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
