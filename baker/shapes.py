"""Generated meshes: the built-in demo scene and the closed-form test scenes.

All shapes are built directly in the internal world frame (z up, metres)
with flat-shaded faces (vertices split per face, normals given).
"""

from __future__ import annotations

import numpy as np

from .scene import MeshInstance, Scene


def _instance(name: str, vertices, faces, normals) -> MeshInstance:
    return MeshInstance(name=name, mesh_name=name,
                        vertices=np.asarray(vertices, dtype=np.float64),
                        faces=np.asarray(faces, dtype=np.int64),
                        normals=np.asarray(normals, dtype=np.float64),
                        to_world=np.eye(4))


def _quads(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat quads (Q, 4, 3), counter-clockwise seen from outside -> vertices, faces, normals."""
    q = len(corners)
    vertices = corners.reshape(-1, 3)
    base = 4 * np.arange(q)[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return vertices, faces, np.repeat(n, 4, axis=0)


def plane(name: str, size_x: float, size_y: float, centre=(0.0, 0.0, 0.0),
          tilt: float = 0.0) -> MeshInstance:
    """Rectangle facing +z, optionally tilted by ``tilt`` radians about the x axis."""
    hx, hy = size_x / 2, size_y / 2
    corners = np.array([[[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]]], float)
    c, s = np.cos(tilt), np.sin(tilt)
    rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    corners = corners @ rot.T + np.asarray(centre, float)
    return _instance(name, *_quads(corners))


def prism(name: str, polygon, z0: float, z1: float, fan_from: int = 0) -> MeshInstance:
    """Vertical prism over a counter-clockwise polygon (N, 2), from z0 to z1.

    Caps are triangulated as a fan from vertex ``fan_from``; the polygon must
    be star-shaped with respect to that vertex (true for boxes and L shapes).
    """
    poly = np.asarray(polygon, float)
    n = len(poly)
    nxt = np.roll(poly, -1, axis=0)
    sides = np.stack([np.column_stack([poly, np.full(n, z0)]),
                      np.column_stack([nxt, np.full(n, z0)]),
                      np.column_stack([nxt, np.full(n, z1)]),
                      np.column_stack([poly, np.full(n, z1)])], axis=1)
    vertices, faces, normals = _quads(sides)
    order = np.roll(np.arange(n), -fan_from)
    fan = np.column_stack([np.zeros(n - 2, int), np.arange(1, n - 1), np.arange(2, n)])
    top = np.column_stack([poly[order], np.full(n, z1)])
    bottom = np.column_stack([poly[order], np.full(n, z0)])
    v_all = [vertices, top, bottom]
    f_all = [faces, fan + len(vertices), fan[:, ::-1] + len(vertices) + n]
    n_all = [normals, np.tile([0.0, 0, 1], (n, 1)), np.tile([0.0, 0, -1], (n, 1))]
    return _instance(name, np.concatenate(v_all), np.concatenate(f_all), np.concatenate(n_all))


def box(name: str, lo, hi) -> MeshInstance:
    """Axis-aligned box between corners ``lo`` and ``hi``."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return prism(name, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)], z0, z1)


def pit_rim(name: str, radius: float, depth: float, outer: float, segments: int = 256) -> MeshInstance:
    """Flat floor disc of ``radius`` at z=0 inside a ring wall of height ``depth``.

    The ring's top is flat out to ``outer``; seen from the centre of the floor
    its inner rim is the horizon, at elevation atan(depth / radius) all round.
    """
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    inner, rim = radius * ring, outer * ring
    inner_next, rim_next = np.roll(inner, -1, 0), np.roll(rim, -1, 0)
    z = lambda xy, h: np.column_stack([xy, np.full(len(xy), h)])  # noqa: E731
    wall = np.stack([z(inner_next, 0), z(inner, 0), z(inner, depth), z(inner_next, depth)], 1)
    top = np.stack([z(inner, depth), z(rim, depth), z(rim_next, depth), z(inner_next, depth)], 1)
    vertices, faces, normals = _quads(np.concatenate([wall, top]))
    floor_v = np.concatenate([[[0.0, 0.0, 0.0]], z(inner, 0)])
    idx = np.arange(segments)
    floor_f = np.column_stack([np.zeros(segments, int), idx + 1, (idx + 1) % segments + 1])
    return _instance(name,
                     np.concatenate([vertices, floor_v]),
                     np.concatenate([faces, floor_f + len(vertices)]),
                     np.concatenate([normals, np.tile([0.0, 0, 1], (segments + 1, 1))]))


def heightfield(name: str, heights: np.ndarray, spacing: float, origin=(0.0, 0.0)) -> MeshInstance:
    """Terrain mesh of a (rows, columns) grid of heights, ``spacing`` metres apart.

    Vertices are shared and carry smooth normals (central differences), as a
    terrain would; row j lies at y = origin[1] + j * spacing.
    """
    rows, cols = heights.shape
    y, x = np.mgrid[0:rows, 0:cols].astype(float) * spacing
    vertices = np.column_stack([x.ravel() + origin[0], y.ravel() + origin[1], heights.ravel()])
    gy, gx = np.gradient(heights, spacing)
    normals = np.column_stack([-gx.ravel(), -gy.ravel(), np.ones(rows * cols)])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    i = (np.arange(rows - 1)[:, None] * cols + np.arange(cols - 1)[None, :]).ravel()
    faces = np.concatenate([np.column_stack([i, i + 1, i + cols + 1]),
                            np.column_stack([i, i + cols + 1, i + cols])])
    return _instance(name, vertices, faces, normals)


def demo_scene() -> Scene:
    """The seed paper's scene: an L-shaped building on a ground plane."""
    footprint = [(-10, -8), (10, -8), (10, -1), (-3, -1), (-3, 10), (-10, 10)]
    building = prism("L_building", footprint, 0.0, 12.0, fan_from=3)
    ground = plane("ground", 60.0, 60.0)
    return Scene(instances=[ground, building], name="demo")


def village_scene(folder) -> Scene:
    """The village of ``folder/*.glb`` (houses with eaves, a tree) on a ground plane.

    The ground is twice the village's extent, at its lowest point.  The tests
    and benchmarks bake it from ``tests/data/village``.
    """
    from pathlib import Path

    from .scene import load_scene

    instances = [inst for path in sorted(Path(folder).glob("*.glb"))
                 for inst in load_scene(path).instances]
    lo, hi = Scene(instances).bounds()
    centre, size = (lo + hi) / 2, 2 * (hi - lo)[:2].max()
    ground = plane("ground", size, size, centre=(centre[0], centre[1], lo[2]))
    return Scene(instances=instances + [ground], name="village")
