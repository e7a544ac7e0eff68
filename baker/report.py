"""The bake report (``<stem>.bake.json``), assembled once from what the stages produced."""

from __future__ import annotations

import numpy as np

from . import __version__


def bake_report(result, work, seconds: dict[str, float], files: dict | None = None) -> dict:
    """The report of a bake.

    Parameters
    ----------
    result : BakeResult
    work : baker.stages.Work
        The finished work (shading paths, texel density).
    seconds : dict of str -> float
        Seconds per stage, in stage order.
    files : dict, optional
        Names of the files written (:func:`baker.export.write_outputs`).

    Returns
    -------
    dict, JSON-ready: settings, seconds per stage, texel counts, atlas, the
    shading paths with their throughput, statistics of every channel overall
    and per mesh.
    """
    texels, atlas, scene = result.texels, result.atlas, result.scene
    report = {
        "baker_version": __version__,
        "scene": scene.name,
        "method": result.config.shading.method,
        "settings": result.config.to_dict(),
        "seconds": dict(seconds),
        "texels": {"baked": len(texels), "covered": int(result.covered.sum()),
                   "covered_in_open_air": int((result.covered & ~result.inside).sum())
                   - work.paths.get("horizon", {}).get("covered_in_solid", 0),
                   "inside_geometry": int(result.inside.sum()),
                   "partial": int((~texels.centre_inside).sum()),
                   "degenerate_faces": texels.degenerate_faces},
        "atlas": {"pages": atlas.pages, "width": atlas.width, "height": atlas.height,
                  "utilization": atlas.utilization, "from_cache": atlas.cached,
                  "cache_problem": atlas.cache_problem,
                  "texels_per_unit_achieved": work.texel_density},
        "paths": _paths(work.paths, seconds),
        "seams": dict(work.seams),
        "error_estimate": dict(work.error),
        # method auto's choice: the candidates weighed, their estimates, and why
        **({"auto": dict(work.choice)} if work.choice else {}),
        "skipped_meshes": list(scene.skipped_meshes),
        "notes": list(scene.notes) + list(work.notes),
    }
    for name, values in result.channels.items():
        report[name] = _stats(values)
    report["meshes"] = {inst.name: _stats(result.visibility[result.instance == i])
                        for i, inst in enumerate(scene.instances)}
    if files is not None:
        report["files"] = files
    return report


def _paths(paths: dict[str, dict], seconds: dict[str, float]) -> dict[str, dict]:
    """Each shading path with its seconds and throughput."""
    out = {}
    if "horizon" in paths:
        info = paths["horizon"]
        out["horizon"] = {"texels": info["texels"], "queries": info["queries"],
                          "bands_joined": info["bands_joined"],
                          "covered_in_solid": info["covered_in_solid"],
                          "seconds": seconds["search"] + seconds["height buffer"],
                          "queries_per_second": info["queries"] / max(seconds["search"], 1e-9),
                          "height_buffer": info["height_buffer"]}
    if "rays" in paths:
        info = paths["rays"]
        out["rays"] = {**info, "seconds": seconds["rays"],
                       "rays_per_second": info["rays"] / seconds["rays"]}
    return out


def _stats(values: np.ndarray) -> dict:
    if len(values) == 0:
        return {"count": 0}
    p = np.percentile(values, [5, 50, 95])
    return {"count": int(len(values)), "mean": float(values.mean()), "min": float(values.min()),
            "p05": float(p[0]), "median": float(p[1]), "p95": float(p[2]),
            "max": float(values.max())}
