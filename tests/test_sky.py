"""Sky integral over a horizon profile, against direct numerical integration."""

from __future__ import annotations

import numpy as np
import pytest

from baker.sky import sky_visibility


def _brute_integral(normal, horizon, weighting, n_phi=2048, n_e=2048):
    """Midpoint-rule integral over the sky above ``horizon(phi)``, where n . w > 0."""
    phi = (np.arange(n_phi) + 0.5) * 2 * np.pi / n_phi
    e = (np.arange(n_e) + 0.5) * (np.pi / 2) / n_e
    P, E = np.meshgrid(phi, e, indexing="ij")
    w = np.stack([np.cos(E) * np.cos(P), np.cos(E) * np.sin(P), np.sin(E)], -1)
    visible = (E > horizon(P)) & (w @ normal > 0)
    d_omega = np.cos(E) * (2 * np.pi / n_phi) * (np.pi / 2 / n_e)
    if weighting == "cosine":
        return (np.where(visible, w @ normal, 0) * d_omega).sum() / np.pi
    return (visible * d_omega).sum() / (2 * np.pi)


def _lower_limit(normal, phi, horizon):
    """What the search returns: max(horizon, tangent plane, 0) per azimuth."""
    nh_c = normal[0] * np.cos(phi) + normal[1] * np.sin(phi)
    if normal[2] > 0:
        tangent = np.arctan2(-nh_c, normal[2])
    else:
        tangent = np.where(nh_c > 0, 0.0, np.pi / 2)
    return np.maximum(np.maximum(horizon(phi), tangent), 0.0)


@pytest.mark.parametrize("weighting", ["cosine", "solid_angle"])
@pytest.mark.parametrize("normal", [(0, 0, 1), (0.6, 0, 0.8), (0, 1, 0), (0.5, 0.5, -0.7071)])
def test_sector_rule_converges_to_the_integral(weighting, normal):
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    horizon = lambda phi: 0.3 + 0.2 * np.sin(3 * phi)  # noqa: E731
    k = 1024
    phi0 = np.array([0.01])
    phi = phi0[0] + 2 * np.pi * np.arange(k) / k
    elevation = _lower_limit(normal, phi, horizon)[None, :].astype(np.float32)
    value = sky_visibility(elevation, normal[None, :], phi0, weighting)[0]
    assert value == pytest.approx(_brute_integral(normal, horizon, weighting), abs=2e-3)


def test_open_sky_values():
    up = np.array([[0.0, 0, 1]])
    flat = np.zeros((1, 8), np.float32)
    assert sky_visibility(flat, up, np.zeros(1), "cosine")[0] == pytest.approx(1.0, abs=1e-12)
    assert sky_visibility(flat, up, np.zeros(1), "solid_angle")[0] == pytest.approx(1.0)
    # no sky at all
    closed = np.full((1, 8), np.pi / 2, np.float32)
    assert sky_visibility(closed, up, np.zeros(1), "cosine")[0] == 0.0


def test_uniform_horizon_closed_form():
    """Level receiver, horizon e all round: cosine gives cos^2 e, solid angle 1 - sin e."""
    e = 0.5
    elevation = np.full((1, 16), e, np.float32)
    up = np.array([[0.0, 0, 1]])
    assert sky_visibility(elevation, up, np.zeros(1), "cosine")[0] == pytest.approx(
        np.cos(e) ** 2, rel=1e-6)
    assert sky_visibility(elevation, up, np.zeros(1), "solid_angle")[0] == pytest.approx(
        1 - np.sin(e), rel=1e-6)


def test_rejects_unknown_weighting():
    with pytest.raises(ValueError, match="weighting"):
        sky_visibility(np.zeros((1, 4)), np.array([[0, 0, 1.0]]), np.zeros(1), "area")
