"""The error of a bake, estimated against rays on a sample of its own texels.

Every horizon or hybrid bake traces rays for a small random sample of its
texels, stratified by mesh (each mesh gets texels in proportion to its count,
and at least a few), and estimates how far its visibility lies from the
visibility rays would give, over all texels:

* each sampled texel is traced twice, with ``samples / 2`` rays and two
  seeds, giving two independent estimates ``a`` and ``b`` of its true
  visibility; their mean ``r`` is the reference;
* the squared difference ``(v - r)^2`` overstates the squared error by the
  reference's own noise, whose expectation ``(a - b)^2 / 4`` is subtracted:
  ``MSE = mean((v - r)^2 - (a - b)^2 / 4)``, an unbiased estimate;
* the RMSE is its square root (0 when noise makes the estimate negative),
  with a 99% interval from a bootstrap over the sampled texels (a 95%
  one is too narrow for errors this skewed: a few texels far off carry much
  of the squared error, and a sample that misses them reads low; over 300
  samples of delft's and the village's bakes, 95% percentile intervals held
  the true RMSE 93% of the time, 99% ones 99% and 98%);
* the mean |d| is ``mean(|v - r|)``, which the reference's noise can only
  raise: an upper estimate, reported with its bootstrap interval.

Texels the rays find inside geometry (which dilation refills) are left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .raysky import ray_sky_visibility

#: bootstrap resamples of the interval
BOOTSTRAP = 1000
#: level of the intervals
CONFIDENCE = 0.99
#: texels each mesh gets at least (fewer where it has fewer)
MIN_PER_MESH = 20


@dataclass
class ErrorEstimate:
    """An estimate of a bake's error against rays.

    Attributes
    ----------
    texels : int
        Texels traced (inside ones excluded).
    rmse, rmse_low, rmse_high : float
        Estimated RMSE and its :data:`CONFIDENCE` interval.
    mean_abs, mean_abs_low, mean_abs_high : float
        Mean |d| (an upper estimate) and its :data:`CONFIDENCE` interval.
    """

    texels: int
    rmse: float
    rmse_low: float
    rmse_high: float
    mean_abs: float
    mean_abs_low: float
    mean_abs_high: float

    def to_dict(self) -> dict:
        return dict(vars(self))


def sample_texels(texel_mesh: np.ndarray, count: int, seed: int) -> np.ndarray:
    """Indices of about ``count`` texels, stratified by mesh: each mesh in proportion to
    its texels, at least :data:`MIN_PER_MESH` (or all it has); sorted."""
    rng = np.random.default_rng(seed)
    chosen = []
    total = len(texel_mesh)
    for mesh in np.unique(texel_mesh):
        mine = np.flatnonzero(texel_mesh == mesh)
        want = min(len(mine), max(MIN_PER_MESH, int(round(count * len(mine) / total))))
        chosen.append(rng.choice(mine, size=want, replace=False))
    return np.sort(np.concatenate(chosen)) if chosen else np.zeros(0, np.int64)


def estimate_error(visibility: np.ndarray, first: np.ndarray, second: np.ndarray,
                   seed: int = 0) -> ErrorEstimate:
    """The estimate (see the module notes) from the bake's visibility of N texels and
    two independent ray estimates of each, all (N,) float."""
    d = visibility - (first + second) / 2
    noise = (first - second) ** 2 / 4
    n = len(d)
    if n == 0:
        nan = float("nan")
        return ErrorEstimate(0, nan, nan, nan, nan, nan, nan)
    rng = np.random.default_rng(seed)
    resample = rng.integers(0, n, size=(BOOTSTRAP, n))
    mse = (d * d - noise)[resample].mean(axis=1)
    rmse = np.sqrt(np.maximum(mse, 0.0))
    mean_abs = np.abs(d)[resample].mean(axis=1)
    tails = [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)]
    low, high = np.percentile(rmse, tails)
    abs_low, abs_high = np.percentile(mean_abs, tails)
    return ErrorEstimate(
        texels=n, rmse=float(np.sqrt(max(float(np.mean(d * d - noise)), 0.0))),
        rmse_low=float(low), rmse_high=float(high), mean_abs=float(np.abs(d).mean()),
        mean_abs_low=float(abs_low), mean_abs_high=float(abs_high))


def traced_pair(ray_scene, face_cross, origins, normals, texel_ids, samples: int,
                weighting: str, max_distance, seed: int):
    """Two independent ray estimates of each texel's visibility from ``origins`` (see
    :func:`baker.raysky.ray_sky_visibility`), ``samples // 2`` rays each (seeds
    ``seed`` and ``seed + 1``), and whether either found it inside geometry;
    returns (first, second, inside, rays)."""
    half = max(1, samples // 2)
    runs = [ray_sky_visibility(ray_scene, face_cross, origins, normals, texel_ids, half,
                               weighting, max_distance, s) for s in (seed, seed + 1)]
    return (runs[0].visibility, runs[1].visibility, runs[0].inside | runs[1].inside,
            runs[0].rays + runs[1].rays)
