"""Sky visibility by rays (Embree): the comparison bake of the horizon search.

The quantity is the horizon bake's, so the two compare texel for texel:

* ``cosine``: directions cosine-distributed about the normal; the estimate is
  the fraction that reach the sky, which is the irradiance of a uniform sky
  normalised so that open ground gives 1;
* ``solid_angle``: directions uniform over the upper hemisphere; the estimate
  is the fraction that lie above the tangent plane and reach the sky.

Only the upper hemisphere is sky: a ray heading below the horizon is blocked
(by the ground at infinity), as the horizon search clamps elevations at 0.
Directions are a Hammersley set shifted per texel by a hash of (seed, texel)
(Cranley-Patterson rotation): stratified, and reproducible bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .rays import RayScene
from .sequences import hammersley, hash_uniform

#: rays per batch: bounds the float32 ray arrays (24 bytes a ray, plus hits)
RAY_BATCH = 1 << 20


@dataclass
class RayVisibility:
    """Result of :func:`ray_sky_visibility` for N texels.

    Attributes
    ----------
    visibility : (N,) float64
        Fraction of the samples that reach the sky.
    inside : (N,) bool
        More than half of the traced rays hit back faces: the texel lies inside
        geometry and its value is meaningless (dilation replaces it).
    rays : int
        Rays traced (directions below the horizon or the tangent plane are
        known to be blocked and are not traced).
    """

    visibility: np.ndarray
    inside: np.ndarray
    rays: int


def sample_directions(normals: np.ndarray, texel_ids: np.ndarray, samples: int, seed: int,
                      weighting: str, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """Ray directions per texel and which of them can reach the sky.

    Returns
    -------
    directions : (N, S, 3) unit vectors, world frame (z up), of ``dtype``
    sky : (N, S) bool
        False for directions below the horizon (cosine) or below the tangent
        plane (solid angle): blocked without tracing.
    """
    shift = np.stack([hash_uniform(texel_ids, 2 * seed), hash_uniform(texel_ids, 2 * seed + 1)],
                     axis=-1)
    directions = np.empty((len(normals), samples, 3), dtype)
    sky = np.empty((len(normals), samples), np.bool_)
    _directions(np.ascontiguousarray(normals, np.float64), shift, hammersley(samples),
                weighting == "cosine", directions, sky)
    return directions, sky


@numba.njit(cache=True)
def _tally(texel, prim, dirs, face_normals, visible, back):
    """Per texel: rays that reached the sky, and rays that hit a back face."""
    for r in range(len(prim)):
        p = prim[r]
        if p < 0:
            visible[texel[r]] += 1
        elif (dirs[r, 0] * face_normals[p, 0] + dirs[r, 1] * face_normals[p, 1]
              + dirs[r, 2] * face_normals[p, 2]) > 0.0:
            back[texel[r]] += 1


@numba.njit(parallel=True, cache=True)
def _directions(normals, shift, base, cosine, out, sky):
    for i in numba.prange(len(normals)):
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        # orthonormal tangents without a branch at the pole (Duff et al. 2017)
        sign = 1.0 if nz >= 0.0 else -1.0
        a = -1.0 / (sign + nz)
        b = nx * ny * a
        tx, ty, tz = 1.0 + sign * nx * nx * a, sign * b, -sign * nx
        bx, by, bz = b, sign + ny * ny * a, -ny
        for s in range(base.shape[0]):
            u = (base[s, 0] + shift[i, 0]) % 1.0
            phi = 2.0 * np.pi * ((base[s, 1] + shift[i, 1]) % 1.0)
            if cosine:
                r = np.sqrt(u)
                lx, ly, lz = r * np.cos(phi), r * np.sin(phi), np.sqrt(1.0 - u)
                dx = lx * tx + ly * bx + lz * nx
                dy = lx * ty + ly * by + lz * ny
                dz = lx * tz + ly * bz + lz * nz
                sky[i, s] = dz > 0.0  # below the horizon: the ground at infinity
            else:
                r = np.sqrt(1.0 - u * u)  # uniform in z is uniform in solid angle
                dx, dy, dz = r * np.cos(phi), r * np.sin(phi), u
                sky[i, s] = dx * nx + dy * ny + dz * nz > 0.0
            out[i, s, 0] = dx
            out[i, s, 1] = dy
            out[i, s, 2] = dz


def ray_sky_visibility(scene: RayScene, face_normals: np.ndarray, origins: np.ndarray,
                       normals: np.ndarray, texel_ids: np.ndarray, samples: int,
                       weighting: str = "cosine", max_distance: float | None = None,
                       seed: int = 0, progress=None) -> RayVisibility:
    """Sky visibility of texels by ray casting.

    Parameters
    ----------
    scene : RayScene
        The scene's triangles (scene-centred frame).
    face_normals : (F, 3) float
        Geometric normal of each triangle of ``scene`` (orientation decides
        back-face hits).
    origins : (N, 3) float64
        Where the texels see from (scene-centred): their positions moved off
        the surface (:func:`baker.rays.surface_points`).
    normals : (N, 3) float64
        Unit shading normals: they orient each texel's hemisphere.
    texel_ids : (N,) int
        Stable texel ids (they seed each texel's directions).
    samples : int
        Rays per texel.
    weighting : {'cosine', 'solid_angle'}
    max_distance : float or None
        Ray length in metres; None is infinite (sky visibility), a finite
        value gives ambient occlusion.
    seed : int
    progress : callable(done, total), optional
    """
    n = len(origins)
    visible = np.zeros(n, np.int64)
    traced = np.zeros(n, np.int64)
    back = np.zeros(n, np.int64)
    length = np.inf if max_distance is None else float(max_distance)
    batch = max(1, RAY_BATCH // samples)
    for start in range(0, n, batch):
        part = slice(start, min(n, start + batch))
        d, sky = sample_directions(normals[part], texel_ids[part], samples, seed, weighting,
                                   np.float32)
        count = part.stop - part.start
        per_texel = sky.sum(axis=1)
        texel = np.repeat(np.arange(count), per_texel)
        starts = origins[part].astype(np.float32)[texel]
        dirs = d[sky]
        prim = scene.first_hit(starts, dirs, length)
        traced[part] = per_texel
        _tally(texel, prim, dirs, face_normals, visible[part], back[part])
        if progress is not None:
            progress(part.stop, n)
    return RayVisibility(visibility=visible / samples, inside=back * 2 > traced,
                         rays=int(traced.sum()))
