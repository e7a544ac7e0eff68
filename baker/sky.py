"""Exact integral of a uniform sky over a per-sector horizon profile (docs/method.md, "Sky integral").

Sector k (width dphi = 2 pi / K, centred on phi_k) sees the sky between a
lower elevation e_lo (the horizon, clamped by the tangent plane and 0: what
:func:`baker.horizon.horizon_elevation` returns) and an upper one e_hi
(pi/2, or the tangent plane when the normal points down).  With
n_h = |(n_x, n_y)| and c_k = cos(phi_k - phi_n):

cosine (Lambertian irradiance, open upward surface = 1)::

    E = (1/pi) sum_k [ n_z dphi (G0(e_lo) - G0(e_hi))
                       + n_h 2 sin(dphi/2) c_k (G1(e_lo) - G1(e_hi)) ]
    G0(e) = cos^2(e) / 2,   G1(e) = pi/4 - e/2 - sin(2e)/4

solid_angle (the paper's sky view factor, fraction of the upper hemisphere)::

    SVF = (1/K) sum_k (sin e_hi - sin e_lo)
"""

from __future__ import annotations

import numba
import numpy as np

WEIGHTINGS = ("cosine", "solid_angle")


def sky_visibility(elevation: np.ndarray, normals: np.ndarray, phi0: np.ndarray,
                   weighting: str = "cosine", hidden: np.ndarray | None = None) -> np.ndarray:
    """Visible fraction of a uniform sky per receiver.

    Parameters
    ----------
    elevation : (N, K) float
        Lower limit of the visible sky per azimuth, radians.
    normals : (N, 3) float
        Unit normals (z up).
    phi0 : (N,) float
        Azimuth of direction 0, radians; direction k is phi0 + 2 pi k / K.
    weighting : {'cosine', 'solid_angle'}
    hidden : (N,) float64, optional
        Sky hidden above the lower limits (by floating occluders of a layered
        height buffer), as a sum of :func:`sector_sky` terms; subtracted.

    Returns
    -------
    (N,) float64 in [0, 1]
        The sector rule can stray past [0, 1] by rounding (or a hair past the
        tangent plane within a sector): the result is clipped.
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    out = np.empty(len(elevation), np.float64)
    hidden = np.zeros(len(elevation)) if hidden is None else np.ascontiguousarray(hidden,
                                                                                   np.float64)
    _integrate(np.ascontiguousarray(elevation), np.ascontiguousarray(normals, np.float64),
               np.ascontiguousarray(phi0, np.float64), weighting == "cosine", hidden, out)
    return out


@numba.njit(cache=True, inline="always")
def _g0(e):
    c = np.cos(e)
    return 0.5 * c * c


@numba.njit(cache=True, inline="always")
def _g1(e):
    return np.pi / 4 - e / 2 - np.sin(2 * e) / 4


@numba.njit(cache=True, inline="always")
def sector_sky(e_lo, e_hi, nz, nh, c, dphi, chord, cosine):
    """Sky of one sector between elevations e_lo < e_hi, before normalisation.

    Cosine: ``nz dphi (G0(e_lo) - G0(e_hi)) + nh chord c (G1(e_lo) - G1(e_hi))``
    (divide the sum over sectors by pi); solid angle: ``sin e_hi - sin e_lo``
    (divide by K).
    """
    if cosine:
        return nz * dphi * (_g0(e_lo) - _g0(e_hi)) + nh * chord * c * (_g1(e_lo) - _g1(e_hi))
    return np.sin(e_hi) - np.sin(e_lo)


@numba.njit(parallel=True, cache=True)
def _integrate(elevation, normals, phi0, cosine, hidden, out):
    n, k = elevation.shape
    dphi = 2 * np.pi / k
    chord = 2 * np.sin(dphi / 2)
    for i in numba.prange(n):
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        nh = np.hypot(nx, ny)
        phin = np.arctan2(ny, nx)
        total = 0.0
        for j in range(k):
            e_lo = np.float64(elevation[i, j])
            c = np.cos(phi0[i] + j * dphi - phin)
            # facing down, the tangent plane is the upper limit of the visible band
            e_hi = np.arctan2(nh * c, -nz) if nz < 0 else np.pi / 2
            if e_hi <= e_lo:
                continue
            total += sector_sky(e_lo, e_hi, nz, nh, c, dphi, chord, cosine)
        total -= hidden[i]
        value = total / np.pi if cosine else total / k
        out[i] = min(1.0, max(0.0, value))
