"""The bake: a declared sequence of named, timed stages.

    stage            adds                              runs for
    unwrap           atlas                             every bake
    rasterise        texels, per-face arrays           every bake
    covered          covered, searched/traced texels   every bake
    height buffer    buffer                            horizon, hybrid, auto
    choose           the method and settings baked     auto
    search           visibility of searched texels,    horizon, hybrid, auto
                     texels the hybrid traces
    rays             visibility of traced texels       embree, hybrid (texels it must trace),
                                                       auto
    dilate           atlas pages                       every bake
    export           EXR pages and GLB                 bakes with an output folder

(:data:`STAGES`; the stage functions are in :mod:`baker.stages`.)  Two
entries run it: :func:`bake` for a :class:`~baker.scene.Scene` in memory and
:func:`bake_file` for a scene file, which is what the command line and a
batch worker call.  Neither has global state or prints: progress goes to an
optional callback as :class:`StageEvent` objects, "stage k of n" plus the
stage's own progress, and a ``cancel`` check runs between stages and as long
stages advance.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numba
import numpy as np

from . import stages
from .config import BakeConfig, SceneOptions, config_from_dict
from .errors import ANOTHER_FOLDER, BakeCancelled, BakerError
from .export import output_patterns, publication_patterns, write_outputs, write_report
from .heightbuffer import HeightBuffer
from .material_occlusion import has_occlusion_textures
from .publish import Publication, check_key, refuse_foreign_outputs
from .raster import Texels
from .report import bake_report
from .scene import Scene
from .unwrap import Atlas


#: metres from the origin a scene may reach: world coordinates are float64 (a step of
#: 1e-7 m here; tests bake the same lightmap 1e7 m out), and everything after them is
#: relative to the scene's centre; far past this a texel's size drowns in rounding
MAX_COORDINATE = 1e9


@dataclass(frozen=True)
class Stage:
    """One step of the bake: ``run(work, advance) -> additions``, when ``applies(work)``
    (decided before the first stage, from the scene and the config)."""

    name: str
    run: Callable
    applies: Callable[["stages.Work"], bool] = lambda work: True


# method auto (resolved by the stage "choose") may take either path: it builds the
# buffer to weigh the horizon search, and the search or the rays stage finds no texels


def _searches(work: "stages.Work") -> bool:
    return work.config.shading.method in ("horizon", "hybrid", "auto")


def _traces(work: "stages.Work") -> bool:
    return work.config.shading.method in ("embree", "hybrid", "auto")


def _has_occlusion_textures(work: "stages.Work") -> bool:
    return has_occlusion_textures(work.scene)


#: every stage in order; export is added when the bake has an output folder
STAGES = (
    Stage("unwrap", stages.unwrap_atlas),
    Stage("rasterise", stages.rasterise),
    Stage("covered", stages.find_covered),
    Stage("height buffer", stages.height_buffer, _searches),
    Stage("choose", stages.choose_method, lambda work: work.config.shading.method == "auto"),
    Stage("search", stages.search, _searches),
    Stage("rays", stages.trace, _traces),
    Stage("estimate", stages.estimate, lambda work: work.config.shading.method != "embree"
          and work.config.estimate.texels > 0),
    Stage("occlusion textures", stages.occlusion_textures, _has_occlusion_textures),
    Stage("dilate", stages.dilate),
    Stage("seams", stages.stitch_seams, lambda work: work.config.output.stitch_seams),
)


@dataclass
class StageEvent:
    """Progress of stage ``index`` (1-based) of ``count``: ``kind`` is 'start',
    'progress' (``done`` of ``total``) or 'end' (after ``seconds``)."""

    stage: str
    kind: str
    done: int = 0
    total: int = 0
    seconds: float = 0.0
    index: int = 0
    count: int = 0


ProgressCallback = Callable[[StageEvent], None]


@dataclass
class BakeResult:
    """Everything a bake produced.

    Attributes
    ----------
    texels : Texels
        The baked texels (flat arrays, positions relative to ``centre``).
    centre : (3,) float64
        World position the texel positions are relative to.
    channels : dict of str -> (N,) float64
        Per-texel result channels; ``"visibility"`` is the sky visibility in
        [0, 1] (before the sky colour).
    covered : (N,) bool
        Texels with geometry straight above them (eaves, arches, undersides).
    inside : (N,) bool
        Texels the ray bake found inside geometry; their value is dilated in.
    instance : (N,) int
        Index of each texel's mesh instance in ``scene.instances``.
    atlas_pages : dict of str -> array
        Dilated atlas pages: ``"lightmap"`` (P, H, W, 4) float32 RGBA (RGB =
        visibility x sky colour, A = coverage, what the EXR holds) and one
        (P, H, W) float32 page per channel.
    report : dict
        The content of ``<stem>.bake.json`` (:func:`baker.report.bake_report`).
    """

    scene: Scene
    config: BakeConfig
    atlas: Atlas
    texels: Texels
    centre: np.ndarray
    buffer: HeightBuffer | None
    channels: dict[str, np.ndarray]
    covered: np.ndarray
    inside: np.ndarray
    instance: np.ndarray
    atlas_pages: dict[str, np.ndarray]
    report: dict = field(default_factory=dict)

    @property
    def visibility(self) -> np.ndarray:
        """(N,) float64 sky visibility per texel."""
        return self.channels["visibility"]

    @property
    def pages(self) -> np.ndarray:
        """(P, H, W, 4) float32 RGBA lightmap pages, as written to the EXRs."""
        return self.atlas_pages["lightmap"]

    @property
    def page_visibility(self) -> np.ndarray:
        """(P, H, W) float32 dilated visibility (the glTF's occlusion PNG)."""
        return self.atlas_pages["visibility"]


def bake(scene: Scene, config: BakeConfig | None = None, out_dir: str | Path | None = None,
         cache_dir: str | Path | None = None, progress: ProgressCallback | None = None,
         cancel: Callable[[], bool] | None = None, threads: int | None = None) -> BakeResult:
    """Bake the sky-visibility lightmap of a scene in memory.

    Parameters
    ----------
    scene : Scene
        Already in the internal frame (z up, metres): the ``scene`` settings
        (up axis, scale) apply when a file is read (:func:`bake_file`,
        :func:`baker.scene.load_scene`), so ``config.scene`` must match what
        the scene was read with.
    config : BakeConfig or mapping, optional
        Defaults to ``BakeConfig()``; a nested mapping of sections (as in a
        YAML file) is validated into one.
    out_dir : path-like, optional
        When given, the export stage writes ``<stem>.lightmap.<page>.<digest>.exr``,
        ``<stem>.glb`` and ``<stem>.bake.json`` there, all at once
        (:mod:`baker.publish`); names held by files baker did not write are
        refused before any work.
    cache_dir : path-like, optional
        Unwrap cache folder; None disables caching.
    progress : callable, optional
        Receives a :class:`StageEvent` at the start and end of each stage
        and as long stages advance.
    cancel : callable, optional
        Returns True to stop the bake; checked between stages and as long
        stages advance.  A cancelled bake raises :class:`BakeCancelled` and
        writes nothing.
    threads : int, optional
        Threads for the numba kernels and Embree; None uses every core.
    """
    config = _as_config(config)
    if config.shading.method == "auto" and config.rays.max_distance is not None:
        raise BakerError("method auto weighs the horizon search, which bakes sky visibility; "
                         "rays.max_distance (ambient occlusion) needs method embree")
    read_with = scene.read_with or SceneOptions()
    if read_with != config.scene:
        raise BakerError(f"{scene.name}: the scene was read with {read_with}, but the "
                         f"config says {config.scene}; read it with the config's "
                         "scene settings (bake_file does)")
    world = [inst.world_vertices() for inst in scene.instances]
    points = np.concatenate(world)
    reach = float(np.abs(points).max()) if np.isfinite(points).all() else np.inf
    if reach > MAX_COORDINATE:
        raise BakerError(f"{scene.name}: the scene reaches {reach:.3g} m from the origin "
                         f"(more than {MAX_COORDINATE:.0e} m), beyond the precision the bake "
                         "keeps; check scene.scale and the nodes' transforms")
    lo, hi = points.min(axis=0), points.max(axis=0)
    stages.check_memory(scene, world, lo, hi, config)
    if out_dir is not None:
        refuse_foreign_outputs(out_dir, scene.name, output_patterns(scene.name))
    work = stages.Work(scene=scene, config=config,
                       cache_dir=None if cache_dir is None else Path(cache_dir),
                       threads=threads, world=world, lo=lo, hi=hi,
                       centre=(lo + hi) / 2)  # all later geometry is relative to this
    plan = [stage for stage in STAGES if stage.applies(work)]
    count = len(plan) + (out_dir is not None)
    runner = _Runner(progress, cancel, count)
    with _numba_threads(threads):
        for stage in plan:
            vars(work).update(runner.run(stage.name, lambda advance: stage.run(work, advance)))
    # the config as baked: method auto's choice, not auto
    result = BakeResult(scene=scene, config=work.config, atlas=work.atlas, texels=work.texels,
                        centre=work.centre, buffer=work.buffer, channels=work.channels,
                        covered=work.covered, inside=work.inside,
                        instance=work.face_instance[work.texels.face],
                        atlas_pages=work.pages)
    if out_dir is None:
        result.report = bake_report(result, work, runner.seconds)
        return result
    with Publication(out_dir, scene.name, publication_patterns(scene.name)) as publication:
        files = runner.run("export", lambda advance: write_outputs(result, publication))
        result.report = bake_report(result, work, runner.seconds, files)
        write_report(publication, result.report)
        publication.commit()
    return result


def bake_file(path: str | Path | None, config: BakeConfig | None = None,
              out_dir: str | Path | None = None, **options) -> BakeResult:
    """Bake a scene file (the built-in demo when ``path`` is None).

    What the command line does for one scene: reads it with the config's
    scene settings, checks the output folder before any work, bakes and
    publishes.  ``options`` are those of :func:`bake`.
    """
    config = _as_config(config)
    scene = read_scene(path, config)
    if out_dir is not None:
        check_output_folder(out_dir)
        check_key(scene.name, path)
        # a file baker did not write is refused as such first (bake checks again)
        refuse_foreign_outputs(out_dir, scene.name, output_patterns(scene.name))
        refuse_own_input(path, Path(out_dir) / f"{scene.name}.glb")
    return bake(scene, config, out_dir=out_dir, **options)


def refuse_own_input(path: str | Path | None, output: Path) -> None:
    """Refuse an output that is the scene file being baked (a baked GLB re-baked into
    its own folder would replace the input it is read from)."""
    if path is not None and output.exists() and os.path.samefile(path, output):
        raise BakerError(f"{output}: the output would replace the scene being baked; "
                         f"bake into another folder {ANOTHER_FOLDER}")


def read_scene(path: str | Path | None, config: BakeConfig) -> Scene:
    """The scene file read with the config's scene settings; the demo when None."""
    from .scene import load_scene
    from .shapes import demo_scene

    if path is None:
        return demo_scene()
    return load_scene(path, config.scene.up_axis, config.scene.scale)


def check_output_folder(out_dir: str | Path) -> None:
    """Refuse an output folder that cannot be created or written, before any work.

    The folder is checked, not created: it appears when a result is published.
    """
    import tempfile

    out = Path(out_dir)
    if not str(out_dir).strip():
        raise BakerError("-o '': the output folder is empty; name one (-o . for the "
                         "current folder)")
    if out.is_symlink() and not out.exists():
        raise BakerError(f"{out}: a link to {os.readlink(out)}, which does not exist; create "
                         f"that folder or choose another {ANOTHER_FOLDER}")
    existing = next(p for p in (out, *out.absolute().parents) if p.exists())
    if not existing.is_dir():
        raise BakerError(f"{out}: cannot create the output folder ({existing} is a file); "
                         f"choose another {ANOTHER_FOLDER}")
    try:  # a real probe: permission bits say nothing to root or on a read-only mount
        tempfile.TemporaryDirectory(dir=existing, prefix=".baker-probe-").cleanup()
    except OSError:
        raise BakerError(f"{out}: the output folder is not writable; choose another "
                         f"{ANOTHER_FOLDER}") from None


def _as_config(config) -> BakeConfig:
    """A BakeConfig, from one or from a nested mapping (as YAML gives)."""
    if config is None:
        return BakeConfig()
    if isinstance(config, BakeConfig):
        return config
    if isinstance(config, Mapping):
        return config_from_dict(config)
    raise TypeError(f"config must be a BakeConfig or a mapping of sections, not "
                    f"{type(config).__name__}")


class _Runner:
    """Runs stages one after another: times them, reports progress, checks for cancel."""

    def __init__(self, callback: ProgressCallback | None, cancel, count: int):
        self.callback = callback or (lambda event: None)
        self.cancel = cancel or (lambda: False)
        self.count = count
        self.seconds: dict[str, float] = {}

    def run(self, name: str, body):
        self._check(name)
        index = len(self.seconds) + 1

        def advance(done, total):
            self._check(name)
            self.callback(StageEvent(name, "progress", done, total, index=index,
                                     count=self.count))

        self.callback(StageEvent(name, "start", index=index, count=self.count))
        start = time.perf_counter()
        added = body(advance)
        self.seconds[name] = time.perf_counter() - start
        self.callback(StageEvent(name, "end", seconds=self.seconds[name], index=index,
                                 count=self.count))
        return added

    def _check(self, name: str) -> None:
        if self.cancel():
            raise BakeCancelled(f"cancelled at stage '{name}'")


@contextlib.contextmanager
def _numba_threads(threads: int | None):
    """Limit numba's parallel kernels to ``threads`` in this thread (numba's setting
    is per calling thread), restoring the previous count after."""
    if threads is None:
        yield
        return
    previous = numba.get_num_threads()
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(previous)
