"""Ray queries against the scene with Embree (embreex).

Embree works in float32, so the scene is given in the scene-centred frame
(small coordinates) and origins are offset from surfaces by the caller
(embreex has no tnear).  One ``run`` uses one thread but releases the GIL,
so chunks go to a thread pool that uses every core.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

#: rays per embree call: bounds the float32 ray arrays held at once
RAY_CHUNK = 1 << 16


class RayScene:
    """An Embree scene of triangles.

    Parameters
    ----------
    triangles : (F, 3, 3) float
        Corner positions in the scene-centred frame, metres.
    threads : int, optional
        Threads tracing at once; None uses every core.
    """

    def __init__(self, triangles: np.ndarray, threads: int | None = None):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.threads = threads or os.cpu_count() or 1
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self._scene, np.ascontiguousarray(triangles, np.float32))
        # embree commits the scene on the first run(); do it here, single-threaded
        self._scene.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32),
                        query="OCCLUDED", output=False)

    def occluded(self, origins: np.ndarray, directions: np.ndarray,
                 max_distance: float = np.inf) -> np.ndarray:
        """(N,) bool: does the ray from each origin along each direction hit anything?"""
        # embreex: OCCLUDED with output=True returns garbage; output=False gives 0 = occluded, -1 = clear
        return self._run(origins, directions, max_distance, "OCCLUDED") == 0

    def first_hit(self, origins: np.ndarray, directions: np.ndarray,
                  max_distance: float = np.inf) -> np.ndarray:
        """(N,) int32: index of the first triangle each ray hits, -1 for none."""
        return self._run(origins, directions, max_distance, "INTERSECT")

    def _run(self, origins, directions, max_distance, query) -> np.ndarray:
        n = len(origins)
        out = np.empty(n, np.int32)

        def run(start):
            stop = min(n, start + RAY_CHUNK)
            o = np.ascontiguousarray(origins[start:stop], np.float32)
            d = np.ascontiguousarray(directions[start:stop], np.float32)
            # embreex overwrites dists in place: always pass a fresh array
            dists = np.full(stop - start, min(max_distance, 3.0e38), np.float32)
            out[start:stop] = self._scene.run(o, d, dists=dists, query=query, output=False)

        with ThreadPoolExecutor(max_workers=self.threads) as pool:
            list(pool.map(run, range(0, n, RAY_CHUNK)))
        return out


def surface_points(points: np.ndarray, normals: np.ndarray, face_normals: np.ndarray,
                   epsilon: float) -> np.ndarray:
    """Where a texel sees from: its point moved ``epsilon`` off its surface.

    The move is along the face's (geometric) normal, turned to the side its
    shading normal is on (winding says nothing of the side seen).  Not along
    the shading normal: that can lie in the face's plane or lean past it
    (smooth normals over a crease; a gable wall carrying a roof's normals),
    and would leave the point on or behind the very surface it lies on, where
    every ray meets that surface at once.  Rays and the horizon search see
    from the same points.

    Parameters
    ----------
    points, normals, face_normals : (N, 3) float64
        Texel positions, unit shading normals and unit face normals.
    epsilon : float
        Metres (:func:`surface_epsilon`).
    """
    side = np.where(np.einsum("ij,ij->i", normals, face_normals) < 0.0, -epsilon, epsilon)
    return points + face_normals * side[:, None]


def surface_epsilon(extent: float, texel_size: float) -> float:
    """Distance to move ray origins off a surface (embreex has no tnear).

    Scale-aware: a thousandth of a texel, plus enough float32 steps at the
    scene's extent (coordinates are scene-centred) to clear rounding.
    """
    return 1e-3 * texel_size + 4e-6 * extent
