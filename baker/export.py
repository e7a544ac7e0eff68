"""Export: the EXR pages, the GLB and the report of a bake, written into a publication."""

from __future__ import annotations

import json
import re

from . import __version__
from .publish import Publication


def output_names(stem: str, pages: int) -> dict[str, object]:
    """File names a bake writes into its output folder."""
    return {"exr": [f"{stem}.lightmap.{p}.exr" for p in range(pages)],
            "glb": f"{stem}.glb", "report": f"{stem}.bake.json"}


def output_patterns(stem: str) -> list[str]:
    """Regular expressions for every name :func:`output_names` can give, any page count."""
    names = output_names(stem, 1)
    return [re.escape(names["glb"]), re.escape(names["report"]),
            re.escape(names["exr"][0]).replace(r"\.0\.exr", r"\.\d+\.exr")]


def write_outputs(result, publication: Publication) -> dict[str, object]:
    """Write the EXR pages and the GLB of a bake into a publication; returns the file names.

    EXR: RGBA (RGB = visibility x sky colour, A = coverage), with the settings
    as ``baker:*`` header attributes.  GLB: the scene with the lightmap UVs
    and each page's visibility as an occlusion PNG.
    """
    from .gltf import write_glb
    from .images import encode_png, write_exr

    names = output_names(result.scene.name, result.atlas.pages)
    cfg = result.config
    header = {"version": __version__, "settings": json.dumps(cfg.to_dict(), sort_keys=True),
              "method": cfg.shading.method, "directions": cfg.horizon.directions,
              "search": cfg.horizon.search, "samples": cfg.rays.samples,
              "weighting": cfg.sky.weighting,
              "texels_per_unit": float(cfg.atlas.texels_per_unit)}
    if result.buffer is not None:
        header["cell_size"] = float(result.buffer.cell_size)
    for page, name in enumerate(names["exr"]):
        write_exr(publication.path(name), result.pages[page], cfg.output.exr_dtype,
                  dict(header, page=page, pages=result.atlas.pages))
    pngs = [encode_png(result.page_visibility[p]) for p in range(result.atlas.pages)]
    write_glb(publication.path(names["glb"]), result.scene, result.atlas, pngs, names["exr"])
    return names


def write_report(publication: Publication, report: dict) -> None:
    """Write ``<stem>.bake.json`` into the publication."""
    publication.path(report["files"]["report"]).write_text(json.dumps(report, indent=2) + "\n")
