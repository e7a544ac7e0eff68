"""Exact integral of a uniform sky over a per-sector horizon profile (DESIGN.md 3).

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

import numpy as np

WEIGHTINGS = ("cosine", "solid_angle")


def _g0(e):
    return 0.5 * np.cos(e) ** 2


def _g1(e):
    return np.pi / 4 - e / 2 - np.sin(2 * e) / 4


def sky_visibility(elevation: np.ndarray, normals: np.ndarray, phi0: np.ndarray,
                   weighting: str = "cosine") -> np.ndarray:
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

    Returns
    -------
    (N,) float64 in [0, 1]
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    k = elevation.shape[1]
    dphi = 2 * np.pi / k
    e_lo = elevation.astype(np.float64)
    nz = normals[:, 2:3]
    nh = np.hypot(normals[:, 0:1], normals[:, 1:2])
    c = np.cos(phi0[:, None] + dphi * np.arange(k) - np.arctan2(normals[:, 1:2],
                                                                  normals[:, 0:1]))
    e_hi = np.where(nz < 0, np.arctan2(nh * c, -nz), np.pi / 2)
    e_hi = np.maximum(e_hi, e_lo)  # an empty band contributes nothing
    if weighting == "cosine":
        value = (nz * dphi * (_g0(e_lo) - _g0(e_hi))
                 + nh * (2 * np.sin(dphi / 2)) * c * (_g1(e_lo) - _g1(e_hi))).sum(axis=1) / np.pi
    else:
        value = (np.sin(e_hi) - np.sin(e_lo)).sum(axis=1) / k
    # the sector rule can stray by rounding (or a hair past the tangent plane)
    return np.clip(value, 0.0, 1.0)
