"""Lightmap unwrap: xatlas in a child process, pages, cache."""

from __future__ import annotations

import numpy as np
import pytest

from baker import shapes, unwrap as unwrap_module
from baker.errors import UnwrapError
from baker.unwrap import unwrap


def _boxes(n):
    return [(b.vertices, b.faces) for b in
            (shapes.box(f"b{i}", (3 * i, 0, 0), (3 * i + 2, 2, 2)) for i in range(n))]


def test_uvs_are_on_their_page_and_charts_unique():
    atlas = unwrap(_boxes(3), texels_per_unit=8, max_page_size=2048, padding=2)
    assert atlas.pages == 1 and atlas.width <= 2048
    charts = [set(m.chart.tolist()) for m in atlas.meshes]
    assert not (charts[0] & charts[1]) and not (charts[1] & charts[2])
    for m, (v, f) in zip(atlas.meshes, _boxes(3)):
        assert m.faces.shape == f.shape and (m.uv >= 0).all() and (m.uv <= 1).all()
        np.testing.assert_array_equal(m.source_vertex.max() < len(v), True)


def test_overflow_gives_several_pages_of_the_maximum_size():
    atlas = unwrap(_boxes(6), texels_per_unit=20, max_page_size=128, padding=2)
    assert atlas.pages > 1 and (atlas.width, atlas.height) == (128, 128)
    assert {int(p) for m in atlas.meshes for p in m.page} == set(range(atlas.pages))


def test_cache_returns_the_same_atlas(tmp_path):
    first = unwrap(_boxes(2), 8, 2048, 2, cache_dir=tmp_path)
    second = unwrap(_boxes(2), 8, 2048, 2, cache_dir=tmp_path)
    assert not first.cached and second.cached and len(list(tmp_path.iterdir())) == 1
    for a, b in zip(first.meshes, second.meshes):
        np.testing.assert_array_equal(a.uv, b.uv)
        np.testing.assert_array_equal(a.faces, b.faces)
    # other options are another entry
    assert not unwrap(_boxes(2), 9, 2048, 2, cache_dir=tmp_path).cached


def test_damaged_cache_entry_is_recomputed(tmp_path):
    unwrap(_boxes(1), 8, 2048, 2, cache_dir=tmp_path)
    entry = next(tmp_path.iterdir())
    entry.write_bytes(b"not an npz")
    again = unwrap(_boxes(1), 8, 2048, 2, cache_dir=tmp_path)
    assert not again.cached and str(entry) in again.cache_problem
    assert unwrap(_boxes(1), 8, 2048, 2, cache_dir=tmp_path).cached  # replaced


def _tamper(entry, change, checksum=True):
    """Rewrite a cache entry with ``change(arrays)`` applied, its checksum redone or not."""
    with np.load(entry) as data:
        arrays = {name: data[name] for name in data.files}
    change(arrays)
    if checksum:
        arrays["checksum"] = np.array(unwrap_module._checksum(arrays))
    with open(entry, "wb") as fh:
        np.savez(fh, **arrays)


def _set(name, value):
    def change(arrays):
        arrays[name] = value(arrays[name])
    return change


@pytest.mark.parametrize("change, checksum, reason", [
    (_set("uv0", lambda uv: uv + 1e-3), False, "checksum mismatch"),
    (_set("page0", lambda page: page + 7), True, "page or chart out of range"),
    (_set("vmap0", lambda vmap: vmap + 1000), True, "vertex index out of range"),
    (_set("faces0", lambda faces: faces[::-1].copy()), True, "faces are not the mesh's"),
    (_set("uv1", lambda uv: np.full_like(uv, np.nan)), True, "UVs outside 0..1"),
    (_set("count", lambda count: count - 1), True, "1 meshes for 2"),
    (_set("faces1", lambda faces: faces[:-1]), True, "array shapes"),
])
def test_a_cache_entry_must_unwrap_its_meshes(tmp_path, change, checksum, reason):
    """Out-of-range pages once segfaulted every later bake, a short count dropped a
    mesh, NaN UVs dropped texels: an entry is checked against its meshes first."""
    first = unwrap(_boxes(2), 8, 2048, 2, cache_dir=tmp_path)
    _tamper(next(tmp_path.iterdir()), change, checksum)
    again = unwrap(_boxes(2), 8, 2048, 2, cache_dir=tmp_path)
    assert not again.cached and reason in again.cache_problem
    for a, b in zip(first.meshes, again.meshes):
        np.testing.assert_array_equal(a.uv, b.uv)


def test_an_unwritable_cache_is_a_note_not_a_failure(tmp_path):
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    atlas = unwrap(_boxes(1), 8, 2048, 2, cache_dir=blocker)
    assert not atlas.cached and "cannot write the unwrap cache" in atlas.cache_problem
    assert blocker.read_text() == "not a folder"


def test_crash_in_the_child_is_a_clear_error(tmp_path, monkeypatch):
    crasher = tmp_path / "crash.sh"
    crasher.write_text("#!/bin/sh\nkill -SEGV $$\n")
    crasher.chmod(0o755)
    monkeypatch.setattr(unwrap_module.sys, "executable", str(crasher))
    with pytest.raises(UnwrapError, match="xatlas crashed \\(SIGSEGV\\)"):
        unwrap(_boxes(1), 8, 2048, 2)


def test_a_one_off_crash_is_retried(tmp_path, monkeypatch):
    marker = tmp_path / "crashed-once"
    flaky = tmp_path / "flaky.sh"
    flaky.write_text(f'#!/bin/sh\nif [ ! -e "{marker}" ]; then touch "{marker}"; kill -SEGV $$; fi\n'
                     f'exec "{unwrap_module.sys.executable}" "$@"\n')
    flaky.chmod(0o755)
    monkeypatch.setattr(unwrap_module.sys, "executable", str(flaky))
    atlas = unwrap(_boxes(1), 8, 2048, 2)
    assert marker.exists() and atlas.pages == 1
