"""Export: the EXR pages, the GLB and the report of a bake, written into a publication."""

from __future__ import annotations

import json
import re

from . import __version__
from .publish import Publication, content_pattern


def output_patterns(stem: str) -> list[str]:
    """Regular expressions for every name a bake of ``stem`` writes: ``<stem>.glb``,
    ``<stem>.bake.json`` and ``<stem>.lightmap.<page>.<digest>.exr``, any page count."""
    s = re.escape(stem)
    return [rf"{s}\.glb", rf"{s}\.bake\.json", content_pattern(rf"{s}\.lightmap\.\d+\.exr")]


def publication_patterns(stem: str) -> list[str]:
    """:func:`output_patterns` and the page names of earlier versions of baker
    (``<stem>.lightmap.<page>.exr``, links into the store), which a commit removes."""
    return [*output_patterns(stem), rf"{re.escape(stem)}\.lightmap\.\d+\.exr"]


def write_outputs(result, publication: Publication) -> dict[str, object]:
    """Write the EXR pages and the GLB of a bake into a publication; returns the file names
    (``exr``: the pages' content-named files, ``glb``, ``report``).

    EXR: RGBA (RGB = visibility x sky colour, A = coverage), with the settings
    as ``baker:*`` header attributes.  GLB: the scene with the lightmap UVs
    and each page's visibility as an occlusion PNG.
    """
    from .gltf import write_glb
    from .images import encode_png, write_exr

    stem = result.scene.name
    cfg = result.config
    header = {"version": __version__, "settings": json.dumps(cfg.to_dict(), sort_keys=True),
              "method": cfg.shading.method, "directions": cfg.horizon.directions,
              "search": cfg.horizon.search, "samples": cfg.rays.samples,
              "weighting": cfg.sky.weighting,
              "texels_per_unit": float(cfg.atlas.texels_per_unit)}
    if result.buffer is not None:
        header["cell_size"] = float(result.buffer.cell_size)
    exr = []
    for page in range(result.atlas.pages):  # each part is written at once: the closure sees page
        exr.append(publication.part(f"{stem}.lightmap.{page}.exr", lambda path: write_exr(
            path, result.pages[page], cfg.output.exr_dtype,
            dict(header, page=page, pages=result.atlas.pages))))
    pngs = [encode_png(result.page_visibility[p]) for p in range(result.atlas.pages)]
    write_glb(publication.path(f"{stem}.glb"), result.scene, result.atlas, pngs, exr)
    return {"exr": exr, "glb": f"{stem}.glb", "report": f"{stem}.bake.json"}


def write_report(publication: Publication, report: dict) -> None:
    """Write ``<stem>.bake.json`` into the publication."""
    publication.path(report["files"]["report"]).write_text(json.dumps(report, indent=2) + "\n")
