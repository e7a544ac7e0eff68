"""Pictures of a baked GLB: the scene from a camera lit by its lightmap, and its atlas pages.

:func:`lightmap_view` renders what an engine shows of the lightmap alone: an
Embree primary ray per pixel finds the first triangle, the hit point's
``TEXCOORD_1`` addresses the lightmap PNG of the triangle's material
(``occlusionTexture`` on ``texCoord: 1``), sampled bilinearly as a GPU does.
It reads the GLB as any engine would, so it checks the output file, not the
bake in memory: the three.js test compares the two pixel by pixel.
:func:`contact_sheet` lays the atlas pages side by side, with chart
outlines and a colour bar.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import BakerError
from .images import sample_bilinear
from .rays import RayScene
from .scene import Y_UP_TO_Z_UP, load_scene


@dataclass(frozen=True)
class Camera:
    """A pinhole camera in the glTF frame (y up, metres), as three.js's
    PerspectiveCamera takes it.

    Attributes
    ----------
    position, target, up : (3,) tuple of float
    fov : float
        Vertical field of view, degrees.
    width, height : int
        Image size, pixels.
    near, far : float
        Clipping distances, metres.
    """

    position: tuple
    target: tuple
    up: tuple = (0.0, 1.0, 0.0)
    fov: float = 45.0
    width: int = 640
    height: int = 480
    near: float = 0.1
    far: float = 1000.0

    def to_dict(self) -> dict:
        return {"position": list(self.position), "target": list(self.target),
                "up": list(self.up), "fov": self.fov, "width": self.width,
                "height": self.height, "near": self.near, "far": self.far}


def framing_camera(lo: np.ndarray, hi: np.ndarray, width: int = 640, height: int = 480,
                   fov: float = 45.0, azimuth: float = 35.0, elevation: float = 30.0) -> Camera:
    """A three-quarter view framing a box given in the glTF frame: from ``azimuth``
    degrees about the up axis (from +z towards +x) and ``elevation`` degrees above
    the horizon, aimed at the box's centre, as near as keeps all eight corners in
    the picture (with a 5% margin)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = (lo + hi) / 2
    a, e = np.radians(azimuth), np.radians(elevation)
    back = np.array([np.cos(e) * np.sin(a), np.sin(e), np.cos(e) * np.cos(a)])  # to the eye
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    tan_v = np.tan(np.radians(fov) / 2)
    tan_h = tan_v * width / height
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])]) - centre
    # a corner at depth (distance - p . back) stays inside when its offsets across the
    # view are within that depth times the half-angles' tangents
    distance = 1.05 * max(float(np.max(corners @ back + np.maximum(
        np.abs(corners @ right) / tan_h, np.abs(corners @ up) / tan_v))), 1e-6)
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    return Camera(position=tuple((centre + back * distance).tolist()),
                  target=tuple(centre.tolist()), fov=fov, width=width, height=height,
                  near=max(distance - 2 * radius, distance * 1e-3),
                  far=distance + 2 * radius)


@dataclass
class LightmappedTriangles:
    """The baked triangles of a GLB with their lightmap UVs and pages.

    Attributes
    ----------
    corners : (F, 3, 3) float64
        World corners in the internal frame (z up), metres.
    uv : (F, 3, 2) float64
        ``TEXCOORD_1`` of each corner.
    texture : (F,) int64
        Index into ``pages`` of each triangle's lightmap.
    pages : list of (H, W) float64
        The lightmap PNGs' values.
    bounds : (2, 3) float64
        Min and max corner in the glTF frame.
    """

    corners: np.ndarray
    uv: np.ndarray
    texture: np.ndarray
    pages: list
    bounds: np.ndarray


def read_lightmapped(glb: str | Path) -> LightmappedTriangles:
    """Read a baked GLB's triangles, lightmap UVs and lightmap textures.

    Raises
    ------
    BakerError
        A file whose triangles have no lightmap (``TEXCOORD_1`` and an
        occlusion texture on ``texCoord: 1``): not a GLB that baker wrote.
    """
    scene = load_scene(glb)
    doc = scene.document
    if doc is None:
        raise BakerError(f"{glb}: not a glTF file; preview a GLB that baker wrote")
    corners, uvs, textures, index = [], [], [], {}
    for inst in scene.instances:
        world = inst.world_vertices()
        place = inst.source
        for j, k in enumerate(place.primitives):
            prim = doc.json["meshes"][place.mesh]["primitives"][k]
            texture = _lightmap_texture(doc, prim)
            if texture is None or "TEXCOORD_1" not in prim["attributes"]:
                raise BakerError(f"{glb}: mesh '{inst.mesh_name}' has no lightmap (no "
                                 "TEXCOORD_1 with an occlusion texture on texCoord 1); "
                                 "preview a GLB that baker wrote")
            faces = inst.faces[place.face_start[j]:place.face_start[j + 1]]
            uv = doc.floats(prim["attributes"]["TEXCOORD_1"])
            if not np.isfinite(uv).all():
                raise BakerError(f"{glb}: mesh '{inst.mesh_name}' has a TEXCOORD_1 that is "
                                 "not finite; the file is damaged: bake the scene again")
            corners.append(world[faces])
            uvs.append(uv[faces - place.vertex_start[j]])
            textures.append(np.full(len(faces), index.setdefault(texture, len(index))))
    pages = []
    for t in index:
        try:
            pages.append(doc.texture(t)[0][..., 0].astype(np.float64))
        except (OSError, BakerError) as exc:
            raise BakerError(f"{glb}: the lightmap texture {t}: {exc}") from None
    points = np.concatenate(corners).reshape(-1, 3)
    to_gltf = np.linalg.inv(Y_UP_TO_Z_UP)[:3, :3]
    gltf_points = points @ to_gltf.T
    return LightmappedTriangles(corners=np.concatenate(corners), uv=np.concatenate(uvs),
                                texture=np.concatenate(textures), pages=pages,
                                bounds=np.stack([gltf_points.min(0), gltf_points.max(0)]))


def _lightmap_texture(doc, prim: dict) -> int | None:
    materials = doc.entries("materials")
    m = prim.get("material")
    if not (type(m) is int and 0 <= m < len(materials)):
        return None
    info = materials[m].get("occlusionTexture") or {}
    return info.get("index") if info.get("texCoord") == 1 else None


def lightmap_view(lightmapped: LightmappedTriangles, camera: Camera) -> np.ndarray:
    """(H, W) float64 image of the lightmap seen from ``camera``; NaN where no
    triangle is hit.  Both faces of a triangle show (as three.js's DoubleSide)."""
    to_world = Y_UP_TO_Z_UP[:3, :3]
    position = to_world @ np.asarray(camera.position, float)
    forward = to_world @ (np.asarray(camera.target, float) - camera.position)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, to_world @ np.asarray(camera.up, float))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan = np.tan(np.radians(camera.fov) / 2)
    rows, cols = np.mgrid[0:camera.height, 0:camera.width]
    x = (2 * (cols.ravel() + 0.5) / camera.width - 1) * tan * camera.width / camera.height
    y = (1 - 2 * (rows.ravel() + 0.5) / camera.height) * tan
    directions = forward + x[:, None] * right + y[:, None] * up
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    centre = lightmapped.corners.reshape(-1, 3).mean(axis=0)
    rays = RayScene(lightmapped.corners - centre)
    hit = rays.first_hit(np.broadcast_to(position - centre, directions.shape), directions,
                         max_distance=camera.far)
    image = np.full(len(directions), np.nan)
    found = np.flatnonzero(hit >= 0)
    tri = lightmapped.corners[hit[found]]
    weights = _ray_barycentric(position, directions[found], tri)
    uv = np.einsum("nk,nkc->nc", weights, lightmapped.uv[hit[found]])
    texture = lightmapped.texture[hit[found]]
    for t, page in enumerate(lightmapped.pages):
        mine = texture == t
        image[found[mine]] = sample_bilinear(page, uv[mine])
    return image.reshape(camera.height, camera.width)


def view_picture(view: np.ndarray) -> np.ndarray:
    """(H, W, 4) RGBA of a :func:`lightmap_view`: grey visibility, transparent where
    nothing is hit."""
    return np.dstack([np.nan_to_num(view)] * 3 + [~np.isnan(view)])


def _ray_barycentric(origin: np.ndarray, directions: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(N, 3) weights of the corners of each ray's hit triangle (Moller-Trumbore, float64)."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(directions, e2)
    det = np.einsum("nc,nc->n", e1, p)
    det = np.where(np.abs(det) < 1e-300, 1e-300, det)
    s = origin - tri[:, 0]
    u = np.einsum("nc,nc->n", s, p) / det
    v = np.einsum("nc,nc->n", directions, np.cross(s, e1)) / det
    u, v = np.clip(u, 0, 1), np.clip(v, 0, 1)
    return np.column_stack([1 - u - v, u, v])


#: the colour ramp of contact sheets (dark blue to yellow, perceptually ordered)
_RAMP = np.array([[0.05, 0.03, 0.2], [0.25, 0.1, 0.5], [0.6, 0.2, 0.45], [0.9, 0.45, 0.2],
                  [0.99, 0.9, 0.35]])


def colour_ramp(values: np.ndarray) -> np.ndarray:
    """(..., 3) RGB of values in [0, 1] on the contact sheets' ramp."""
    t = np.clip(np.nan_to_num(values), 0, 1) * (len(_RAMP) - 1)
    low = np.minimum(np.floor(t).astype(int), len(_RAMP) - 2)
    f = (t - low)[..., None]
    return _RAMP[low] * (1 - f) + _RAMP[low + 1] * f


def contact_sheet(lightmapped: LightmappedTriangles, gap: int = 8,
                  min_height: int = 512) -> np.ndarray:
    """(H, W, 3) RGB sheet: each lightmap page on the colour ramp, chart outlines
    (edges of one triangle only) in white, and a colour bar (0 at the bottom, 1 at
    the top) at the right.  Small pages are enlarged (each texel a square of
    pixels) to ``min_height``."""
    scale = max(1, -(-min_height // max(p.shape[0] for p in lightmapped.pages)))
    pages = [np.repeat(np.repeat(p, scale, axis=0), scale, axis=1) for p in lightmapped.pages]
    height = max(p.shape[0] for p in pages)
    bar = 16
    width = sum(p.shape[1] for p in pages) + gap * len(pages) + bar
    sheet = np.zeros((height, width, 3))
    x0 = 0
    for t, page in enumerate(pages):
        h, w = page.shape
        tile = colour_ramp(page)
        mine = lightmapped.uv[lightmapped.texture == t]
        for a, b in _outline(mine):
            _draw_line(tile, a * [w, h], b * [w, h])
        sheet[:h, x0:x0 + w] = tile
        x0 += w + gap
    sheet[:, -bar + 4:] = colour_ramp(np.linspace(1, 0, height))[:, None, :]
    return sheet


def _outline(uv: np.ndarray):
    """UV segments of the edges that only one triangle has: chart outlines."""
    edges = np.concatenate([uv[:, [0, 1]], uv[:, [1, 2]], uv[:, [2, 0]]])
    ends = np.round(edges * 1e6).astype(np.int64)
    swap = (ends[:, 0, 0] > ends[:, 1, 0]) | ((ends[:, 0, 0] == ends[:, 1, 0])
                                             & (ends[:, 0, 1] > ends[:, 1, 1]))
    ends[swap] = ends[swap][:, ::-1]  # each edge from its smaller end, whichever face
    _, first, counts = np.unique(ends.reshape(len(ends), 4), axis=0, return_index=True,
                                 return_counts=True)
    return edges[first[counts == 1]]


def _draw_line(image: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
    steps = int(np.ceil(np.abs(b - a).max())) + 1
    points = a + (b - a) * np.linspace(0, 1, steps)[:, None]
    x = np.clip(points[:, 0].astype(int), 0, image.shape[1] - 1)
    y = np.clip(points[:, 1].astype(int), 0, image.shape[0] - 1)
    image[y, x] = 1.0
