"""What each bake setting costs and buys on one scene (``baker tradeoff``).

A sweep bakes the scene at every point of a grid of settings and measures
each bake against one reference bake of the same texels (Embree at
:data:`REFERENCE_SAMPLES` rays per texel unless the user names another):
seconds per stage, peak memory, and the error overall and per texel group
as ``baker compare`` splits it.  The points that no other point beats on
both time and RMSE are the Pareto front, the settings worth choosing.  The
reference is cached by the scene's content and its settings, so a second
sweep of the same scene does not bake it again.

A grid is a list of series; each series names settings, each a value or a
list of values, and bakes every combination of them over the base config::

    - {method: horizon, directions: [4, 8, 16, 32, 64, 128]}
    - {method: embree, samples: [4, 16, 64, 256, 1024]}
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .compare import error_groups
from .config import (BakeConfig, SceneOptions, apply_overrides, config_from_dict,
                     differing_section)
from .errors import BakerError, ConfigError
from .memory import added_peak_mb, reset_peak
from .pipeline import bake, check_output_folder, read_scene
from .publish import Publication, refuse_foreign_outputs
from .scene import Scene

#: rays per texel of the default reference bake
REFERENCE_SAMPLES = 4096

#: seed of the default reference's rays: not the bakes' default 0, so that its noise is
#: independent of the Embree points it judges (they would share Hammersley shifts)
REFERENCE_SEED = 1

#: sections the sweep may not change: texels and sky are judged against the reference's
SHARED_SECTIONS = ("scene", "atlas", "sky")

#: version of the cached reference's format and meaning (2: rays from baker.rays.surface_points)
REFERENCE_CACHE_VERSION = "2"

#: the settings a reference's visibility depends on, by its method (not the output's,
#: the estimate's or the quality target's), which key its cache entry
REFERENCE_SECTIONS = {"embree": ("scene", "shading", "atlas", "rays", "sky"),
                      "horizon": ("scene", "shading", "atlas", "horizon", "sky")}

#: the error columns of the tables, in :func:`baker.compare.error_stats`'s names
ERROR_COLUMNS = ("rmse", "mean_abs", "p95_abs", "max_abs", "mean")

#: the columns of a bake's own error estimate in the CSV (``estimated_rmse``, ...)
ESTIMATE_COLUMNS = ("rmse", "rmse_low", "rmse_high")

#: colours of the plot, one per method
METHOD_COLOURS = {"horizon": "#1f77b4", "hybrid": "#2ca02c", "embree": "#d62728"}


@dataclass(frozen=True)
class SweepPoint:
    """One bake of a sweep: ``settings`` (``{'key' or 'section.key': value}``)
    over the base config, validated into ``config``."""

    settings: dict
    config: BakeConfig

    @property
    def label(self) -> str:
        return " ".join(f"{key}={_show(value)}" for key, value in self.settings.items())


@dataclass(frozen=True)
class PointDone:
    """Progress of a sweep: point ``index`` (1-based, 0 for the reference) of
    ``count`` finished with ``row`` (see :func:`sweep`)."""

    index: int
    count: int
    row: dict


def default_grid(base: BakeConfig) -> list[dict]:
    """The grid ``baker tradeoff`` sweeps when the user names none.

    Horizon: directions 4 to 128 at the base cell; cells of half and twice
    the base cell, and a near field of none (the seed paper's columns) and of
    20 cells, at 16 and 32 directions.  Hybrid: 16 to 256 rays per covered
    texel.  Embree: 4 to 1024 rays per texel.
    """
    cell = base.horizon.cell_size or 1.0 / base.atlas.texels_per_unit
    return [
        {"method": "horizon", "directions": [4, 8, 16, 24, 32, 48, 64, 128]},
        {"method": "horizon", "directions": [16, 32], "cell_size": [cell / 2, cell * 2]},
        {"method": "horizon", "directions": [16, 32], "near_field": [0.0, 20 * cell]},
        {"method": "hybrid", "samples": [16, 64, 256]},
        {"method": "embree", "samples": [4, 16, 64, 256, 1024]},
    ]


def grid_points(grid: Sequence[Mapping[str, Any]], base: BakeConfig,
                source: str = "grid", places: Sequence[str] = ()) -> list[SweepPoint]:
    """Every combination of every series of ``grid`` over ``base``, validated.

    ``places`` may say where each series is written (``file:line:column``), for
    the error messages.

    Combinations repeated across series, or differing only in settings their method
    does not read (``directions`` for Embree, ``samples`` for the horizon search),
    are baked once.  Raises
    :class:`ConfigError` naming ``source`` and the series for a malformed
    series, an invalid setting, or one that changes the texels or the sky
    the reference judges (:data:`SHARED_SECTIONS`).
    """
    if not isinstance(grid, Sequence) or isinstance(grid, str) or not grid:
        raise ConfigError(f"{source}: a grid is a non-empty list of series, e.g. "
                          "[{method: horizon, directions: [8, 16, 32]}]")
    base_data = base.to_dict()
    points, seen = [], set()
    for number, series in enumerate(grid, 1):
        where = (f"{places[number - 1]}: series {number}" if number <= len(places)
                 else f"{source}: series {number}")
        if not isinstance(series, Mapping) or not series:
            raise ConfigError(f"{where}: expected a mapping of settings to values or lists "
                              "of values, e.g. {method: embree, samples: [16, 64]}")
        axes = []
        for key, values in series.items():
            values = list(values) if isinstance(values, (list, tuple)) else [values]
            if not values:
                raise ConfigError(f"{where}: {key} has no values; give one or more")
            axes.append((str(key), values))
        for combination in itertools.product(*(values for _, values in axes)):
            settings = dict(zip((key for key, _ in axes), combination))
            data = apply_overrides(base_data, settings, where)
            config = config_from_dict(data, where)
            section = differing_section(config, base, SHARED_SECTIONS)
            if section:
                raise ConfigError(f"{where}: changes '{section}' settings, which every "
                                  "point shares with the reference; sweep other settings "
                                  "and give these with --set")
            identity = _bake_identity(config)
            if identity not in seen:
                seen.add(identity)
                points.append(SweepPoint(settings, config))
    return points


def reference_config(base: BakeConfig, settings: Mapping[str, Any] | None = None,
                     source: str = "--reference-set") -> BakeConfig:
    """The reference bake: Embree at :data:`REFERENCE_SAMPLES` with seed
    :data:`REFERENCE_SEED` over ``base``, then ``settings``."""
    overrides = {"method": "embree", "samples": REFERENCE_SAMPLES, "seed": REFERENCE_SEED,
                 **(settings or {})}
    config = config_from_dict(apply_overrides(base.to_dict(), overrides, source), source)
    section = differing_section(config, base, SHARED_SECTIONS)
    if section:
        raise ConfigError(f"{source}: changes '{section}' settings, which the reference "
                          "shares with every point; give them with --set")
    return config


def pareto_front(seconds: np.ndarray, error: np.ndarray) -> np.ndarray:
    """(N,) bool: points no other point dominates (as fast or faster and as accurate or
    more, strictly better in one).  Points with an unknown (NaN) error are never on it."""
    seconds, error = np.asarray(seconds, float), np.asarray(error, float)
    front = np.isfinite(error)
    for n in np.flatnonzero(front):
        better_or_equal = (seconds <= seconds[n]) & (error <= error[n])
        strictly = (seconds < seconds[n]) | (error < error[n])
        front[n] = not np.any(better_or_equal & strictly)
    return front


def sweep(scene: Scene, points: Sequence[SweepPoint], reference: BakeConfig,
          cache_dir: str | Path | None = None, progress: Callable | None = None,
          cancel: Callable[[], bool] | None = None, threads: int | None = None,
          repeat: int = 1) -> dict:
    """Bake ``scene`` at every point and measure it against the ``reference`` bake.

    Before the first point each method of the grid bakes the small built-in
    demo once, so that no point's time includes loading compiled kernels.

    Parameters
    ----------
    scene : Scene
    points : sequence of SweepPoint
        All with the reference's scene, atlas and sky settings.
    reference : BakeConfig
    cache_dir : path-like, optional
        Unwrap cache, and where the reference's visibility is kept
        (``reference/<digest>.npz``); None bakes the reference every time.
    progress : callable(label, event), optional
        ``event`` is a :class:`baker.pipeline.StageEvent` of the bake
        ``label`` ('reference' or a point's label), or a :class:`PointDone`.
    cancel, threads
        As :func:`baker.pipeline.bake`.
    repeat : int
        Bakes per point; its times are those of the fastest (the results of
        a bake are the same every time).

    Returns
    -------
    dict
        ``scene``, ``reference`` (settings, seconds, whether it came from the
        cache, texels compared) and ``points``: one row per point with its
        ``label``, ``method``, ``settings``, ``seconds`` (total of the
        stages), ``stage_seconds``, ``peak_memory_mb`` (resident memory the
        bake added at its peak; None where the system cannot say),
        ``errors`` (:func:`baker.compare.error_groups` of bake - reference),
        ``estimated`` (the bake's own error estimate, ``error_estimate.overall``
        of its report; None for Embree) and ``pareto`` (on the front of
        seconds against overall RMSE).
    """
    def bake_one(label, config):
        return bake(scene, config, cache_dir=cache_dir, threads=threads, cancel=cancel,
                    progress=None if progress is None
                    else (lambda event: progress(label, event)))

    ref = cached_reference(scene, reference, cache_dir, lambda: bake_one("reference",
                                                                          reference))
    if progress is not None:
        progress("reference", PointDone(0, len(points), {"seconds": ref["seconds"],
                                                         "cached": ref["cached"]}))
    _warm_up(points, cancel, threads)
    rows = []
    for number, point in enumerate(points, 1):
        before = reset_peak()
        result = bake_one(point.label, point.config)
        peak_mb = added_peak_mb(before)
        for _ in range(repeat - 1):
            again = bake_one(point.label, point.config)
            if sum(again.report["seconds"].values()) < sum(result.report["seconds"].values()):
                result = again
        keys = texel_keys(result)
        if not np.array_equal(keys, ref["keys"]):
            if not ref["cached"]:
                raise BakerError(f"{point.label}: its bake has other texels than the "
                                 "reference's; the two must share scene and atlas settings")
            # a cache entry of another atlas (an older unwrap): bake the reference again
            ref = cached_reference(scene, reference, cache_dir,
                                    lambda: bake_one("reference", reference), refresh=True)
        valid = ~(ref["inside"] | result.inside)
        difference = result.visibility - ref["visibility"]
        stage_seconds = {k: float(v) for k, v in result.report["seconds"].items()}
        row = {
            "index": number,
            "label": point.label,
            "method": point.config.shading.method,
            "settings": dict(point.settings),
            "seconds": float(sum(stage_seconds.values())),
            "stage_seconds": stage_seconds,
            "peak_memory_mb": peak_mb,
            "errors": error_groups(difference, valid, result.covered, result.instance,
                                   [inst.name for inst in scene.instances]),
            # what the bake's own error estimate said (none for Embree), to hold against it
            "estimated": result.report["error_estimate"].get("overall"),
        }
        rows.append(row)
        if progress is not None:
            progress(point.label, PointDone(number, len(points), row))
    front = pareto_front([r["seconds"] for r in rows],
                         [r["errors"]["overall"].get("rmse", np.nan) for r in rows])
    for row, on_front in zip(rows, front):
        row["pareto"] = bool(on_front)
    return {
        "scene": scene.name,
        "reference": {"settings": reference.to_dict(), "seconds": ref["seconds"],
                      "cached": ref["cached"], "texels": int(len(ref["keys"])),
                      "inside_geometry": int(ref["inside"].sum())},
        "points": rows,
    }


def tradeoff_file(path: str | Path | None, base: BakeConfig, out_dir: str | Path,
                  grid: Sequence[Mapping[str, Any]] | None = None,
                  reference: BakeConfig | None = None, grid_source: str = "grid",
                  grid_places: Sequence[str] = (), **options) -> dict:
    """What ``baker tradeoff`` does: sweep a scene file and publish the tables and plot.

    Parameters
    ----------
    path : path-like or None
        Scene file; None sweeps the built-in demo.
    base : BakeConfig
        Every setting the grid does not name.
    out_dir : path-like
        Gets ``<stem>.tradeoff.json``, ``.csv``, ``.md`` and ``.png``.
    grid : list of series, optional
        Default :func:`default_grid`.
    reference : BakeConfig, optional
        Default :func:`reference_config` of ``base``.
    grid_source, grid_places
        Where the grid came from, and each series' ``file:line:column``
        (:func:`grid_points`), for the error messages.
    options
        Passed to :func:`sweep` (cache_dir, progress, cancel, threads).

    Returns
    -------
    dict, the summary of :func:`sweep` with ``files`` (the names written).
    """
    points = grid_points(default_grid(base) if grid is None else grid, base, grid_source,
                         grid_places)
    reference = reference_config(base) if reference is None else reference
    section = differing_section(reference, base, SHARED_SECTIONS)
    if section:
        raise ConfigError(f"tradeoff: the reference differs in '{section}' settings from "
                          "the bakes it judges; give both the same")
    scene = read_scene(path, base)
    check_output_folder(out_dir)
    refuse_foreign_outputs(out_dir, scene.name, tradeoff_patterns(scene.name), kind="tradeoff")
    summary = sweep(scene, points, reference, **options)
    return write_tradeoff(summary, out_dir)


def tradeoff_patterns(stem: str) -> list[str]:
    """Regular expressions of the names :func:`write_tradeoff` gives."""
    import re

    return [re.escape(f"{stem}.tradeoff.{ext}") for ext in ("json", "csv", "md", "png")]


def write_tradeoff(summary: dict, out_dir: str | Path) -> dict:
    """Publish ``<stem>.tradeoff.json`` (the switch), ``.csv``, ``.md`` and, with
    matplotlib installed, ``.png``; return the summary with ``files``."""
    stem = summary["scene"]
    names = {kind: f"{stem}.tradeoff.{kind}" for kind in ("json", "csv", "md")}
    picture = plot_png(summary)
    if picture is not None:
        names["png"] = f"{stem}.tradeoff.png"
    summary = dict(summary, files=names)
    with Publication(out_dir, stem, tradeoff_patterns(stem), kind="tradeoff") as publication:
        publication.path(names["json"]).write_text(json.dumps(summary, indent=2) + "\n")
        publication.path(names["csv"]).write_text(csv_table(summary))
        publication.path(names["md"]).write_text(markdown_summary(summary))
        if picture is not None:
            publication.path(names["png"]).write_bytes(picture)
        publication.commit()
    return summary


def _group_columns(summary: dict) -> list[tuple[str, str]]:
    """(column prefix, group path) of every texel group the rows have errors for."""
    first = summary["points"][0]["errors"] if summary["points"] else {}
    groups = [("all", "overall"), ("height_field", "height_field"), ("covered", "covered")]
    groups += [(f"mesh:{name}", f"meshes/{name}") for name in first.get("meshes", {})]
    return groups


def _group(errors: dict, path: str) -> dict:
    head, _, name = path.partition("/")
    return errors[head][name] if name else errors[head]


def csv_table(summary: dict) -> str:
    """One CSV row per point: settings, seconds per stage and in total, peak memory, and
    texels and each error column per texel group (``all_rmse``, ``covered_p95_abs``, ...)."""
    rows = summary["points"]
    # the method has its own column
    setting_keys = list(dict.fromkeys(k for r in rows for k in r["settings"] if k != "method"))
    stage_keys = list(dict.fromkeys(k for r in rows for k in r["stage_seconds"]))
    groups = _group_columns(summary)
    header = (["index", "label", "method", *setting_keys, "seconds", "pareto", "peak_memory_mb",
               *(f"seconds_{s.replace(' ', '_')}" for s in stage_keys),
               *(f"estimated_{c}" for c in ESTIMATE_COLUMNS)]
              + [f"{prefix}_{column}" for prefix, _ in groups
                 for column in ("texels", *ERROR_COLUMNS)])
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    for r in rows:
        line = [r["index"], r["label"], r["method"],
                *(r["settings"].get(k, "") for k in setting_keys), _num(r["seconds"]),
                int(r["pareto"]), _num(r["peak_memory_mb"]),
                *(_num(r["stage_seconds"].get(s)) for s in stage_keys),
                *(_num((r["estimated"] or {}).get(c)) for c in ESTIMATE_COLUMNS)]
        for _, path in groups:
            stats = _group(r["errors"], path)
            line += [stats["texels"], *(_num(stats.get(c)) for c in ERROR_COLUMNS)]
        writer.writerow(line)
    return out.getvalue()


def markdown_summary(summary: dict) -> str:
    """The sweep for a reader: the reference, the Pareto front, then every point."""
    ref = summary["reference"]
    rays = ref["settings"]["rays"]
    lines = [f"# Speed against accuracy: {summary['scene']}", "",
             f"Reference: {ref['settings']['shading']['method']} bake, {rays['samples']} rays "
             f"per texel (seed {rays['seed']}), {ref['seconds']:.1f} s"
             f"{' (from the cache)' if ref['cached'] else ''}; {ref['texels']} texels, "
             f"{ref['inside_geometry']} inside geometry left out.  Errors are bake - reference "
             "over the texels both see; seconds are the bake's stages summed.", ""]
    table_head = ["| point | seconds | peak MiB | RMSE | mean abs | p95 abs | max abs | "
                  "covered RMSE |", "|---|---:|---:|---:|---:|---:|---:|---:|"]

    def line(r):
        e, c = r["errors"]["overall"], r["errors"]["covered"]
        return (f"| {r['label']} | {r['seconds']:.2f} | {_fixed(r['peak_memory_mb'], 0)} | "
                f"{_fixed(e.get('rmse'))} | {_fixed(e.get('mean_abs'))} | "
                f"{_fixed(e.get('p95_abs'))} | {_fixed(e.get('max_abs'))} | "
                f"{_fixed(c.get('rmse'))} |")

    front = sorted((r for r in summary["points"] if r["pareto"]), key=lambda r: r["seconds"])
    lines += ["## Pareto front (no other point is both faster and more accurate)", "",
              *table_head, *map(line, front), "", "## Every point", "", *table_head,
              *map(line, summary["points"]), ""]
    return "\n".join(lines)


def plot_png(summary: dict) -> bytes | None:
    """PNG bytes of overall RMSE against seconds, log-log, one colour per method, the
    Pareto front joined and ringed; None when matplotlib is not installed."""
    try:
        import matplotlib
    except ImportError:
        return None
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    rows = [r for r in summary["points"] if r["errors"]["overall"].get("rmse", 0) > 0]
    figure, axes = plt.subplots(figsize=(8, 5.5), dpi=110)
    try:
        for method in dict.fromkeys(r["method"] for r in rows):
            mine = [r for r in rows if r["method"] == method]
            axes.scatter([r["seconds"] for r in mine],
                         [r["errors"]["overall"]["rmse"] for r in mine], s=28, label=method,
                         color=METHOD_COLOURS.get(method), zorder=3)
        front = sorted((r for r in rows if r["pareto"]), key=lambda r: r["seconds"])
        if front:
            xs = [r["seconds"] for r in front]
            ys = [r["errors"]["overall"]["rmse"] for r in front]
            axes.plot(xs, ys, color="black", linewidth=1, zorder=2, drawstyle="steps-post",
                      label="Pareto front")
            axes.scatter(xs, ys, s=110, facecolors="none", edgecolors="black", zorder=4)
            for r in front:
                axes.annotate(r["label"].replace("method=", ""),
                              (r["seconds"], r["errors"]["overall"]["rmse"]),
                              textcoords="offset points", xytext=(6, 4), fontsize=7)
        if rows:
            axes.set_xscale("log")
            axes.set_yscale("log")
        axes.set_xlabel("bake time (s, stages summed)")
        axes.set_ylabel("RMSE against the reference")
        rays = summary["reference"]["settings"]["rays"]["samples"]
        axes.set_title(f"{summary['scene']}: error against time "
                       f"(reference: Embree, {rays} rays)")
        axes.margins(x=0.25, y=0.15)  # room for the front's labels
        axes.grid(True, which="both", alpha=0.3)
        axes.legend(loc="best", fontsize=8)
        buffer = io.BytesIO()
        figure.tight_layout()
        figure.savefig(buffer, format="png", metadata={"Software": "baker"})
    finally:
        plt.close(figure)
    return buffer.getvalue()


def _warm_up(points: Sequence[SweepPoint], cancel, threads) -> None:
    """Bake the built-in demo once per method of ``points``, at one texel per metre:
    the kernels each method calls are loaded before any point is timed."""
    from .config import AtlasOptions
    from .shapes import demo_scene

    demo = demo_scene()
    for method in dict.fromkeys(p.config.shading.method for p in points):
        config = next(p.config for p in points if p.config.shading.method == method)
        bake(demo, dataclasses.replace(config, atlas=AtlasOptions(texels_per_unit=1.0),
                                       scene=SceneOptions()), cancel=cancel, threads=threads)


def cached_reference(scene: Scene, config: BakeConfig, cache_dir, bake_reference,
                      refresh: bool = False) -> dict:
    """The reference's texel keys, visibility and inside flags, from the cache when an
    entry for this scene content and these settings is there (and ``refresh`` is
    not asked), else baked and stored."""
    path = None
    if cache_dir is not None:
        path = Path(cache_dir) / "reference" / f"{_reference_digest(scene, config)}.npz"
        if path.is_file() and not refresh:
            try:
                with np.load(path) as stored:
                    return {"keys": stored["keys"], "visibility": stored["visibility"],
                            "inside": stored["inside"], "seconds": float(stored["seconds"]),
                            "cached": True}
            except (OSError, KeyError, ValueError):
                pass  # a damaged entry is baked again
    result = bake_reference()
    ref = {"keys": texel_keys(result), "visibility": result.visibility,
           "inside": result.inside, "seconds": float(sum(result.report["seconds"].values())),
           "cached": False}
    if path is not None:
        from .atomic import write_bytes_atomic

        buffer = io.BytesIO()
        np.savez(buffer, keys=ref["keys"], visibility=ref["visibility"], inside=ref["inside"],
                 seconds=ref["seconds"])
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, buffer.getvalue())
    return ref


def _reference_digest(scene: Scene, config: BakeConfig) -> str:
    """Hash of what the reference's visibility depends on: the scene's geometry and
    placement, and the settings of :data:`REFERENCE_SECTIONS` (every section that
    shapes the visibility, for the hybrid and auto)."""
    digest = hashlib.sha256(REFERENCE_CACHE_VERSION.encode())
    sections = REFERENCE_SECTIONS.get(config.shading.method,
                                      ("scene", "shading", "atlas", "horizon", "rays", "sky"))
    settings = {k: v for k, v in config.to_dict().items() if k in sections}
    digest.update(json.dumps(settings, sort_keys=True).encode())
    for inst in scene.instances:
        digest.update(inst.name.encode() + b"\0")
        for array in (inst.vertices, inst.faces, inst.to_world, inst.uv1):
            if array is not None:
                array = np.ascontiguousarray(array)
                digest.update(f"{array.dtype}{array.shape}".encode())
                digest.update(array.tobytes())
    return digest.hexdigest()[:32]


#: the section a method does not read: its settings there change nothing it bakes
UNUSED_SECTION = {"embree": "horizon", "horizon": "rays"}


def _bake_identity(config: BakeConfig) -> str:
    """What a bake of ``config`` bakes: its settings but those its method does not read
    (an Embree bake's directions), so that bakes differing only there are one point."""
    settings = config.to_dict()
    settings.pop(UNUSED_SECTION.get(config.shading.method, ""), None)
    return json.dumps(settings, sort_keys=True)


def texel_keys(result) -> np.ndarray:
    """(N, 3) int32 page, column and row of every texel: what identifies a bake's texels."""
    t = result.texels
    return np.column_stack([t.page, t.x, t.y]).astype(np.int32)


def _show(value) -> str:
    """A setting's value as YAML and ``--set`` write it."""
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _num(value) -> str:
    return "" if value is None else f"{value:.6g}"


def _fixed(value, digits: int = 4) -> str:
    return "-" if value is None else f"{value:.{digits}f}"
