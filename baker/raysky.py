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
                      weighting: str) -> np.ndarray:
    """(N, S, 3) unit ray directions per texel, world frame (z up)."""
    base = hammersley(samples)
    shift = np.stack([hash_uniform(texel_ids, 2 * seed), hash_uniform(texel_ids, 2 * seed + 1)],
                     axis=-1)
    u = (base[None, :, :] + shift[:, None, :]) % 1.0
    phi = 2 * np.pi * u[..., 1]
    if weighting == "solid_angle":
        z = u[..., 0]  # uniform in z is uniform in solid angle
        r = np.sqrt(1 - z * z)
        return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)
    r = np.sqrt(u[..., 0])
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u[..., 0])], axis=-1)
    tangent, bitangent = _frame(normals)
    return (local[..., 0:1] * tangent[:, None] + local[..., 1:2] * bitangent[:, None]
            + local[..., 2:3] * normals[:, None])


def _frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents of unit normals (Duff et al. 2017, no branch on the pole)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    tangent = np.column_stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]])
    bitangent = np.column_stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]])
    return tangent, bitangent


def ray_sky_visibility(scene: RayScene, face_normals: np.ndarray, points: np.ndarray,
                       normals: np.ndarray, texel_ids: np.ndarray, samples: int,
                       weighting: str = "cosine", max_distance: float | None = None,
                       seed: int = 0, epsilon: float = 1e-4, progress=None) -> RayVisibility:
    """Sky visibility of texels by ray casting.

    Parameters
    ----------
    scene : RayScene
        The scene's triangles (scene-centred frame).
    face_normals : (F, 3) float
        Geometric normal of each triangle of ``scene`` (orientation decides
        back-face hits).
    points, normals : (N, 3) float64
        Texel positions (scene-centred) and unit normals.
    texel_ids : (N,) int
        Stable texel ids (they seed each texel's directions).
    samples : int
        Rays per texel.
    weighting : {'cosine', 'solid_angle'}
    max_distance : float or None
        Ray length in metres; None is infinite (sky visibility), a finite
        value gives ambient occlusion.
    seed : int
    epsilon : float
        Offset of the ray origins along the normal, metres.
    progress : callable(done, total), optional
    """
    n = len(points)
    visible = np.zeros(n, np.int64)
    traced = np.zeros(n, np.int64)
    back = np.zeros(n, np.int64)
    length = np.inf if max_distance is None else float(max_distance)
    batch = max(1, RAY_BATCH // samples)
    for start in range(0, n, batch):
        part = slice(start, min(n, start + batch))
        d = sample_directions(normals[part], texel_ids[part], samples, seed, weighting)
        if weighting == "cosine":
            candidate = d[..., 2] > 0  # below the horizon: the ground at infinity
        else:
            candidate = np.einsum("nsc,nc->ns", d, normals[part]) > 0
        texel, sample = np.nonzero(candidate)
        origins = points[part][texel] + normals[part][texel] * epsilon
        dirs = d[texel, sample]
        prim = scene.first_hit(origins, dirs, length)
        hit = prim >= 0
        is_back = np.zeros(len(prim), bool)
        is_back[hit] = np.einsum("nc,nc->n", dirs[hit], face_normals[prim[hit]]) > 0
        count = part.stop - part.start
        visible[part] = np.bincount(texel[~hit], minlength=count)
        traced[part] = np.bincount(texel, minlength=count)
        back[part] = np.bincount(texel[is_back], minlength=count)
        if progress is not None:
            progress(part.stop, n)
    return RayVisibility(visibility=visible / samples, inside=back * 2 > traced,
                         rays=int(traced.sum()))
