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
    """

    def __init__(self, triangles: np.ndarray):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self._scene, np.ascontiguousarray(triangles, np.float32))
        # embree commits the scene on the first run(); do it here, single-threaded
        self._scene.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32),
                        query="OCCLUDED", output=False)

    def occluded(self, origins: np.ndarray, directions: np.ndarray,
                 max_distance: float = np.inf) -> np.ndarray:
        """(N,) bool: does the ray from each origin along each direction hit anything?"""
        n = len(origins)
        hit = np.empty(n, bool)

        def run(start):
            stop = min(n, start + RAY_CHUNK)
            o = np.ascontiguousarray(origins[start:stop], np.float32)
            d = np.ascontiguousarray(directions[start:stop], np.float32)
            # embreex overwrites dists in place: always pass a fresh array
            dists = np.full(stop - start, min(max_distance, 3.0e38), np.float32)
            # OCCLUDED with output=False: 0 = occluded, -1 = clear (DESIGN.md 6)
            hit[start:stop] = self._scene.run(o, d, dists=dists, query="OCCLUDED",
                                              output=False) == 0

        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            list(pool.map(run, range(0, n, RAY_CHUNK)))
        return hit
