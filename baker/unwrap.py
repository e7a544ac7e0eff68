"""Lightmap UVs: one xatlas atlas for the whole scene.

xatlas runs in a child process, so its known crashes (a segfault on large
smooth closed meshes) become a :class:`UnwrapError` instead of a dead
pipeline, and results are cached on disk by a hash of the geometry plus the
options, because unwrapping large scenes takes tens of seconds.  A cache
entry is never trusted: it carries a checksum and must unwrap exactly the
meshes it is keyed by, or it is recomputed and replaced; a cache that cannot
be written leaves the bake without it.  Either is told in
:attr:`Atlas.cache_problem`, for the report and the command line.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UnwrapError

# bump when the cached layout's meaning changes
_CACHE_VERSION = "4"


@dataclass
class MeshUV:
    """The unwrap of one mesh instance.

    Attributes
    ----------
    source_vertex : (V',) int64
        For each atlas vertex, the index of the input vertex it copies
        (xatlas splits vertices along chart seams).
    faces : (F, 3) int64
        Triangles over the atlas vertices, in the input's face order.
    uv : (V', 2) float64
        Lightmap UVs in 0..1 of the vertex's page; (0, 0) is the top-left
        corner of the image, the first row of the EXR (glTF convention).
    page : (V',) int64
        Atlas page of each vertex.
    chart : (V',) int64
        Chart index of each vertex, unique across the whole atlas.
    """

    source_vertex: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    page: np.ndarray
    chart: np.ndarray


@dataclass
class Atlas:
    """Lightmap atlas of a scene: page size, page count and one :class:`MeshUV` per instance."""

    width: int
    height: int
    pages: int
    utilization: list[float]
    meshes: list[MeshUV]
    cached: bool = False
    #: what was wrong with the cache (an entry replaced, a folder not writable), or None
    cache_problem: str | None = None
    #: the layout is the file's own TEXCOORD_1 (atlas.unwrap: keep, baker.kept_atlas)
    from_file: bool = False


def unwrap(meshes: list[tuple[np.ndarray, np.ndarray]], texels_per_unit: float,
           max_page_size: int, padding: int, cache_dir: str | Path | None = None) -> Atlas:
    """Pack all meshes into one lightmap atlas.

    Parameters
    ----------
    meshes : list of (vertices (V, 3) float, faces (F, 3) int)
        Geometry of each mesh instance, in any length unit (the bake passes
        texel units: metres times texels per metre).
    texels_per_unit : float
        Lightmap texels per unit of ``meshes`` (the bake passes 1).
    max_page_size : int
        Largest page side in texels; a scene that does not fit one page gets
        several pages of exactly this size.
    padding : int
        Texels between charts (>= 2 keeps bilinear lookups inside a chart).
    cache_dir : path-like or None
        Folder for cached unwraps; None disables the cache.
    """
    options = (float(texels_per_unit), int(max_page_size), int(padding))
    key = _cache_key(meshes, options)
    cache_file = Path(cache_dir) / f"unwrap-{key}.npz" if cache_dir else None
    problem = None
    if cache_file is not None and cache_file.is_file():
        try:
            atlas = _load(cache_file)
            _check_atlas(atlas, meshes)
            return atlas
        except Exception as exc:  # whatever is wrong with it, it is recomputed, never trusted
            problem = f"{cache_file}: damaged unwrap cache entry ({exc}); recomputed and replaced"
    arrays = [(np.ascontiguousarray(v, np.float32), np.ascontiguousarray(f, np.uint32))
              for v, f in meshes]
    raw = _run_in_child(arrays, options)
    atlas = _from_raw(raw)
    if cache_file is not None:
        try:
            _save(cache_file, raw)
        except OSError as exc:
            problem = (f"{cache_file.parent}: cannot write the unwrap cache "
                       f"({exc.strerror or exc}); baked without it (--no-cache, or set "
                       "BAKER_CACHE_DIR to a writable folder)")
    atlas.cache_problem = problem
    return atlas


def _check_atlas(atlas: Atlas, meshes: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Raise ValueError unless ``atlas`` is a layout of exactly these (vertices, faces).

    Every atlas face must copy its input face (``source_vertex[faces] == faces``
    of the input), every index, page and UV be in range and finite: what later
    stages index with, so a stale or tampered entry cannot crash or bend a bake.
    """
    if atlas.width < 1 or atlas.height < 1 or atlas.pages < 1:
        raise ValueError(f"page size {atlas.width} x {atlas.height}, {atlas.pages} pages")
    if len(atlas.meshes) != len(meshes):
        raise ValueError(f"{len(atlas.meshes)} meshes for {len(meshes)}")
    for k, (m, (vertices, faces)) in enumerate(zip(atlas.meshes, meshes)):
        count = len(m.source_vertex)
        shapes = (m.source_vertex.shape == (count,) and m.faces.shape == (len(faces), 3)
                  and m.uv.shape == (count, 2) and m.page.shape == (count,)
                  and m.chart.shape == (count,))
        if not shapes:
            raise ValueError(f"mesh {k}: array shapes do not match its {len(faces)} faces")
        if len(faces) and (m.faces.min() < 0 or m.faces.max() >= count):
            raise ValueError(f"mesh {k}: face index out of range")
        if count and (m.source_vertex.min() < 0 or m.source_vertex.max() >= len(vertices)):
            raise ValueError(f"mesh {k}: vertex index out of range")
        if not np.array_equal(m.source_vertex[m.faces], faces):
            raise ValueError(f"mesh {k}: faces are not the mesh's")
        if count and (m.page.min() < 0 or m.page.max() >= atlas.pages or m.chart.min() < 0):
            raise ValueError(f"mesh {k}: page or chart out of range")
        if not (np.isfinite(m.uv).all() and (m.uv >= 0).all() and (m.uv <= 1).all()):
            raise ValueError(f"mesh {k}: UVs outside 0..1")


#: tries of a crashing unwrap: xatlas's worker threads crash now and then on inputs it
#: unwraps fine the next time; a deterministic crash (big smooth meshes) crashes twice
CRASH_ATTEMPTS = 2


def _run_in_child(arrays, options):
    """Run :func:`_run_xatlas` in a fresh interpreter; a crash becomes an UnwrapError.

    A subprocess (not multiprocessing) so that the caller's main module is
    never re-imported and no forked copy of numba's threads is made.  The
    child dies with its parent, and its folder is named by the parent's pid
    so that one left by a killed bake is removed by the next.
    """
    _remove_orphaned_folders()
    with tempfile.TemporaryDirectory(prefix=f"{_FOLDER_PREFIX}{os.getpid()}-") as tmp:
        inputs, outputs = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(inputs, options=np.asarray(options, np.float64), count=len(arrays),
                 **{f"v{i}": v for i, (v, _) in enumerate(arrays)},
                 **{f"f{i}": f for i, (_, f) in enumerate(arrays)})
        command = [sys.executable, "-m", "baker.unwrap", str(inputs), str(outputs),
                   str(os.getpid())]
        for _ in range(CRASH_ATTEMPTS):
            proc = subprocess.run(command, capture_output=True, text=True)
            if proc.returncode >= 0:
                break
        if proc.returncode < 0:
            raise UnwrapError(f"xatlas crashed ({signal.Signals(-proc.returncode).name}) while "
                              "unwrapping the lightmap UVs, a known upstream bug on large smooth "
                              "meshes; split or simplify the largest mesh")
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
            raise UnwrapError(f"xatlas failed while unwrapping the lightmap UVs: {last}")
        return _load_raw(outputs)


def _run_xatlas(arrays, texels_per_unit, max_page_size, padding):
    """Child-process body: the atlas as plain arrays."""
    import xatlas

    def generate(resolution):
        atlas = xatlas.Atlas()
        for vertices, faces in arrays:
            atlas.add_mesh(vertices, faces)
        chart = xatlas.ChartOptions()
        # Large smooth charts make xatlas very slow (a 100k-triangle height field:
        # over 200 s, 14 s with this bound); no chart needs more than a quarter page.
        chart.max_chart_area = float((max_page_size / texels_per_unit) ** 2 / 4)
        pack = xatlas.PackOptions()
        pack.texels_per_unit = texels_per_unit
        pack.padding = padding
        pack.bilinear = True
        # xatlas rounds each chart up to whole texels; block alignment (for 4x4-block
        # texture compression, which lightmaps here do not use) rounded it further, to
        # 4 texels with the padding: delft at 1 texel/m came out at 1.44, now 1.11
        pack.blockAlign = False
        pack.resolution = resolution
        atlas.generate(chart, pack)
        return atlas

    atlas = generate(0)
    if max(atlas.width, atlas.height) > max_page_size:
        atlas = generate(max_page_size)  # exact page size, as many pages as needed
    out = {"width": atlas.width, "height": atlas.height, "pages": atlas.atlas_count,
           "utilization": [atlas.get_utilization(i) for i in range(atlas.atlas_count)],
           "meshes": []}
    chart_base = 0
    for i in range(len(arrays)):
        vmapping, faces, uv = atlas.get_mesh(i)
        page, chart = (a.astype(np.int64) for a in atlas.get_mesh_vertex_assignment(i))
        # xatlas leaves zero-area faces out of every chart (page and chart 2**32 - 1):
        # page 0 and a chart of their own, which no texel lands on
        free = page >= atlas.atlas_count
        page[free] = 0
        charts = int(chart[~free].max()) + 1 if (~free).any() else 0
        chart[free] = charts
        chart += chart_base
        chart_base += charts + int(free.any())
        out["meshes"].append((vmapping.astype(np.int64), faces.astype(np.int64),
                              uv.astype(np.float64), page.astype(np.int64), chart))
    return out


def _from_raw(raw, cached=False) -> Atlas:
    return Atlas(width=int(raw["width"]), height=int(raw["height"]), pages=int(raw["pages"]),
                 utilization=[float(u) for u in raw["utilization"]],
                 meshes=[MeshUV(*m) for m in raw["meshes"]], cached=cached)


def _cache_key(meshes, options) -> str:
    import xatlas

    h = hashlib.sha256(f"{_CACHE_VERSION}|{xatlas.__version__}|{options}".encode())
    for vertices, faces in meshes:
        h.update(np.ascontiguousarray(vertices, np.float32).tobytes())
        h.update(np.ascontiguousarray(faces, np.uint32).tobytes())
        h.update(b"|")
    return h.hexdigest()[:32]


def _save(path: Path, raw) -> None:
    from .atomic import atomic_path

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        _save_raw(tmp, raw)


def _save_raw(path: Path, raw) -> None:
    arrays = {"width": raw["width"], "height": raw["height"], "pages": raw["pages"],
              "utilization": np.asarray(raw["utilization"]), "count": len(raw["meshes"])}
    for i, mesh in enumerate(raw["meshes"]):
        for name, value in zip(("vmap", "faces", "uv", "page", "chart"), mesh):
            arrays[f"{name}{i}"] = value
    arrays["checksum"] = np.array(_checksum(arrays))
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _checksum(arrays: dict) -> str:
    """sha256 of every array but the checksum, by name, with dtype and shape."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        if name != "checksum":
            value = np.ascontiguousarray(arrays[name])
            h.update(f"{name}|{value.dtype.str}|{value.shape}|".encode())
            h.update(value.tobytes())
    return h.hexdigest()


def _load(path: Path) -> Atlas:
    return _from_raw(_load_raw(path), cached=True)


def _load_raw(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    if "checksum" not in arrays or str(arrays["checksum"]) != _checksum(arrays):
        raise ValueError("checksum mismatch")
    return {"width": arrays["width"], "height": arrays["height"], "pages": arrays["pages"],
            "utilization": arrays["utilization"],
            "meshes": [tuple(arrays[f"{n}{i}"] for n in ("vmap", "faces", "uv", "page", "chart"))
                       for i in range(int(arrays["count"]))]}


#: temp folders of unwrap children: baker-unwrap-<parent pid>-<random>
_FOLDER_PREFIX = "baker-unwrap-"


def _remove_orphaned_folders() -> None:
    """Remove the temp folders of unwrap children whose bake is no longer running."""
    for folder in Path(tempfile.gettempdir()).glob(f"{_FOLDER_PREFIX}*-*"):
        pid = folder.name[len(_FOLDER_PREFIX):].split("-", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, but someone else's
        pass
    return True


def _die_with(parent: int) -> None:
    """Have the kernel kill this process when its parent dies (Linux), and exit now
    if the parent is already gone."""
    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the parent's kill on error still applies
        pass
    if os.getppid() != parent:
        sys.exit(1)


def _child_main(inputs: str, outputs: str, parent: str) -> None:
    _die_with(int(parent))
    with np.load(inputs) as data:
        tpu, max_page, padding = data["options"]
        arrays = [(data[f"v{i}"], data[f"f{i}"]) for i in range(int(data["count"]))]
    _save_raw(Path(outputs), _run_xatlas(arrays, float(tpu), int(max_page), int(padding)))


if __name__ == "__main__":
    _child_main(*sys.argv[1:4])
