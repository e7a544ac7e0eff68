"""The stages of a bake, each a function from what earlier stages produced to what it adds.

Every stage takes the :class:`Work` so far and an ``advance(done, total)``
callback for its own progress, and returns a dict of the attributes it adds
to the work.  :mod:`baker.pipeline` declares their order and runs them.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .auto_method import choose
from .config import BakeConfig, EstimateOptions, ShadingOptions
from .dilate import dilate_charts
from .error_estimate import estimate_error, sample_texels, traced_pair
from .errors import BakerError
from .heightbuffer import BYTES_PER_CELL, HeightBuffer, buffer_grid, build_height_buffer
from .horizon import (NEAR_FIELD_CELLS, NEAR_FIELD_MIN_CELLS, receiver_points,
                      texel_sky_visibility)
from .kept_atlas import kept_atlas
from .material_occlusion import material_occlusion
from .raster import Texels, rasterise_atlas
from .rays import RayScene, surface_epsilon, surface_points
from .raysky import ray_sky_visibility
from .scene import Scene
from .seams import seam_samples, seam_step, stitch
from .unwrap import Atlas, unwrap

#: empty cells kept around the scene in the height buffer (more than any receiver offset)
BUFFER_MARGIN_CELLS = 4

#: bytes per atlas texel while baking: raster scratch (face, distance, weights),
#: the RGBA pages, the dilation copies and the chart ids
BYTES_PER_ATLAS_TEXEL = 8 + 8 + 24 + 3 * 16 + 2 * 8


@dataclass
class Work:
    """What the stages of one bake have produced so far.

    The first three groups are set before the first stage; each stage adds
    the attributes it names in its docstring.
    """

    scene: Scene
    config: BakeConfig
    cache_dir: Path | None
    threads: int | None
    #: (V, 3) world vertices per instance, and their bounds (float64, metres)
    world: list[np.ndarray]
    lo: np.ndarray
    hi: np.ndarray
    #: world position all later geometry is relative to
    centre: np.ndarray
    atlas: Atlas | None = None
    corners: np.ndarray | None = None
    face_cross: np.ndarray | None = None
    face_chart: np.ndarray | None = None
    face_instance: np.ndarray | None = None
    texels: Texels | None = None
    texel_ids: np.ndarray | None = None
    texel_density: float = 0.0
    ray_scene: RayScene | None = None
    epsilon: float = 0.0
    #: (N, 3) where each texel sees from: its point ``epsilon`` off its surface
    viewpoint: np.ndarray | None = None
    covered: np.ndarray | None = None
    searched: np.ndarray | None = None
    traced: np.ndarray | None = None
    inside: np.ndarray | None = None
    #: why the hybrid traces texels: reason -> texels (a texel may have several)
    trace_reasons: dict[str, int] = field(default_factory=dict)
    #: per-texel result channels, name -> (N,) float64 (today: "visibility")
    channels: dict[str, np.ndarray] = field(default_factory=dict)
    buffer: HeightBuffer | None = None
    #: what each shading path did (texels, queries or rays, buffer), for the report
    paths: dict[str, dict] = field(default_factory=dict)
    #: dilated atlas pages: "lightmap" (P, H, W, 4) RGBA and one (P, H, W) per channel
    pages: dict[str, np.ndarray] = field(default_factory=dict)
    #: what a stage could not do as the scene asked, one line each, for the report
    notes: list[str] = field(default_factory=list)
    #: the seams stitched: edges, samples, mean step before and after
    seams: dict = field(default_factory=dict)
    #: the error estimated against rays (baker.error_estimate): overall and per mesh
    error: dict = field(default_factory=dict)
    #: what method auto weighed and chose (baker.auto_method); empty otherwise
    choice: dict = field(default_factory=dict)


def unwrap_atlas(work: Work, advance) -> dict:
    """Adds ``atlas``: the lightmap UV layout (xatlas, cached by content; or the file's
    own, :mod:`baker.kept_atlas`)."""
    opt = work.config.atlas
    if opt.unwrap == "keep":
        return {"atlas": kept_atlas(work.scene.instances, opt.texels_per_unit,
                                    opt.max_page_size)}
    # in texel units and without the node's rotation and translation: the layout
    # (and its cache entry) does not change when a scene is moved, turned or scaled
    # together with its texel density
    meshes = [(_unwrap_frame(inst) * opt.texels_per_unit, inst.faces)
              for inst in work.scene.instances]
    return {"atlas": unwrap(meshes, 1.0, opt.max_page_size, opt.padding,
                            cache_dir=work.cache_dir)}


def rasterise(work: Work, advance) -> dict:
    """Adds ``texels`` (world position and normal of every covered texel), their ids,
    the per-face arrays (``corners``, ``face_cross``, ``face_chart``,
    ``face_instance``) and the ``texel_density`` achieved."""
    atlas = work.atlas
    corners, face_cross, corner_normals, face_page, face_chart, face_instance = \
        _atlas_faces(work.scene, work.world, atlas, work.centre)
    face_uv = np.concatenate([uv.uv[uv.faces] for uv in atlas.meshes])
    texels = rasterise_atlas(face_uv, face_page, corners, corner_normals, atlas.pages,
                             atlas.width, atlas.height)
    if len(texels) == 0:
        raise BakerError(f"{work.scene.name}: no lightmap texel is covered by geometry; "
                         "raise atlas.texels_per_unit")
    texel_ids = (texels.page.astype(np.int64) * atlas.height + texels.y) * atlas.width + texels.x
    return {"corners": corners, "face_cross": face_cross, "face_chart": face_chart,
            "face_instance": face_instance, "texels": texels, "texel_ids": texel_ids,
            "texel_density": _texel_density(face_uv * [atlas.width, atlas.height], face_cross)}


def find_covered(work: Work, advance) -> dict:
    """Adds ``covered`` (geometry straight above the texel, by an upward ray), which
    texels are ``searched`` and ``traced`` (the hybrid adds to them after the
    search), the ``ray_scene``, and the result channels and ``inside`` flags,
    zeroed for the shading stages to fill."""
    texels, method = work.texels, work.config.shading.method
    extent = float(np.linalg.norm(work.hi - work.lo))
    epsilon = surface_epsilon(extent, 1.0 / work.config.atlas.texels_per_unit)
    ray_scene = RayScene(work.corners, threads=work.threads)
    viewpoint = surface_points(texels.position, texels.normal, texels.face_normal, epsilon)
    covered = ray_scene.occluded(viewpoint, np.broadcast_to([0.0, 0.0, 1.0],
                                                            texels.position.shape))
    searched = np.full(len(texels), method != "embree")
    reasons = {"method embree": len(texels)} if method == "embree" else {}
    if method == "hybrid" and work.config.horizon.near_field == 0:
        # plain columns are blind under eaves: those texels are traced, not searched
        searched = ~covered
        reasons = {"covered, no near field": int(covered.sum())}
    return {"epsilon": epsilon, "viewpoint": viewpoint, "ray_scene": ray_scene,
            "covered": covered,
            "searched": searched, "traced": ~searched, "trace_reasons": reasons,
            "inside": np.zeros(len(texels), bool),
            "channels": {"visibility": np.zeros(len(texels))}}


def height_buffer(work: Work, advance) -> dict:
    """Adds ``buffer``: the height buffer, its pyramid, gaps and triangle lists (for the
    near field), its cell chosen within the memory bound."""
    opt = work.config.horizon
    lo, hi = work.lo - work.centre, work.hi - work.centre
    cell = opt.cell_size or 1.0 / work.config.atlas.texels_per_unit
    bound = opt.max_buffer_mb * 2**20
    origin, shape = buffer_grid(lo[:2], hi[:2], cell, BUFFER_MARGIN_CELLS)
    capped = shape[0] * shape[1] * BYTES_PER_CELL > bound
    while True:
        # grow an automatic cell until the estimate, then the real size, fits
        while shape[0] * shape[1] * BYTES_PER_CELL > bound:
            cell *= max(1.01, np.sqrt(shape[0] * shape[1] * BYTES_PER_CELL / bound))
            origin, shape = buffer_grid(lo[:2], hi[:2], cell, BUFFER_MARGIN_CELLS)
        near = NEAR_FIELD_CELLS * cell if opt.near_field is None else opt.near_field
        if near > 0:
            near = max(near, NEAR_FIELD_MIN_CELLS * cell)
        buffer = build_height_buffer(work.corners, origin, cell, shape, opt.max_gaps,
                                     opt.min_gap, near)
        if buffer.nbytes <= bound:
            break
        if opt.cell_size is not None:
            raise BakerError(
                f"{work.scene.name}: the height buffer of {shape[1]} x {shape[0]} cells of "
                f"{cell:g} m needs {buffer.nbytes / 2**20:,.0f} MiB with its gaps and "
                f"triangle lists, over horizon.max_buffer_mb = {opt.max_buffer_mb:g}; "
                "raise horizon.cell_size, set it to null, or raise horizon.max_buffer_mb")
        capped = True
        cell *= max(1.01, np.sqrt(buffer.nbytes / bound))
        origin, shape = buffer_grid(lo[:2], hi[:2], cell, BUFFER_MARGIN_CELLS)
    info = {"cell_size": cell, "rows": shape[0], "columns": shape[1],
            "levels": len(buffer.levels), "megabytes": round(buffer.nbytes / 2**20, 3),
            "max_megabytes": opt.max_buffer_mb, "capped_by_memory_bound": bool(capped),
            "layers": buffer.layer_info, "near_field": near}
    return {"buffer": buffer, "paths": {**work.paths, "horizon": {"height_buffer": info}}}


def choose_method(work: Work, advance) -> dict:
    """Resolves ``method: auto``: replaces ``config`` with the horizon or Embree settings
    :mod:`baker.auto_method` measures to be cheapest for ``quality.target_rmse`` on this
    scene, sets ``searched`` and ``traced`` for it, and adds ``choice`` (what was
    weighed and why)."""
    config, texels = work.config, work.texels
    mesh = work.face_instance[texels.face]
    chosen = sample_texels(mesh, config.estimate.texels or EstimateOptions().texels,
                           config.estimate.estimate_seed)
    position, normal = texels.position[chosen], texels.normal[chosen]
    face_normal, ids = texels.face_normal[chosen], work.texel_ids[chosen]
    weighting = config.sky.weighting
    # seeds other than the ray bake's: an Embree candidate must not share its reference's rays
    viewpoint = work.viewpoint[chosen]
    first, second, inside, _ = traced_pair(
        work.ray_scene, work.face_cross, viewpoint, normal, ids,
        config.estimate.estimate_samples, weighting, None, config.rays.seed + 1)
    scale = len(texels) / max(1, len(chosen))
    weighed = 0

    def measure(candidate):
        nonlocal weighed
        start = time.perf_counter()
        if candidate.method == "horizon":
            visibility, _ = texel_sky_visibility(
                work.buffer, position, normal, face_normal, ids,
                candidate.settings["directions"], config.horizon.search, weighting,
                surface_offset=work.epsilon)
            keep = ~inside
        else:
            found = ray_sky_visibility(work.ray_scene, work.face_cross, viewpoint, normal,
                                       ids, candidate.settings["samples"], weighting, None,
                                       config.rays.seed)
            visibility, keep = found.visibility, ~inside & ~found.inside
        candidate.predicted_seconds = (time.perf_counter() - start) * scale
        candidate.estimate = estimate_error(visibility[keep], first[keep], second[keep],
                                            config.estimate.estimate_seed)
        weighed += 1
        advance(weighed, 0)

    # one texel each first: loading the compiled kernels is no candidate's cost
    warm_up = slice(0, 1)
    texel_sky_visibility(work.buffer, position[warm_up], normal[warm_up],
                         face_normal[warm_up], ids[warm_up], 1,
                         config.horizon.search, weighting, surface_offset=work.epsilon)
    ray_sky_visibility(work.ray_scene, work.face_cross, viewpoint[warm_up], normal[warm_up],
                       ids[warm_up], 1, weighting, None, config.rays.seed)
    best, reason, measured = choose(measure, config.quality.target_rmse)
    if best.method == "horizon":
        resolved = dataclasses.replace(
            config, shading=ShadingOptions("horizon"),
            horizon=dataclasses.replace(config.horizon, **best.settings))
        searched, reasons = work.searched, work.trace_reasons
    else:
        resolved = dataclasses.replace(config, shading=ShadingOptions("embree"),
                                       rays=dataclasses.replace(config.rays, **best.settings))
        searched = np.zeros(len(texels), bool)
        reasons = {"method auto chose embree": len(texels)}
    notes = work.notes if best.estimate.rmse_high <= config.quality.target_rmse else \
        work.notes + [f"method auto: {reason}"]
    return {"config": resolved, "searched": searched, "traced": ~searched,
            "trace_reasons": reasons, "notes": notes,
            "choice": {"target_rmse": config.quality.target_rmse, "chosen": best.label,
                       "method": best.method, "settings": dict(best.settings),
                       "reason": reason, "sample_texels": int(len(chosen)),
                       "candidates": [c.to_dict() for c in measured]}}


def search(work: Work, advance) -> dict:
    """Fills the ``visibility`` channel of the searched texels by the horizon search,
    and counts the covered ones whose point lies inside the buffer's solid (the
    ground under a closed building, but also a wall's foot under its eave: the
    buffer's solid is conservative, so they are still searched).

    For the hybrid, adds to ``traced`` the covered texels inside the buffer's
    solid (``inside solid``): rays tell the ground under a closed building, to
    be dilated over, from a space the conservative buffer closed.  (Texels
    whose band lists ran out are only counted: on delft.glb 32 bands instead of
    8 change no error to 1e-4.)"""
    texels, opt, index = work.texels, work.config.horizon, np.flatnonzero(work.searched)
    if len(index) == 0:  # method auto chose rays
        path = dict(work.paths["horizon"], texels=0, queries=0, bands_joined=0,
                    covered_in_solid=0)
        return {"paths": {**work.paths, "horizon": path}}
    covered = index[work.covered[index]]
    points = receiver_points(texels.position[covered], texels.normal[covered],
                             work.buffer.cell_size, texels.face_normal[covered])
    # in solid seen from all four cells around the point: one on a cell boundary
    # (the foot of a wall) is decided the same way whatever the scene's orientation
    nudge = 1e-6 * work.buffer.cell_size
    sealed = ~np.any([work.buffer.in_open_air(points + [sx, sy, 0.0])
                      for sx in (-nudge, nudge) for sy in (-nudge, nudge)], axis=0)
    work.channels["visibility"][index], merged = texel_sky_visibility(
        work.buffer, texels.position[index], texels.normal[index], texels.face_normal[index],
        work.texel_ids[index], opt.directions, opt.search, work.config.sky.weighting,
        surface_offset=work.epsilon, progress=advance)
    path = dict(work.paths["horizon"], texels=len(index), queries=len(index) * opt.directions,
                bands_joined=merged, covered_in_solid=int(sealed.sum()))
    out = {"paths": {**work.paths, "horizon": path}}
    if work.config.shading.method == "hybrid":
        traced = work.traced.copy()
        traced[covered[sealed]] = True
        out["traced"] = traced
        out["trace_reasons"] = {**work.trace_reasons, "inside solid": int(sealed.sum())}
    return out


def trace(work: Work, advance) -> dict:
    """Fills the ``visibility`` channel and ``inside`` flags of the traced texels by rays."""
    index = np.flatnonzero(work.traced)
    if len(index) == 0:
        return {}
    texels, opt = work.texels, work.config.rays
    found = ray_sky_visibility(
        work.ray_scene, work.face_cross, work.viewpoint[index], texels.normal[index],
        work.texel_ids[index], opt.samples, work.config.sky.weighting, opt.max_distance,
        opt.seed, progress=advance)
    work.channels["visibility"][index] = found.visibility
    work.inside[index] = found.inside
    # rays + known_blocked = texels x samples: a direction below the horizon (or, for
    # solid_angle, below the tangent plane) is blocked without tracing it
    path = {"texels": len(index), "reasons": work.trace_reasons, "rays": found.rays,
            "known_blocked": len(index) * opt.samples - found.rays,
            "inside_geometry": int(found.inside.sum())}
    return {"paths": {**work.paths, "rays": path}}


def estimate(work: Work, advance) -> dict:
    """Adds ``error``: the bake's error against rays, estimated on a stratified random
    sample of its texels (:mod:`baker.error_estimate`)."""
    opt, texels = work.config.estimate, work.texels
    if work.config.shading.method == "embree":  # method auto chose rays: nothing to estimate
        return {}
    mesh = work.face_instance[texels.face]
    chosen = sample_texels(mesh, opt.texels, opt.estimate_seed)
    hybrid = work.config.shading.method == "hybrid"
    first, second, inside, rays = traced_pair(
        work.ray_scene, work.face_cross, work.viewpoint[chosen], texels.normal[chosen],
        work.texel_ids[chosen], opt.estimate_samples, work.config.sky.weighting,
        work.config.rays.max_distance if hybrid else None, opt.estimate_seed)
    keep = ~inside & ~work.inside[chosen]
    visibility = work.channels["visibility"][chosen]

    def estimated(where):
        return estimate_error(visibility[where], first[where], second[where],
                              opt.estimate_seed).to_dict()

    meshes = {inst.name: estimated(keep & (mesh[chosen] == i))
              for i, inst in enumerate(work.scene.instances) if (mesh[chosen] == i).any()}
    return {"error": {"overall": estimated(keep), "meshes": meshes,
                      "samples": opt.estimate_samples, "rays": rays}}


def occlusion_textures(work: Work, advance) -> dict:
    """Adds the ``material_occlusion`` channel: each texel's own material occlusion
    texture, sampled at its point (:mod:`baker.material_occlusion`); the GLB's
    lightmap PNG is the visibility times it."""
    texels = work.texels
    instance = work.face_instance[texels.face]
    first_face = np.cumsum([0] + [len(uv.faces) for uv in work.atlas.meshes])
    values, notes = material_occlusion(
        work.scene, instance, texels.face - first_face[instance],
        texels.barycentric)
    return {"channels": {**work.channels, "material_occlusion": values},
            "notes": work.notes + notes}


def dilate(work: Work, advance) -> dict:
    """Adds ``pages``: the channels on atlas pages, dilated into the padding and over
    texels inside geometry (which then take the dilated value)."""
    texels, atlas, inside = work.texels, work.atlas, work.inside
    shape = (atlas.pages, atlas.height, atlas.width)
    where = (texels.page, texels.y, texels.x)
    names = list(work.channels)
    visibility = work.channels["visibility"]
    # the lightmap's RGB and every channel, dilated together
    values = np.zeros(shape + (3 + len(names),), np.float32)
    values[where + (slice(0, 3),)] = visibility[:, None] * np.asarray(work.config.sky.sky_color)
    for c, name in enumerate(names):
        values[where + (3 + c,)] = work.channels[name]
    charts = np.full(shape, -1, np.int64)
    charts[where] = work.face_chart[texels.face]
    holes = np.zeros(shape, bool)
    holes[texels.page[inside], texels.y[inside], texels.x[inside]] = True
    values, _ = dilate_charts(values, charts, work.config.atlas.padding, holes=holes)
    pages = {name: values[..., 3 + c].copy() for c, name in enumerate(names)}
    for name in names:
        work.channels[name][inside] = pages[name][texels.page[inside], texels.y[inside],
                                                  texels.x[inside]]
    lightmap = values[..., :4]
    lightmap[..., 3] = 0.0
    lightmap[where + (3,)] = 1.0  # A = coverage
    return {"pages": {"lightmap": lightmap, **pages}}


def stitch_seams(work: Work, advance) -> dict:
    """Stitches the chart seams of smooth surfaces on every page (:mod:`baker.seams`):
    replaces ``pages`` and adds ``seams``, the step across them before and after."""
    atlas, pages = work.atlas, work.pages
    samples = seam_samples(work.scene.instances, atlas.meshes, atlas.width, atlas.height)
    # flat views of the RGB and of every channel's page, as the samples index texels
    stitched = {name: page.copy() for name, page in pages.items()}
    columns = [stitched["lightmap"].reshape(-1, 4)[:, c] for c in range(3)] + [
        stitched[name].reshape(-1) for name in stitched if name != "lightmap"]
    visibility = stitched["visibility"].reshape(-1)
    before = seam_step(visibility, samples)
    touched, values = stitch(columns, samples)
    for c, column in enumerate(columns):
        column[touched] = values[:, c]
    return {"pages": stitched,
            "seams": {"edges": samples.edges, "samples": len(samples),
                      "step_before": before, "step_after": seam_step(visibility, samples)}}


def check_memory(scene: Scene, world: list[np.ndarray], lo: np.ndarray, hi: np.ndarray,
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


def _texel_density(face_uv_px: np.ndarray, face_cross: np.ndarray) -> float:
    """Texels per metre the atlas achieved: xatlas shrinks charts that overflow a page."""
    u1, u2 = face_uv_px[:, 1] - face_uv_px[:, 0], face_uv_px[:, 2] - face_uv_px[:, 0]
    texel_area = np.abs(u1[:, 0] * u2[:, 1] - u1[:, 1] * u2[:, 0]).sum()
    world_area = np.linalg.norm(face_cross, axis=1).sum()
    return float(np.sqrt(texel_area / world_area)) if world_area > 0 else 0.0
