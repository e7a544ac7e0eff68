"""Nothing lost: outputs appear all at once, survive kills, and Ctrl-C stops cleanly."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import time
from pathlib import Path

import pygltflib
import pytest
from test_cli import BAKER

from baker.images import read_exr
from baker.publish import STALE_SECONDS, STORE, Publication


def _publish(out, files):
    with Publication(out, "scene") as pub:
        for name, text in files.items():
            pub.path(name).write_text(text)
        pub.commit()


def _visible(out):
    return {p.name: p.read_text() for p in out.iterdir()
            if not p.name.startswith(".") and p.exists()}


def test_commit_switches_all_files_at_once(tmp_path):
    _publish(tmp_path, {"a.txt": "1", "b.txt": "1", "c.txt": "1"})
    assert _visible(tmp_path) == {"a.txt": "1", "b.txt": "1", "c.txt": "1"}
    _publish(tmp_path, {"a.txt": "2", "b.txt": "2"})  # one file fewer this time
    assert _visible(tmp_path) == {"a.txt": "2", "b.txt": "2"}
    assert not (tmp_path / "c.txt").is_symlink()  # the stale link is gone
    generations = [p for p in (tmp_path / STORE / "scene").iterdir() if not p.is_symlink()]
    assert len(generations) == 1  # the old generation is gone too


def test_a_failure_before_commit_keeps_the_previous_result(tmp_path):
    _publish(tmp_path, {"a.txt": "good"})
    with pytest.raises(RuntimeError):
        with Publication(tmp_path, "scene") as pub:
            pub.path("a.txt").write_text("half")
            pub.path("new.txt").write_text("half")
            raise RuntimeError("disk full")
    assert _visible(tmp_path) == {"a.txt": "good"}
    assert len(list((tmp_path / STORE / "scene").iterdir())) == 2  # current + generation


def test_a_killed_generation_is_cleaned_by_a_later_bake(tmp_path):
    _publish(tmp_path, {"a.txt": "1"})
    orphan = tmp_path / STORE / "scene" / "g-orphan"
    busy = tmp_path / STORE / "scene" / "g-busy"  # another bake, still exporting
    for folder in (orphan, busy):
        folder.mkdir()
        (folder / "a.txt").write_text("partial")
    stale = time.time() - STALE_SECONDS - 1
    os.utime(orphan, (stale, stale))
    _publish(tmp_path, {"a.txt": "2"})
    assert not orphan.exists() and busy.exists() and _visible(tmp_path) == {"a.txt": "2"}


def _check_complete(out: Path) -> int:
    """The folder holds one complete demo result; returns its direction count."""
    report = json.loads((out / "demo.bake.json").read_text())
    directions = report["settings"]["horizon"]["directions"]
    for name in report["files"]["exr"]:
        _, attributes = read_exr(out / name)
        assert attributes["directions"] == directions  # the same generation as the report
    gltf = pygltflib.GLTF2().load(str(out / report["files"]["glb"]))
    assert [m.extras["lightmap_exr"] for m in gltf.materials] == report["files"]["exr"]
    visible = {p.name for p in out.iterdir() if not p.name.startswith(".")}
    assert visible == {*report["files"]["exr"], report["files"]["glb"], "demo.bake.json"}
    return directions


def test_killing_a_bake_at_random_moments_never_leaves_a_mix(tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, BAKER_CACHE_DIR=str(tmp_path / "cache"))
    cmd = [str(BAKER), "bake", "-o", str(out), "-q"]
    start = time.perf_counter()
    subprocess.run([*cmd, "--set", "directions=4"], check=True, env=env)
    duration = time.perf_counter() - start
    assert _check_complete(out) == 4
    # moments spread from early in the bake to past its end, in a shuffled order
    delays = [d * duration for d in (0.2 + 1.4 * (k + random.Random(k).random()) / 10
                                     for k in range(10))]
    random.Random(7).shuffle(delays)
    seen = set()
    for attempt, delay in enumerate(delays):
        directions = 8 if attempt % 2 == 0 else 12
        proc = subprocess.Popen([*cmd, "--set", f"directions={directions}"], env=env)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        seen.add(_check_complete(out))
    assert len(seen) >= 2  # the kills landed both before and after some commits


@pytest.mark.parametrize("sent_signal,code,line", [
    (signal.SIGINT, 130, "baker: interrupted"),  # Ctrl-C
    (signal.SIGTERM, 143, "baker: terminated"),  # kill, a job scheduler's stop
])
def test_a_signal_stops_promptly_and_keeps_the_old_result(tmp_path, delft_path, sent_signal,
                                                         code, line):
    out = tmp_path / "out"
    env = dict(os.environ, BAKER_CACHE_DIR=str(tmp_path / "cache"))
    subprocess.run([str(BAKER), "bake", "-o", str(out), "-q", "--set", "directions=4"],
                   check=True, env=env)
    # a long bake of the real scene, interrupted in the middle
    proc = subprocess.Popen([str(BAKER), "bake", str(delft_path), "-o", str(out), "--set",
                             "method=embree", "--set", "samples=512"], env=env,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)
    sent = time.perf_counter()
    proc.send_signal(sent_signal)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code
    assert time.perf_counter() - sent < 5.0
    assert stderr.strip().splitlines()[-1].startswith(line)
    assert "Traceback" not in stderr
    assert _check_complete(out) == 4  # the demo result from before, untouched
    assert not (out / "delft.glb").exists()


def test_commit_refuses_a_file_that_appeared_under_an_output_name(tmp_path):
    """The bake checks before it starts; a file made since then is still never replaced."""
    from baker.errors import BakerError

    with pytest.raises(BakerError, match="a file baker did not write"):
        with Publication(tmp_path, "scene") as pub:
            pub.path("a.txt").write_text("new")
            (tmp_path / "a.txt").write_text("the user's")
            pub.commit()
    assert (tmp_path / "a.txt").read_text() == "the user's"
    assert list((tmp_path / STORE / "scene").iterdir()) == []  # the generation is gone


def _unwrap_children(folder: Path) -> list[int]:
    """Pids of processes whose command line names ``folder`` (the unwrap child's)."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and str(folder) in (proc / "cmdline").read_bytes().decode():
                pids.append(int(proc.name))
        except OSError:
            continue
    return pids


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the child through /proc")
def test_a_killed_bake_takes_its_unwrap_child_and_its_temp_folder_with_it(tmp_path,
                                                                          delft_path):
    temp = tmp_path / "tmp"
    temp.mkdir()
    env = dict(os.environ, BAKER_CACHE_DIR=str(tmp_path / "cache"), TMPDIR=str(temp))
    proc = subprocess.Popen([str(BAKER), "bake", str(delft_path), "-o", str(tmp_path / "out"),
                             "-q", "--no-cache"], env=env)
    deadline = time.perf_counter() + 60
    children = []
    while not children and time.perf_counter() < deadline:
        time.sleep(0.05)
        children = [pid for folder in temp.glob("baker-unwrap-*")
                    for pid in _unwrap_children(folder)]
    assert children, "the unwrap child never started"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.perf_counter() + 5
    while any(Path(f"/proc/{pid}").exists() for pid in children):
        assert time.perf_counter() < deadline, "the unwrap child outlived its bake"
        time.sleep(0.05)
    assert list(temp.glob("baker-unwrap-*"))  # SIGKILL leaves the folder behind...
    subprocess.run([str(BAKER), "bake", "-o", str(tmp_path / "demo"), "-q", "--no-cache"],
                   env=env, check=True)
    assert not list(temp.glob("baker-unwrap-*"))  # ...and the next bake removes it
