"""``baker batch`` and ``baker validate``: the batch file, the plan, the manifest, the pool."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import DATA
from test_cli import BAKER, run

from baker.batch import BatchJob, check_distinct, input_files, plan, read_manifest
from baker.config import config_from_overrides

FAST = "defaults: {atlas: {texels_per_unit: 1}, estimate: {texels: 200}}\n"


@pytest.fixture
def scenes(tmp_path) -> Path:
    """Two houses and the Khronos TestScene (a .gltf with its .bin), and a broken GLB."""
    folder = tmp_path / "scenes"
    folder.mkdir()
    for name in ("house1-1.glb", "house-4-2.glb"):
        shutil.copy(DATA / "village" / name, folder / name)
    shutil.copy(DATA / "TestScene.gltf", folder)
    shutil.copy(DATA / "TestScene.bin", folder)
    (folder / "broken.glb").write_bytes(b"glTF" + b"\0" * 40)
    return folder


def _write(tmp_path, text: str) -> Path:
    path = tmp_path / "batch.yaml"
    path.write_text(text)
    return path


def test_five_mistakes_are_reported_at_once_with_their_lines(tmp_path, scenes):
    path = _write(tmp_path, "\n".join([
        "defaults:",
        "  horizon: {directoins: 16}",                       # 2: unknown key
        "jobs:",
        "  - input: scenes/house1-1.glb",
        "    output: out/{stme}/",                           # 5: unknown template field
        "  - input: scenes/*.fbx",                           # 6: matches nothing
        "    output: out/{stem}/",
        "    set: {samples: -4}",                            # 8: invalid value
        "  - input: scenes/house-4-2.glb",
        "    output: out/{stem}/",
        "    preset: fast",                                  # 11: unknown preset
        ""]))
    proc = run("validate", path, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 5, proc.stderr
    expected = [(2, "defaults: unknown key 'horizon.directoins' (did you mean 'directions'?)"),
                (5, "unknown field '{stme}' (did you mean 'stem'?)"),
                (6, "input 'scenes/*.fbx' matches no scene file"),
                (8, "set: rays.samples = -4 is invalid"),
                (11, "unknown preset 'fast'")]
    for line, (number, message) in zip(lines, expected):
        assert line.startswith(f"baker: error: {path}:{number}:"), line
        assert message in line, line
    assert not (tmp_path / "out").exists()


def test_a_batch_bakes_the_good_jobs_and_records_the_broken_one(tmp_path, scenes):
    path = _write(tmp_path, FAST + "jobs:\n  - {input: 'scenes/*.glb', output: 'out/{stem}/'}\n"
                  "  - {input: scenes/TestScene.gltf, output: 'out/{stem}/', "
                  "preset: draft}\n")
    proc = run("validate", path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "4 job(s)" in proc.stdout and "not baked before" in proc.stdout

    start = time.perf_counter()
    proc = run("batch", path, "--jobs", "2", cwd=tmp_path)
    first = time.perf_counter() - start
    assert proc.returncode == 3, proc.stderr
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    jobs = manifest["jobs"]
    assert set(jobs) == {"broken", "house-4-2", "house1-1", "TestScene"}
    assert jobs["broken"]["status"] == "failed" and "broken.glb" in jobs["broken"]["error"]
    for name in ("house-4-2", "house1-1", "TestScene"):
        assert jobs[name]["status"] == "done" and jobs[name]["seconds"] > 0
        for output in jobs[name]["outputs"]:
            assert (tmp_path / "out" / name / output).is_file()
    # the .gltf's buffer is one of its inputs; the draft preset made it an Embree bake
    assert any(f.endswith("TestScene.bin") for f in jobs["TestScene"]["inputs"])
    report = json.loads((tmp_path / "out" / "TestScene" / "TestScene.bake.json").read_text())
    assert report["method"] == "embree" and report["settings"]["rays"]["samples"] == 16
    assert re.search(r"failed +broken: .*broken\.glb", proc.stdout)
    # not a terminal: a line per stage ended of each running bake, no control characters
    assert "\r" not in proc.stderr and "\033" not in proc.stderr
    for name, stage in (("house-4-2", "5/9] search"), ("house1-1", "5/9] search"),
                        ("TestScene", "4/7] rays")):  # the draft preset bakes with Embree
        assert re.search(rf"^  {name}: \[{stage} +\d+\.\d\d s$", proc.stderr, re.M)
    assert re.search(r"^\[\d/4\] broken: failed: .*broken\.glb", proc.stderr, re.M)

    # the same batch again: the failed job is retried, everything else skipped
    (scenes / "broken.glb").unlink()
    path.write_text(path.read_text().replace("'scenes/*.glb'", "'scenes/h*.glb'"))
    start = time.perf_counter()
    proc = run("batch", path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert time.perf_counter() - start < 0.05 * first + 3.0  # the interpreter's start-up
    assert proc.stdout.count("skipped ") == 3

    # a new time alone changes nothing; new contents re-bake that job only
    bin_file = scenes / "TestScene.bin"
    os.utime(bin_file, (time.time() + 100, time.time() + 100))
    dry = run("batch", path, "--dry-run", cwd=tmp_path).stdout.splitlines()
    assert len(dry) == 3 and all(line.split()[0] == "skip" for line in dry)
    data = bytearray(bin_file.read_bytes())
    data[-1] ^= 1
    bin_file.write_bytes(bytes(data))
    proc = run("batch", path, "--dry-run", cwd=tmp_path)
    plan_lines = {line.split()[1]: line.split()[0] for line in proc.stdout.splitlines()}
    assert plan_lines == {"house-4-2": "skip", "house1-1": "skip", "TestScene": "bake"}
    assert "input changed: TestScene.bin" in proc.stdout
    proc = run("batch", path, cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.count("skipped ") == 2
    # --force bakes everything
    assert run("batch", path, "--force", "--dry-run", cwd=tmp_path).stdout.count("bake ") == 3


def test_two_jobs_writing_one_result_are_refused_up_front(tmp_path, scenes):
    path = _write(tmp_path, "jobs:\n  - {input: scenes/house1-1.glb, output: out/}\n"
                  "  - {input: scenes/house1-1.glb, output: out/, name: again}\n")
    proc = run("batch", path, cwd=tmp_path)
    assert proc.returncode == 2
    assert f"{path}:3:5: jobs 'house1-1' and 'again' both write house1-1.* into" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_the_plan_follows_contents_settings_and_outputs(tmp_path, scenes):
    config = config_from_overrides({"texels_per_unit": 1})
    job = BatchJob("house", scenes / "house1-1.glb", tmp_path / "out", config)
    manifest = read_manifest(tmp_path / "manifest.json")
    assert [p.reason for p in plan([job], manifest)] == ["not baked before"]
    first = plan([job], manifest)[0]
    manifest["jobs"]["house"] = {"status": "done", "inputs": first.inputs,
                                 "settings": first.settings, "outputs": []}
    assert plan([job], manifest)[0].action == "skip"
    other = BatchJob("house", job.input, job.output, config_from_overrides(
        {"texels_per_unit": 1, "directions": 8}))
    assert plan([other], manifest)[0].reason == "settings changed"
    manifest["jobs"]["house"]["outputs"] = ["house1-1.glb"]
    assert plan([job], manifest)[0].reason == "outputs missing"
    assert plan([job], manifest, force=True)[0].reason == "--force"
    assert input_files(scenes / "TestScene.gltf") == [scenes / "TestScene.gltf",
                                                      scenes / "TestScene.bin"]
    twins = [job, BatchJob("twin", job.input, job.output, config)]
    assert "both write house1-1.*" in check_distinct(twins)[0]


def test_a_manifest_baker_did_not_write_is_never_replaced(tmp_path, scenes):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "manifest.json").write_text('{"mine": true}\n')
    path = _write(tmp_path, FAST + "jobs:\n  - {input: scenes/house1-1.glb, output: out/a/}\n"
                  "  - {input: scenes/house-4-2.glb, output: out/b/}\n")
    proc = run("batch", path, cwd=tmp_path)
    assert proc.returncode == 2 and "is not a manifest baker wrote" in proc.stderr
    assert (tmp_path / "out" / "manifest.json").read_text() == '{"mine": true}\n'


def _repository_copy(tmp_path) -> Path:
    """configs/ and the shared scenes under tmp_path, as the examples expect them."""
    root = tmp_path / "repo"
    shutil.copytree(DATA.parent.parent / "configs", root / "configs")
    data = root / "tests" / "data"
    (data / "village").mkdir(parents=True)
    for name in ("delft.glb", "TestScene.gltf", "TestScene.bin"):
        shutil.copy(DATA / name, data)
    for house in (DATA / "village").glob("*.glb"):
        shutil.copy(house, data / "village")
    return root


def test_the_example_batches_bake_and_skip(tmp_path):
    root = _repository_copy(tmp_path)
    proc = run("batch", root / "configs" / "batch.yaml", "--jobs", "2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    manifest = read_manifest(root / "out" / "batch" / "manifest.json")
    assert {n for n, j in manifest["jobs"].items() if j["status"] == "done"} == {
        "delft", "TestScene", "house1-1", "house-3-0", "house-4-2", "house-5-3",
        "tree-lime-2-0"}
    assert (root / "out" / "batch" / "village" / "house1-1" / "house1-1.glb").is_file()
    again = run("batch", root / "configs" / "batch.yaml", cwd=tmp_path)
    assert again.returncode == 0 and again.stdout.count("skipped ") == 7

    proc = run("batch", root / "configs" / "batch_presets.yaml", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = root / "out" / "presets"
    production = json.loads((out / "production" / "delft.bake.json").read_text())
    draft = json.loads((out / "draft" / "delft.bake.json").read_text())
    house = json.loads((out / "houses" / "house1-1" / "house1-1.bake.json").read_text())
    assert production["settings"]["horizon"]["directions"] == 48
    assert (draft["method"], draft["settings"]["rays"]["samples"]) == ("embree", 16)
    assert (house["method"], house["settings"]["horizon"]["directions"],
            house["settings"]["rays"]["samples"]) == ("hybrid", 24, 64)
    assert (out / "houses" / "house1-1" / "house1-1.preview.png").is_file()


def test_a_dask_cluster_bakes_what_the_local_pool_bakes(tmp_path, scenes):
    distributed = pytest.importorskip("distributed")
    from baker.batch import run_batch

    config = config_from_overrides({"texels_per_unit": 1, "estimate.texels": 200})
    names = ("house1-1", "house-4-2", "TestScene")
    files = {"house1-1": "house1-1.glb", "house-4-2": "house-4-2.glb",
             "TestScene": "TestScene.gltf"}

    def jobs(folder):
        return [BatchJob(n, scenes / files[n], tmp_path / folder / n, config) for n in names]

    seen = {"local": [], "dask": []}
    local = run_batch(jobs("local"), tmp_path / "local" / "manifest.json", workers=2,
                      progress=seen["local"].append)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = run_batch(jobs("dask"), tmp_path / "dask" / "manifest.json",
                           executor=cluster.scheduler_address.replace("tcp://", "dask://"),
                           progress=seen["dask"].append)
    assert local["ok"] and remote["ok"] and remote["counts"]["done"] == 3
    # the bakes' stages come back from the worker processes and from the cluster's workers
    for where, events in seen.items():
        stages = {(e.name, e.stage.stage) for e in events
                  if e.kind == "stage" and e.stage.kind == "end"}
        assert {name for name, _ in stages} == set(names), where
        if where == "local":  # drained before run_batch returns: every stage of every job
            assert len(stages) == 9 * len(names)
        assert [e.kind for e in events].count("done") == 3
    for name in names:
        ours = sorted(p.name for p in (tmp_path / "local" / name).iterdir()
                      if p.suffix in (".exr", ".glb"))
        theirs = sorted(p.name for p in (tmp_path / "dask" / name).iterdir()
                        if p.suffix in (".exr", ".glb"))
        assert ours == theirs and ours
        for file in ours:
            assert ((tmp_path / "local" / name / file).read_bytes()
                    == (tmp_path / "dask" / name / file).read_bytes())
    manifest = read_manifest(tmp_path / "dask" / "manifest.json")
    assert {j["status"] for j in manifest["jobs"].values()} == {"done"}


def test_a_broken_preset_is_reported_once_where_it_is_written(tmp_path, scenes):
    path = _write(tmp_path, "presets:\n  fine: {rays: {samples: abc}}\njobs:\n"
                  "  - {input: scenes/house1-1.glb, output: out/, preset: [fine, draft]}\n")
    proc = run("validate", path, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"baker: error: {path}:2:26: preset 'fine': rays.samples = 'abc' is invalid; "
        "expected an integer >= 1 and <= 65536"]


def test_ctrl_c_stops_the_batch_quietly_and_the_manifest_says_what_finished(tmp_path, scenes):
    """Ctrl-C reaches every process of the group: the batch exits 130 at once, with
    one line and no traceback from its worker processes, busy or idle."""
    path = _write(tmp_path, "jobs:\n"
                  f"  - {{input: {DATA / 'delft.glb'}, output: 'out/{{stem}}/'}}\n"
                  "  - {input: scenes/house1-1.glb, output: 'out/{stem}/'}\n")
    env = dict(os.environ, BAKER_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.Popen([str(BAKER), "batch", str(path), "--jobs", "2"], cwd=tmp_path,
                            env=env, stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines = []
    for line in proc.stderr:  # until the small house has ended and delft is mid-bake
        lines.append(line)
        text = "".join(lines)
        if "house1-1: baked" in text and "delft: [2/9] rasterise" in text:
            break
    assert "house1-1: baked" in "".join(lines), lines
    sent = time.perf_counter()
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    rest = proc.stderr.read()
    proc.wait(timeout=60)
    assert proc.returncode == 130 and time.perf_counter() - sent < 10
    assert "Traceback" not in rest and rest.strip().splitlines()[-1].startswith(
        "baker: interrupted")
    jobs = read_manifest(tmp_path / "out" / "manifest.json")["jobs"]
    assert jobs["house1-1"]["status"] == "done" and jobs["delft"]["status"] == "interrupted"
    assert not (tmp_path / "out" / "delft" / "delft.glb").exists()


def test_jobs_whose_output_cannot_be_written_are_refused_in_the_plan(tmp_path, scenes):
    """What `baker bake` refuses before any work, `baker validate` reports and the batch
    records as failed without baking: an output folder under a file, and a scene baked
    into its own folder (its output would replace it)."""
    (tmp_path / "taken").write_text("a file")
    path = _write(tmp_path, FAST + "jobs:\n"
                  "  - {input: scenes/house1-1.glb, output: taken/out/}\n"
                  "  - {input: scenes/house-4-2.glb, output: scenes/}\n"
                  "  - {input: scenes/TestScene.gltf, output: 'out/{stem}/'}\n")
    proc = run("validate", path, cwd=tmp_path)
    assert proc.returncode == 3, proc.stderr
    lines = {line.split()[1]: line for line in proc.stdout.splitlines()[1:]}
    assert lines["house1-1"].split()[0] == "refuse" and "is a file" in lines["house1-1"]
    assert lines["house-4-2"].split()[0] == "refuse" and "replace the scene" in lines["house-4-2"]
    assert lines["TestScene"].split()[0] == "bake"
    assert "2 job(s) would fail" in proc.stderr
    before = (scenes / "house-4-2.glb").read_bytes()
    proc = run("batch", path, cwd=tmp_path)
    assert proc.returncode == 3
    jobs = read_manifest(tmp_path / "manifest.json")["jobs"]  # the outputs' common folder
    assert jobs["TestScene"]["status"] == "done"
    for name in ("house1-1", "house-4-2"):
        assert jobs[name]["status"] == "failed" and "the job's output:" in jobs[name]["error"]
    assert (scenes / "house-4-2.glb").read_bytes() == before
    assert (tmp_path / "taken").read_text() == "a file"
