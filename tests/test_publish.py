"""Nothing lost: outputs appear all at once, survive kills, and Ctrl-C stops cleanly."""

from __future__ import annotations

import fcntl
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
from baker.publish import OWNED, STORE, WRITER_LOCK, Publication, store_path


#: the names of the results published here; ``page.<n>.txt`` as earlier versions named pages
PATTERNS = [r"part\.[0-9a-f]{12}\.txt", r"page\.\d\.[0-9a-f]{12}\.txt", r"switch\.txt",
            r"follower\.txt", r"page\.\d\.txt"]


def _publish(out, parts, switch="switch", follower=None):
    """Publish parts {name: text} and a switch naming them; returns the parts' names."""
    with Publication(out, "scene", PATTERNS) as pub:
        names = [pub.part(name, lambda path: path.write_text(text))
                 for name, text in parts.items()]
        pub.path("switch.txt").write_text(" ".join([switch, *names]))
        if follower is not None:
            pub.path("follower.txt").write_text(follower)
        pub.commit()
    return names


def _generations(out):
    return sorted(store_path(out, "scene").glob("g-*"))


def _visible(out):
    return {p.name: p.read_text() for p in out.iterdir() if not p.name.startswith(".")}


def _owned(out, key="scene"):
    return set(json.loads((store_path(out, key) / OWNED).read_text())["files"])


def test_a_result_is_regular_files_named_by_its_switch(tmp_path):
    first = _publish(tmp_path, {"part.txt": "1", "page.0.txt": "1"}, follower="1")
    assert [n.split(".")[0] for n in first] == ["part", "page"]  # content-named
    assert _visible(tmp_path) == {first[0]: "1", first[1]: "1", "follower.txt": "1",
                                  "switch.txt": " ".join(["switch", *first])}
    for path in tmp_path.iterdir():
        assert path.name == STORE or (path.is_file() and not path.is_symlink())
    assert not any(p.is_symlink() for p in (tmp_path / STORE).rglob("*"))
    second = _publish(tmp_path, {"part.txt": "2"}, follower="2")  # one part fewer
    assert _visible(tmp_path) == {second[0]: "2", "follower.txt": "2",
                                  "switch.txt": " ".join(["switch", *second])}
    assert _generations(tmp_path) == []  # a generation lives only while it is written
    assert _owned(tmp_path) == {*second, "switch.txt", "follower.txt"}


def test_the_same_result_again_keeps_its_names(tmp_path):
    first = _publish(tmp_path, {"part.txt": "same"})
    assert _publish(tmp_path, {"part.txt": "same"}) == first


def test_a_result_copied_and_unpacked_is_still_bakers(tmp_path):
    """Owned by the bytes: zip keeps them, not the inode or the time."""
    import shutil

    _publish(tmp_path / "a", {"part.txt": "1"})
    shutil.copytree(tmp_path / "a", tmp_path / "b")  # new inodes
    for path in (tmp_path / "b").iterdir():
        os.utime(path, (1, 1))
    second = _publish(tmp_path / "b", {"part.txt": "2"})
    assert _visible(tmp_path / "b") == {second[0]: "2",
                                        "switch.txt": " ".join(["switch", *second])}


def test_a_file_changed_since_is_not_bakers(tmp_path):
    from baker.errors import BakerError

    _publish(tmp_path, {"part.txt": "1"})
    (tmp_path / "switch.txt").write_text("the user's edit")
    with pytest.raises(BakerError, match="switch.txt: a file baker did not write"):
        _publish(tmp_path, {"part.txt": "2"})
    assert (tmp_path / "switch.txt").read_text() == "the user's edit"


def test_a_failure_before_commit_keeps_the_previous_result(tmp_path):
    names = _publish(tmp_path, {"part.txt": "good"})
    before = _visible(tmp_path)
    with pytest.raises(RuntimeError):
        with Publication(tmp_path, "scene", PATTERNS) as pub:
            pub.part("part.txt", lambda path: path.write_text("half"))
            pub.path("switch.txt").write_text("half")
            raise RuntimeError("disk full")
    assert _visible(tmp_path) == before and names[0] in before
    assert _generations(tmp_path) == []  # the failed one is gone


def test_an_interrupted_commit_leaves_a_whole_result_and_the_next_cleans(tmp_path,
                                                                         monkeypatch):
    """Ctrl-C at the switch's rename: the parts are out, the old switch stays; what is
    visible stays baker's, so the next bake replaces it (it refused it before)."""
    old = _publish(tmp_path, {"part.txt": "1"})
    real = os.replace

    def interrupt_at_the_switch(source, target):
        if Path(target).name == "switch.txt":
            raise KeyboardInterrupt
        return real(source, target)
    monkeypatch.setattr(os, "replace", interrupt_at_the_switch)
    with pytest.raises(KeyboardInterrupt):
        _publish(tmp_path, {"part.txt": "2"})
    monkeypatch.setattr(os, "replace", real)
    stray = set(_visible(tmp_path)) - {*old, "switch.txt"}
    assert len(stray) == 1 and _visible(tmp_path)["switch.txt"] == " ".join(["switch", *old])
    assert stray <= _owned(tmp_path)
    names = _publish(tmp_path, {"part.txt": "3"})
    assert _visible(tmp_path) == {names[0]: "3", "switch.txt": " ".join(["switch", *names])}


def test_a_killed_generation_is_cleaned_by_the_next_bake(tmp_path):
    _publish(tmp_path, {"part.txt": "1"})
    store = store_path(tmp_path, "scene")
    orphan, busy = store / "g-0000000000aa", store / "g-0000000000bb"  # busy: exporting
    for folder in (orphan, busy):
        folder.mkdir()
        (folder / "part.0123456789ab.txt").write_text(folder.name)
        (folder / WRITER_LOCK).touch()
    writing = os.open(busy / WRITER_LOCK, os.O_RDWR)
    fcntl.flock(writing, fcntl.LOCK_EX)  # as its writer holds it while it lives
    try:
        _publish(tmp_path, {"part.txt": "2"})
    finally:
        os.close(writing)
    assert not orphan.exists() and busy.exists()  # however young the orphan
    _publish(tmp_path, {"part.txt": "3"})
    assert not busy.exists()  # its writer has gone since


@pytest.mark.parametrize("planted", [STORE, f"{STORE}/bake", f"{STORE}/bake/scene"])
def test_a_store_that_is_a_link_is_refused_and_never_followed(tmp_path, planted):
    """A folder from elsewhere held .baker/scene -> a victim's folder: the clean-up
    removed the victim's subfolders."""
    from baker.errors import BakerError

    victim = tmp_path / "victim"
    (victim / "scene" / "projects").mkdir(parents=True)
    (victim / "projects").mkdir()
    out = tmp_path / "out"
    (out / planted).parent.mkdir(parents=True, exist_ok=True)
    (out / planted).symlink_to(victim)
    with pytest.raises(BakerError, match="baker's store is a link or a file"):
        _publish(out, {"part.txt": "1"})
    assert sorted(p.name for p in victim.rglob("*")) == ["projects", "projects", "scene"]


def test_a_forged_record_reaches_no_file_but_this_keys_outputs(tmp_path):
    """Names in owned.json were joined onto OUT unchecked: a record received in a zip
    naming ../victim/a.txt with its digest deleted it."""
    import hashlib

    out, victim = tmp_path / "out", tmp_path / "victim.txt"
    _publish(out, {"part.txt": "1"})
    victim.write_text("precious")
    (out / "notes.txt").write_text("mine")
    record = json.loads((store_path(out, "scene") / OWNED).read_text())
    for name, path in (("../victim.txt", victim), (str(victim), victim),
                       ("notes.txt", out / "notes.txt")):
        record["files"][name] = [{"sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                                  "size": path.stat().st_size}]
    (store_path(out, "scene") / OWNED).write_text(json.dumps(record))
    _publish(out, {"part.txt": "2"})
    assert victim.read_text() == "precious" and (out / "notes.txt").read_text() == "mine"


def test_a_bake_and_a_comparison_of_one_stem_keep_their_own_results(tmp_path):
    """A scene named demo.compare shared the comparison of demo's store: each bake
    deleted the other's files."""
    with Publication(tmp_path, "demo", [r"demo\.compare\.json"], kind="compare") as pub:
        pub.path("demo.compare.json").write_text("comparison")
        pub.commit()
    with Publication(tmp_path, "demo.compare", [r"demo\.compare\.glb"]) as pub:
        pub.path("demo.compare.glb").write_text("bake")
        pub.commit()
    assert _visible(tmp_path) == {"demo.compare.json": "comparison", "demo.compare.glb": "bake"}


def test_what_a_commit_cannot_remove_waits_for_the_next(tmp_path, monkeypatch):
    """An old page in use (or immutable) made a published bake exit 1."""
    first = _publish(tmp_path, {"part.txt": "1"})
    real = Path.unlink

    def busy(path, *args, **kwargs):
        if path.name == first[0]:
            raise PermissionError(1, "Operation not permitted", str(path))
        return real(path, *args, **kwargs)
    monkeypatch.setattr(Path, "unlink", busy)
    second = _publish(tmp_path, {"part.txt": "2"})
    assert set(_visible(tmp_path)) == {first[0], second[0], "switch.txt"}
    monkeypatch.setattr(Path, "unlink", real)
    third = _publish(tmp_path, {"part.txt": "3"})
    assert set(_visible(tmp_path)) == {third[0], "switch.txt"}


@pytest.mark.parametrize("record", ["folder", "fifo", "leftover"])
def test_the_record_is_a_file_and_its_temporaries_go(tmp_path, record):
    from baker.errors import BakerError

    _publish(tmp_path, {"part.txt": "1"})
    store = store_path(tmp_path, "scene")
    if record == "leftover":  # killed at the record's rename
        (store / f".{OWNED}.0badf00d").write_text("{}")
        _publish(tmp_path, {"part.txt": "2"})
        assert not list(store.glob(f".{OWNED}.*"))
        return
    (store / OWNED).unlink()
    os.mkdir(store / OWNED) if record == "folder" else os.mkfifo(store / OWNED)
    with pytest.raises(BakerError, match="baker's record is a link or not a file"):
        _publish(tmp_path, {"part.txt": "2"})  # refused, not a hang on the pipe


def test_outputs_of_earlier_versions_links_are_replaced(tmp_path):
    """baker published links into .baker/<key>/current before; they are baker's."""
    generation = tmp_path / STORE / "scene" / "g-0123456789ab"
    generation.mkdir(parents=True)
    for name in ("switch.txt", "page.0.txt"):
        (generation / name).write_text("old")
        (tmp_path / name).symlink_to(os.path.join(STORE, "scene", "current", name))
    (tmp_path / STORE / "scene" / "current").symlink_to(generation.name)
    names = _publish(tmp_path, {"part.txt": "new"})
    assert _visible(tmp_path) == {names[0]: "new", "switch.txt": " ".join(["switch", *names])}
    assert not any(p.is_symlink() for p in tmp_path.rglob("*"))
    assert not (tmp_path / STORE / "scene").exists()  # the old store, gone with them


def _check_complete(out: Path, stem: str = "demo") -> int:
    """The folder holds one complete result of ``stem``, in regular files; returns its
    direction count."""
    report = json.loads((out / f"{stem}.bake.json").read_text())
    gltf = pygltflib.GLTF2().load(str(out / f"{stem}.glb"))
    pages = [m.extras["lightmap_exr"] for m in gltf.materials]
    found = {read_exr(out / name)[1]["directions"] for name in pages}
    assert len(found) == 1  # every page the GLB names is of its generation
    directions = found.pop()
    if report["settings"]["horizon"]["directions"] == directions:
        assert pages == report["files"]["exr"]
    else:
        # the report follows the switch (the GLB) by one rename: a kill between the two
        # leaves the previous report, naming pages that are still there
        assert all((out / name).is_file() for name in report["files"]["exr"])
    visible = {p.name for p in out.iterdir() if not p.name.startswith(".")}
    # pages of a commit killed before its switch may stand beside; they are baker's
    stray = visible - {*pages, f"{stem}.glb", f"{stem}.bake.json"}
    assert not stray or stray <= _owned(out, stem)
    assert all(p.is_file() and not p.is_symlink() for p in out.iterdir() if p.name in visible)
    return directions


@pytest.mark.parametrize("kills,settings", [
    (10, []),
    # the acceptance run: 200 kills of bakes of 4 pages or more
    pytest.param(200, ["--set", "max_page_size=64"], marks=pytest.mark.slow),
])
def test_killing_a_bake_at_random_moments_never_leaves_a_mix(tmp_path, kills, settings):
    out, temp = tmp_path / "out", tmp_path / "tmp"
    temp.mkdir()
    env = dict(os.environ, BAKER_CACHE_DIR=str(tmp_path / "cache"), TMPDIR=str(temp))
    cmd = [str(BAKER), "bake", "-o", str(out), "-q", *settings]
    subprocess.run([*cmd, "--set", "directions=4"], check=True, env=env)
    assert _check_complete(out) == 4
    # how long the bakes that are killed take, whole: the cached one and the fresh one
    durations = []
    for directions, fresh in ((8, []), (12, ["--no-cache"])):
        start = time.perf_counter()
        subprocess.run([*cmd, *fresh, "--set", f"directions={directions}"], check=True, env=env)
        durations.append(time.perf_counter() - start)
        assert _check_complete(out) == directions
    duration = max(durations)
    # moments spread from early in the bake to past its end, in a shuffled order
    delays = [d * duration for d in (0.2 + 1.8 * (k + random.Random(k).random()) / kills
                                     for k in range(kills))]
    random.Random(7).shuffle(delays)
    seen = set()
    for attempt, delay in enumerate(delays):
        # every other bake unwraps afresh, so some kills land on the xatlas child's parent
        directions, fresh = (8, []) if attempt % 2 == 0 else (12, ["--no-cache"])
        proc = subprocess.Popen([*cmd, *fresh, "--set", f"directions={directions}"], env=env)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        seen.add(_check_complete(out))
    assert len(seen) >= 2  # the kills landed both before and after some commits
    deadline = time.perf_counter() + 5
    while _unwrap_children(temp):  # no process outlives its bake
        assert time.perf_counter() < deadline, "an unwrap child outlived its bake"
        time.sleep(0.05)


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
        with Publication(tmp_path, "scene", PATTERNS) as pub:
            pub.path("switch.txt").write_text("new")
            (tmp_path / "switch.txt").write_text("the user's")
            pub.commit()
    assert (tmp_path / "switch.txt").read_text() == "the user's"
    assert _generations(tmp_path) == []  # the generation is gone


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
