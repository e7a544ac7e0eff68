"""Texel-by-texel comparison of two bakes of one scene (``baker compare``).

The usual pair is the horizon search against the Embree ray bake: the error
of the fast method on the user's own scene, overall, per mesh, and split into
height-field texels (the buffer models their sky) and covered texels (it
cannot: eaves, arches, undersides).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from .config import BakeConfig, differing_section
from .errors import BakerError, ConfigError
from .export import output_patterns
from .images import encode_png, write_exr
from .pipeline import BakeResult, bake, check_output_folder, read_scene
from .publish import Publication, content_pattern, refuse_foreign_outputs


def error_stats(difference: np.ndarray) -> dict:
    """Summary of signed differences (b - a): mean, mean |d|, RMSE, p95 |d|, max |d|."""
    if len(difference) == 0:
        return {"texels": 0}
    magnitude = np.abs(difference)
    return {"texels": int(len(difference)), "mean": float(difference.mean()),
            "mean_abs": float(magnitude.mean()), "rmse": float(np.sqrt((difference**2).mean())),
            "p95_abs": float(np.percentile(magnitude, 95)), "max_abs": float(magnitude.max())}


def compared_texels(a: BakeResult, b: BakeResult) -> np.ndarray:
    """(N,) bool: texels both bakes can see; inside geometry (by either's rays) they never are."""
    return ~(a.inside | b.inside)


def compare_file(path: str | Path | None, config: BakeConfig, against: BakeConfig,
                 out_dir: str | Path, progress=None, **options) -> dict:
    """What ``baker compare`` does: bake a scene file two ways and compare them.

    Both bakes and the comparison are published under ``out_dir``: the bakes
    in ``out_dir/<label>/`` (labels: the two methods, or ``a`` and ``b``),
    the difference pages and ``<stem>.compare.json`` beside them.

    Parameters
    ----------
    path : path-like or None
        Scene file; None bakes the built-in demo.
    config, against : BakeConfig
        The two bakes; they must share the ``scene`` and ``atlas`` settings.
    out_dir : path-like
    progress : callable(label, StageEvent), optional
    options
        Passed to :func:`baker.pipeline.bake` (cache_dir, cancel, threads).

    Returns
    -------
    dict, the comparison summary (:func:`compare_bakes` with the file names).
    """
    section = differing_section(config, against, ("scene", "atlas"))
    if section:
        raise ConfigError(f"compare: the two bakes differ in '{section}' settings, so their "
                          "texels would differ; compare bakes of one scene and atlas")
    scene = read_scene(path, config)
    check_output_folder(out_dir)
    out = Path(out_dir)
    labels = (config.shading.method, against.shading.method)
    if labels[0] == labels[1]:
        labels = ("a", "b")
    # every output of both bakes and of the comparison, checked before any work
    refuse_foreign_outputs(out, scene.name, comparison_patterns(scene.name), kind="compare")
    for label in labels:
        refuse_foreign_outputs(out / label, scene.name, output_patterns(scene.name))
    results = []
    for label, cfg in zip(labels, (config, against)):
        results.append(bake(scene, cfg, out_dir=out / label, progress=None if progress is None
                            else (lambda event, label=label: progress(label, event)),
                            **options))
    summary = write_comparison(*results, compare_bakes(*results, labels), out)
    return dict(summary, reports=[r.report for r in results])


def compare_bakes(a: BakeResult, b: BakeResult, labels: tuple[str, str] = ("a", "b"),
                  channel: str = "visibility") -> dict:
    """Compare one result channel of two bakes of the same texels.

    Returns
    -------
    dict
        ``labels``, ``channel``, ``seconds`` (total of each bake), and
        ``errors`` of b - a:
        ``overall``, ``height_field``, ``covered`` and ``meshes`` (per instance
        name), each as :func:`error_stats`.

    Raises
    ------
    BakerError
        When the bakes' texels differ (their atlas settings differ).
    """
    ta, tb = a.texels, b.texels
    if len(ta) != len(tb) or not (np.array_equal(ta.page, tb.page) and
                                  np.array_equal(ta.x, tb.x) and np.array_equal(ta.y, tb.y)):
        raise BakerError("compare: the two bakes have different lightmap texels; give both "
                         "the same scene and atlas settings")
    difference = b.channels[channel] - a.channels[channel]
    valid = compared_texels(a, b)
    return {
        "labels": list(labels),
        "channel": channel,
        "methods": [a.config.shading.method, b.config.shading.method],
        "seconds": {labels[0]: float(sum(a.report["seconds"].values())),
                    labels[1]: float(sum(b.report["seconds"].values()))},
        "excluded_inside_geometry": int((~valid).sum()),
        "errors": error_groups(difference, valid, a.covered, a.instance,
                               [inst.name for inst in a.scene.instances]),
    }


def error_groups(difference: np.ndarray, valid: np.ndarray, covered: np.ndarray,
                 instance: np.ndarray, names: list[str]) -> dict:
    """:func:`error_stats` of the texels ``valid`` selects, overall and per group.

    Parameters
    ----------
    difference : (N,) float64, b - a per texel
    valid, covered : (N,) bool
        Texels compared; texels with geometry straight above them.
    instance : (N,) int, each texel's index into ``names``
    names : list of str, the mesh instances' names

    Returns
    -------
    dict with ``overall``, ``height_field`` (not covered), ``covered`` and
    ``meshes`` (name -> stats).
    """
    return {
        "overall": error_stats(difference[valid]),
        "height_field": error_stats(difference[valid & ~covered]),
        "covered": error_stats(difference[valid & covered]),
        "meshes": {name: error_stats(difference[valid & (instance == i)])
                   for i, name in enumerate(names)},
    }


def difference_pages(a: BakeResult, b: BakeResult, channel: str = "visibility") -> np.ndarray:
    """(P, H, W, 4) float32: RGB = b - a of a channel on compared texels, A = 1 there."""
    t = a.texels
    valid = compared_texels(a, b)
    pages = np.zeros(a.pages.shape, np.float32)
    difference = b.channels[channel] - a.channels[channel]
    pages[t.page[valid], t.y[valid], t.x[valid], :3] = difference[valid, None]
    pages[t.page[valid], t.y[valid], t.x[valid], 3] = 1.0
    return pages


def colour_map(difference: np.ndarray, mask: np.ndarray, limit: float) -> np.ndarray:
    """(H, W, 3) in [0, 1]: blue (b below a) - white (equal) - red (b above a); grey off the mask."""
    s = np.clip(difference / limit, -1.0, 1.0)[..., None]
    white = np.ones(3)
    rgb = np.where(s > 0, white + s * (np.array([0.85, 0.1, 0.1]) - white),
                   white - s * (np.array([0.1, 0.25, 0.85]) - white))
    return np.where(mask[..., None], rgb, 0.5)


def comparison_patterns(stem: str) -> list[str]:
    """Regular expressions for the names :func:`write_comparison` can give."""
    return [content_pattern(re.escape(stem) + r"\.diff\.\d+\.(?:exr|png)"),
            re.escape(f"{stem}.compare.json")]


def write_comparison(a: BakeResult, b: BakeResult, summary: dict, out_dir: str | Path) -> dict:
    """Write ``<stem>.diff.<page>.<digest>.exr`` and ``.png`` and ``<stem>.compare.json``
    (the switch); return names.

    The files are published together (:mod:`baker.publish`).
    """
    stem = a.scene.name
    pages = difference_pages(a, b, summary["channel"])
    errors = np.abs(pages[..., 0][pages[..., 3] > 0])
    # colour range: the 99th percentile of |b - a|, so a few outliers do not wash it out
    limit = max(float(np.percentile(errors, 99)) if len(errors) else 0.0, 1e-3)
    names = {"exr": [], "png": [], "report": f"{stem}.compare.json"}
    with Publication(out_dir, stem, comparison_patterns(stem), kind="compare") as publication:
        # each part is written at once, so the closures see this page
        for page in range(len(pages)):
            header = {"labels": " - ".join(summary["labels"][::-1]), "page": page}
            png = encode_png(colour_map(pages[page, ..., 0], pages[page, ..., 3] > 0, limit))
            names["exr"].append(publication.part(
                f"{stem}.diff.{page}.exr", lambda path: write_exr(path, pages[page], "float",
                                                                   header)))
            names["png"].append(publication.part(f"{stem}.diff.{page}.png",
                                                 lambda path: path.write_bytes(png)))
        summary = dict(summary, colour_limit=limit, files=names)
        publication.path(names["report"]).write_text(json.dumps(summary, indent=2) + "\n")
        publication.commit()
    return summary


def format_table(summary: dict) -> str:
    """The comparison as a readable table (one row per texel group)."""
    la, lb = summary["labels"]
    lines = [f"{lb} - {la} ({la} {summary['seconds'][la]:.2f} s, {lb} "
             f"{summary['seconds'][lb]:.2f} s; {summary['excluded_inside_geometry']} texels "
             "inside geometry left out)",
             f"{'texels':<28} {'count':>9} {'mean':>9} {'mean|d|':>9} {'rmse':>9} "
             f"{'p95|d|':>9} {'max|d|':>9}"]
    errors = summary["errors"]
    rows = [("all", errors["overall"]), ("height field", errors["height_field"]),
            ("covered", errors["covered"])] + [(f"mesh {name}", stats)
                                               for name, stats in errors["meshes"].items()]
    for name, s in rows:
        if s["texels"] == 0:
            lines.append(f"{name[:28]:<28} {0:>9}")
            continue
        lines.append(f"{name[:28]:<28} {s['texels']:>9} {s['mean']:>+9.4f} {s['mean_abs']:>9.4f} "
                     f"{s['rmse']:>9.4f} {s['p95_abs']:>9.4f} {s['max_abs']:>9.4f}")
    return "\n".join(lines)
