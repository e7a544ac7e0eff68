"""The bake: a visible sequence of named, timed stages.

    unwrap -> rasterise -> covered -> height buffer -> search   -> dilate -> export
                                      (horizon, hybrid)
                                   -> rays (embree; hybrid: covered texels only)

:func:`bake` is a plain function of a :class:`~baker.scene.Scene` and a
:class:`~baker.config.BakeConfig`: no global state, no printing.  Progress
goes to an optional callback as :class:`StageEvent` objects.
"""

from __future__ import annotations

import contextlib
import json
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import __version__
from .config import BakeConfig
from .dilate import dilate_charts
from .errors import BakerError
from .heightbuffer import BYTES_PER_CELL, HeightBuffer, buffer_grid, build_height_buffer
from .publish import Publication, refuse_foreign_outputs
from .horizon import direction_offsets, horizon_elevation, receiver_points, spatial_order
from .raster import Texels, rasterize_atlas
from .rays import RayScene, surface_epsilon
from .raysky import ray_sky_visibility
from .scene import Scene
from .sky import sky_visibility
from .unwrap import Atlas, unwrap

#: texel-direction queries per horizon-search chunk: bounds the (chunk, K)
#: elevation array to 16 MiB whatever the direction count
SEARCH_CHUNK_QUERIES = 1 << 22
#: empty cells kept around the scene in the height buffer (more than any receiver offset)
BUFFER_MARGIN_CELLS = 4


@dataclass
class StageEvent:
    """Progress of one stage: ``kind`` is 'start', 'progress' (done of total) or 'end'."""

    stage: str
    kind: str
    done: int = 0
    total: int = 0
    seconds: float = 0.0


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
    visibility : (N,) float64
        Sky visibility per texel in [0, 1] (before the sky colour).
    covered : (N,) bool
        Texels with geometry straight above them (eaves, arches, undersides):
        the height buffer cannot model their sky, so they are approximate.
    inside : (N,) bool
        Texels the ray bake found inside geometry; their value is dilated in.
    instance : (N,) int
        Index of each texel's mesh instance in ``scene.instances``.
    pages : (P, H, W, 4) float32
        Dilated atlas pages: RGB = visibility * sky colour, A = coverage.
    page_visibility : (P, H, W) float32
        Dilated visibility (grey, no sky colour): the glTF's occlusion PNG.
    report : dict
        The content of ``<stem>.bake.json``.
    """

    scene: Scene
    config: BakeConfig
    atlas: Atlas
    texels: Texels
    centre: np.ndarray
    buffer: HeightBuffer | None
    visibility: np.ndarray
    covered: np.ndarray
    inside: np.ndarray
    instance: np.ndarray
    pages: np.ndarray
    page_visibility: np.ndarray
    report: dict = field(default_factory=dict)


class _Stages:
    """Times named stages and forwards progress to the callback."""

    def __init__(self, callback: ProgressCallback | None):
        self.callback = callback or (lambda event: None)
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, name: str):
        self.callback(StageEvent(name, "start"))
        start = time.perf_counter()
        yield lambda done, total: self.callback(StageEvent(name, "progress", done, total))
        self.seconds[name] = time.perf_counter() - start
        self.callback(StageEvent(name, "end", seconds=self.seconds[name]))


def bake(scene: Scene, config: BakeConfig | None = None, out_dir: str | Path | None = None,
         cache_dir: str | Path | None = None,
         progress: ProgressCallback | None = None) -> BakeResult:
    """Bake the sky-visibility lightmap of a scene.

    Parameters
    ----------
    scene : Scene
    config : BakeConfig, optional
        Defaults to ``BakeConfig()``.
    out_dir : path-like, optional
        When given, the export stage writes ``<stem>.lightmap.<page>.exr``,
        ``<stem>.glb`` and ``<stem>.bake.json`` there (atomically).
    cache_dir : path-like, optional
        Unwrap cache folder; None disables caching.
    progress : callable, optional
        Receives a :class:`StageEvent` at the start and end of each stage
        and as long stages advance.
    """
    config = config or BakeConfig()
    stage = _Stages(progress)
    atlas_opt, horizon_opt, sky_opt = config.atlas, config.horizon, config.sky

    world = [inst.world_vertices() for inst in scene.instances]
    points = np.concatenate(world)
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = (lo + hi) / 2  # all later geometry is relative to this, in float64

    _check_memory(scene, world, lo, hi, config)
    if out_dir is not None:
        refuse_foreign_outputs(out_dir, scene.name, output_patterns(scene.name))

    with stage("unwrap"):
        # in texel units and without the node's rotation and translation: the layout
        # (and its cache entry) does not change when a scene is moved, turned or scaled
        # together with its texel density
        atlas = unwrap([(_unwrap_frame(inst) * atlas_opt.texels_per_unit, inst.faces)
                        for inst in scene.instances], 1.0, atlas_opt.max_page_size,
                       atlas_opt.padding, cache_dir=cache_dir)

    with stage("rasterise"):
        corners, face_cross, corner_normals, face_page, face_chart, face_instance = \
            _atlas_faces(scene, world, atlas, centre)
        face_uv = np.concatenate([uv.uv[uv.faces] for uv in atlas.meshes])
        texels = rasterize_atlas(face_uv, face_page, corners, corner_normals, atlas.pages,
                                 atlas.width, atlas.height)
        density = _texel_density(face_uv * [atlas.width, atlas.height], face_cross)
        if len(texels) == 0:
            raise BakerError(f"{scene.name}: no lightmap texel is covered by geometry; "
                             "raise atlas.texels_per_unit")

    method = config.shading.method
    extent = float(np.linalg.norm(hi - lo))
    epsilon = surface_epsilon(extent, 1.0 / atlas_opt.texels_per_unit)
    texel_ids = (texels.page.astype(np.int64) * atlas.height + texels.y) * atlas.width + texels.x

    with stage("covered"):
        ray_scene = RayScene(corners)
        covered = ray_scene.occluded(texels.position + texels.normal * epsilon,
                                     np.broadcast_to([0.0, 0.0, 1.0], texels.position.shape))

    visibility = np.zeros(len(texels))
    inside = np.zeros(len(texels), bool)
    buffer, paths = None, {}
    searched = ~covered if method == "hybrid" else np.full(len(texels), method == "horizon")
    traced = ~searched

    if searched.any():
        with stage("height buffer"):
            buffer, buffer_info = _height_buffer(corners, lo - centre, hi - centre, config)
        with stage("search") as advance:
            visibility[searched] = _search(buffer, texels, texel_ids, searched, config, advance)
        queries = int(searched.sum()) * horizon_opt.directions
        paths["horizon"] = {"texels": int(searched.sum()), "queries": queries,
                            "seconds": stage.seconds["search"] + stage.seconds["height buffer"],
                            "queries_per_second": queries / stage.seconds["search"],
                            "height_buffer": buffer_info}
    if traced.any():
        with stage("rays") as advance:
            rays_opt = config.rays
            found = ray_sky_visibility(
                ray_scene, face_cross, texels.position[traced], texels.normal[traced],
                texel_ids[traced], rays_opt.samples, sky_opt.weighting, rays_opt.max_distance,
                rays_opt.seed, epsilon, progress=advance)
            visibility[traced] = found.visibility
            inside[traced] = found.inside
        paths["rays"] = {"texels": int(traced.sum()), "rays": found.rays,
                         "inside_geometry": int(found.inside.sum()),
                         "seconds": stage.seconds["rays"],
                         "rays_per_second": found.rays / stage.seconds["rays"]}

    with stage("dilate"):
        pages, page_visibility = _dilated_pages(texels, visibility, inside,
                                                face_chart[texels.face], atlas, config)
        # texels inside geometry take the value dilation gave them
        visibility[inside] = page_visibility[texels.page[inside], texels.y[inside],
                                             texels.x[inside]]

    result = BakeResult(scene=scene, config=config, atlas=atlas, texels=texels, centre=centre,
                        buffer=buffer, visibility=visibility, covered=covered, inside=inside,
                        instance=face_instance[texels.face], pages=pages,
                        page_visibility=page_visibility)
    result.report = _report(result, paths, stage.seconds)
    result.report["atlas"]["texels_per_unit_achieved"] = density
    if out_dir is not None:
        # all files appear at once when the publication commits (baker.publish)
        with Publication(out_dir, scene.name) as publication:
            with stage("export"):
                result.report["files"] = write_outputs(result, publication)
            result.report["seconds"] = dict(stage.seconds)
            report = publication.path(result.report["files"]["report"])
            report.write_text(json.dumps(result.report, indent=2) + "\n")
            publication.commit()
    return result


def _search(buffer: HeightBuffer, texels: Texels, texel_ids: np.ndarray, selected: np.ndarray,
            config: BakeConfig, advance) -> np.ndarray:
    """Horizon search and sky integral for the selected texels, in chunks of nearby texels."""
    k = config.horizon.directions
    index = np.flatnonzero(selected)
    normals = texels.normal[index]
    phi0 = direction_offsets(texel_ids[index], k)
    receivers = receiver_points(texels.position[index], normals, buffer.cell_size,
                                texels.face_normal[index])
    visibility = np.empty(len(index))
    order = spatial_order(buffer, receivers)
    chunk = max(1024, SEARCH_CHUNK_QUERIES // k)
    for start in range(0, len(index), chunk):
        part = order[start:start + chunk]
        elevation = horizon_elevation(buffer, receivers[part], normals[part], phi0[part], k,
                                      config.horizon.search)
        visibility[part] = sky_visibility(elevation, normals[part], phi0[part],
                                          config.sky.weighting)
        advance(min(len(index), start + chunk), len(index))
    return visibility


def _dilated_pages(texels: Texels, visibility: np.ndarray, inside: np.ndarray,
                   chart: np.ndarray, atlas: Atlas, config: BakeConfig):
    """Atlas pages of the texel values, dilated into the padding and over ``inside`` texels.

    Returns (P, H, W, 4) RGBA pages (RGB = visibility x sky colour, A = coverage)
    and the (P, H, W) dilated visibility.
    """
    shape = (atlas.pages, atlas.height, atlas.width)
    where = (texels.page, texels.y, texels.x)
    values = np.zeros(shape + (4,), np.float32)
    values[where + (slice(0, 3),)] = visibility[:, None] * np.asarray(config.sky.sky_color)
    values[where + (3,)] = visibility  # dilated alongside, for the PNG and inside texels
    charts = np.full(shape, -1, np.int64)
    charts[where] = chart
    holes = np.zeros(shape, bool)
    holes[texels.page[inside], texels.y[inside], texels.x[inside]] = True
    values, _ = dilate_charts(values, charts, config.atlas.padding, holes=holes)
    page_visibility = values[..., 3].copy()
    values[..., 3] = 0.0
    values[where + (3,)] = 1.0
    return values, page_visibility


def _unwrap_frame(inst) -> np.ndarray:
    """(V, 3) mesh-local vertices stretched as the node stretches them, unrotated, metres.

    The symmetric factor S of the polar decomposition to_world = R S keeps
    every length and area of the placed mesh and drops its rotation.
    """
    u, sigma, vt = np.linalg.svd(inst.to_world[:3, :3])
    return inst.vertices @ (vt.T * sigma @ vt).T


def _atlas_faces(scene: Scene, world: list[np.ndarray], atlas: Atlas, centre: np.ndarray):
    """Per-face arrays over all instances in the atlas's vertex layout.

    Returns corners (F, 3, 3) relative to ``centre``, their cross products
    (F, 3) (twice the area along the geometric normal), corner normals
    (F, 3, 3) to interpolate, and the page, chart and instance of each face.
    """
    corners, normals, pages, charts, owner = [], [], [], [], []
    for index, (inst, verts, uv) in enumerate(zip(scene.instances, world, atlas.meshes)):
        corners.append((verts[uv.source_vertex] - centre)[uv.faces])
        vertex_normals = inst.world_normals()
        # without normals of its own a mesh is shaded flat (zeros: the face normal)
        normals.append(np.zeros((len(uv.faces), 3, 3)) if vertex_normals is None
                       else vertex_normals[uv.source_vertex][uv.faces])
        pages.append(uv.page[uv.faces[:, 0]])
        charts.append(uv.chart[uv.faces[:, 0]])
        owner.append(np.full(len(uv.faces), index))
    corners = np.concatenate(corners)
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    return (corners, cross, np.concatenate(normals), np.concatenate(pages),
            np.concatenate(charts), np.concatenate(owner))


#: bytes per atlas texel while baking: raster scratch (face, distance, weights),
#: the RGBA pages, the dilation copies and the chart ids
BYTES_PER_ATLAS_TEXEL = 8 + 8 + 24 + 3 * 16 + 2 * 8


def _check_memory(scene: Scene, world: list[np.ndarray], lo: np.ndarray, hi: np.ndarray,
                  config: BakeConfig) -> None:
    """Refuse, before any work, a bake whose atlas or height buffer would not fit its bound."""
    area = sum(np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum() / 2
               for t in (v[inst.faces] for v, inst in zip(world, scene.instances)))
    # xatlas packs at better than 50% (Godot and our scenes: 80-90%)
    texels = 2.0 * area * config.atlas.texels_per_unit**2
    need = texels * BYTES_PER_ATLAS_TEXEL / 2**20
    if need > config.atlas.max_memory_mb:
        raise BakerError(
            f"{scene.name}: the lightmap atlas would need about {need:,.0f} MiB "
            f"({texels / 1e6:,.1f} M texels for {area:,.0f} m2 at "
            f"{config.atlas.texels_per_unit:g} texels per metre), over "
            f"atlas.max_memory_mb = {config.atlas.max_memory_mb:g}; lower "
            "atlas.texels_per_unit or raise atlas.max_memory_mb")
    opt = config.horizon
    if opt.cell_size is not None and config.shading.method != "embree":
        _, (rows, cols) = buffer_grid(lo[:2], hi[:2], opt.cell_size, BUFFER_MARGIN_CELLS)
        need = rows * cols * BYTES_PER_CELL / 2**20
        if need > opt.max_buffer_mb:
            raise BakerError(
                f"{scene.name}: a height buffer of {cols} x {rows} cells of "
                f"{opt.cell_size:g} m would need {need:,.0f} MiB, over horizon.max_buffer_mb = "
                f"{opt.max_buffer_mb:g}; raise horizon.cell_size, set it to null (the cell "
                "then grows to fit), or raise horizon.max_buffer_mb")


def _texel_density(face_uv_px: np.ndarray, face_cross: np.ndarray) -> float:
    """Texels per metre the atlas achieved: xatlas shrinks charts that overflow a page."""
    u1, u2 = face_uv_px[:, 1] - face_uv_px[:, 0], face_uv_px[:, 2] - face_uv_px[:, 0]
    texel_area = np.abs(u1[:, 0] * u2[:, 1] - u1[:, 1] * u2[:, 0]).sum()
    world_area = np.linalg.norm(face_cross, axis=1).sum()
    return float(np.sqrt(texel_area / world_area)) if world_area > 0 else 0.0


def _height_buffer(corners: np.ndarray, lo: np.ndarray, hi: np.ndarray, config: BakeConfig):
    """Choose the cell size within the memory bound, then build the buffer."""
    opt = config.horizon
    cell = opt.cell_size or 1.0 / config.atlas.texels_per_unit
    max_cells = opt.max_buffer_mb * 2**20 / BYTES_PER_CELL

    def grid(c):
        return buffer_grid(lo[:2], hi[:2], c, BUFFER_MARGIN_CELLS)

    origin, shape = grid(cell)
    capped = shape[0] * shape[1] > max_cells
    while shape[0] * shape[1] > max_cells:
        cell *= max(1.01, np.sqrt(shape[0] * shape[1] / max_cells))
        origin, shape = grid(cell)
    buffer = build_height_buffer(corners, origin, cell, shape)
    info = {"cell_size": cell, "rows": shape[0], "columns": shape[1],
            "levels": len(buffer.levels), "megabytes": round(buffer.nbytes / 2**20, 3),
            "max_megabytes": opt.max_buffer_mb, "capped_by_memory_bound": bool(capped)}
    return buffer, info


def _stats(values: np.ndarray) -> dict:
    if len(values) == 0:
        return {"count": 0}
    p = np.percentile(values, [5, 50, 95])
    return {"count": int(len(values)), "mean": float(values.mean()), "min": float(values.min()),
            "p05": float(p[0]), "median": float(p[1]), "p95": float(p[2]),
            "max": float(values.max())}


def _report(result: BakeResult, paths: dict, seconds: dict) -> dict:
    texels, atlas, scene = result.texels, result.atlas, result.scene
    return {
        "baker_version": __version__,
        "scene": scene.name,
        "method": result.config.shading.method,
        "settings": result.config.to_dict(),
        "seconds": dict(seconds),
        "texels": {"baked": len(texels), "covered": int(result.covered.sum()),
                   "inside_geometry": int(result.inside.sum()),
                   "partial": int((~texels.centre_inside).sum()),
                   "degenerate_faces": texels.degenerate_faces},
        "atlas": {"pages": atlas.pages, "width": atlas.width, "height": atlas.height,
                  "utilization": atlas.utilization, "from_cache": atlas.cached},
        "paths": paths,
        "skipped_meshes": list(scene.skipped_meshes),
        "visibility": _stats(result.visibility),
        "meshes": {inst.name: _stats(result.visibility[result.instance == i])
                   for i, inst in enumerate(scene.instances)},
    }


def output_names(stem: str, pages: int) -> dict[str, object]:
    """File names a bake writes into its output folder."""
    return {"exr": [f"{stem}.lightmap.{p}.exr" for p in range(pages)],
            "glb": f"{stem}.glb", "report": f"{stem}.bake.json"}


def output_patterns(stem: str) -> list[str]:
    """Regular expressions for every name :func:`output_names` can give, any page count."""
    names = output_names(stem, 1)
    return [re.escape(names["glb"]), re.escape(names["report"]),
            re.escape(names["exr"][0]).replace(r"\.0\.exr", r"\.\d+\.exr")]


def write_outputs(result: BakeResult, publication: Publication) -> dict[str, object]:
    """Write the EXR pages and the glb of a bake into a publication; returns the file names."""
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
