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
    return [rf"{s}\.glb", rf"{s}\.bake\.json", content_pattern(rf"{s}\.lightmap\.\d+\.exr"),
            rf"{s}\.preview\.png", rf"{s}\.atlas\.png"]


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
    # the GLB's occlusion is the sky's times the materials' own (baker.material_occlusion)
    occlusion = result.page_visibility * result.atlas_pages.get("material_occlusion", 1.0)
    pngs = [encode_png(occlusion[p]) for p in range(result.atlas.pages)]
    glb = publication.path(f"{stem}.glb")
    write_glb(glb, result.scene, result.atlas, pngs, exr)
    files = {"exr": exr, "glb": f"{stem}.glb", "report": f"{stem}.bake.json"}
    if cfg.output.preview:
        files["preview"] = write_previews(glb, lambda name: publication.path(f"{stem}.{name}"))
    return files


def write_previews(glb, path_of) -> list[str]:
    """Write ``preview.png`` (the GLB from :func:`~baker.preview.framing_camera`, lit
    by its lightmap) and ``atlas.png`` (:func:`~baker.preview.contact_sheet`) at
    ``path_of(name)``; returns the names of the files written."""
    from .images import encode_png
    from .preview import (contact_sheet, framing_camera, lightmap_view, read_lightmapped,
                          view_picture)

    lightmapped = read_lightmapped(glb)
    view = view_picture(lightmap_view(lightmapped, framing_camera(*lightmapped.bounds)))
    written = []
    for name, image in (("preview.png", view), ("atlas.png", contact_sheet(lightmapped))):
        path = path_of(name)
        path.write_bytes(encode_png(image))
        written.append(path.name)
    return written


def write_report(publication: Publication, report: dict) -> None:
    """Write ``<stem>.bake.json`` into the publication."""
    publication.path(report["files"]["report"]).write_text(json.dumps(report, indent=2) + "\n")
