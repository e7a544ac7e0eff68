"""Closed-form sky visibility cases: generated scenes with exact answers.

The tests (``tests/test_closed_form.py``) and the accuracy benchmark
(``benchmarks/accuracy.py``) bake these and compare every selected texel
with the exact value at that texel's own position (docs/method.md, "Closed-
form cases").  "Infinite" walls are 300-400 m long next to receivers within
15 m of their middle: the sky they leave out lies below 1.2 degrees of
elevation over under 3 degrees of azimuth, a truncation error below 1e-4.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import shapes
from .config import config_from_overrides
from .pipeline import bake
from .scene import Scene

#: directions the horizon cases are baked with
K = 64


def wall_reference(d, h, weighting):
    """Ground point at distance d from an infinite wall of height h."""
    if weighting == "cosine":
        return (1 + 1 / np.sqrt(1 + (h / d) ** 2)) / 2
    return 1 - np.arctan(h / d) / np.pi


def canyon_reference(d1, d2, h, weighting):
    """Ground point between two infinite walls of height h at distances d1 and d2.

    Each wall blocks its half of the sky below atan(h / d); at the centre this
    is the table's 1 / sqrt(1 + a^2) and 1 - (2 / pi) atan(a), a = 2H / W.
    """
    if weighting == "cosine":
        return 0.5 / np.sqrt(1 + (h / d1) ** 2) + 0.5 / np.sqrt(1 + (h / d2) ** 2)
    return 1 - (np.arctan(h / d1) + np.arctan(h / d2)) / np.pi


def pit_reference(r, radius, depth, weighting, samples=4096):
    """Floor point at distance r from the centre of a circular pit.

    The horizon in azimuth phi is the rim at distance rho(phi); the integral
    over phi is done numerically (midpoint rule, 4096 azimuths, error < 1e-9).
    At r = 0 it is the table's R^2 / (R^2 + D^2) and 1 - D / sqrt(R^2 + D^2).
    """
    phi = (np.arange(samples) + 0.5) * 2 * np.pi / samples
    r = np.asarray(r, float)[:, None]
    rho = -r * np.cos(phi) + np.sqrt(radius**2 - (r * np.sin(phi)) ** 2)
    if weighting == "cosine":
        return (rho**2 / (rho**2 + depth**2)).mean(axis=1)
    return (1 - depth / np.sqrt(rho**2 + depth**2)).mean(axis=1)


@dataclass
class Case:
    """A generated scene, which texels to check, and their exact values."""

    build: Callable[[], list]
    select: Callable[[object, np.ndarray], np.ndarray]
    exact: Callable[[np.ndarray, str], np.ndarray]
    horizon_max_error: float
    horizon_max_bias: float = 1.0
    settings: dict | None = None
    min_texels: int = 100


def _ground(result, pos):
    return (result.texels.normal[:, 2] > 0.999) & (np.abs(pos[:, 2]) < 1e-6)


def _tilt_exact(s):
    return lambda pos, w: np.full(len(pos), (1 + np.cos(s)) / 2 if w == "cosine" else 1 - s / np.pi)


H_WALL, H_CANYON, W_CANYON, R_PIT, D_PIT = 4.0, 6.0, 10.0, 5.0, 3.0

CASES = {
    "open_plane": Case(
        build=lambda: [shapes.plane("open", 20, 20)],
        select=lambda r, p: np.ones(len(p), bool),
        exact=lambda p, w: np.ones(len(p)), horizon_max_error=1e-12),
    # the plane never rises above its own tangent plane (slope-scaled receiver
    # offset): only the sector rule's error remains, ~1e-4 at 64 directions
    "tilted_plane_0.3": Case(
        build=lambda: [shapes.plane("tilted", 20, 20, tilt=0.3)],
        select=lambda r, p: np.ones(len(p), bool), exact=_tilt_exact(0.3), horizon_max_error=1e-3),
    "tilted_plane_1.0": Case(
        build=lambda: [shapes.plane("tilted", 20, 20, tilt=1.0)],
        select=lambda r, p: np.ones(len(p), bool), exact=_tilt_exact(1.0), horizon_max_error=1e-3),
    "vertical_wall_open_ground": Case(
        build=lambda: [shapes.box("block", (-5, -5, 0), (5, 5, 10)),
                       shapes.plane("ground", 60, 60)],
        select=lambda r, p: (np.abs(r.texels.normal[:, 2]) < 1e-9) & (p[:, 2] > 0.5)
        & (p[:, 2] < 9.5),
        exact=lambda p, w: np.full(len(p), 0.5), horizon_max_error=2e-3, min_texels=1000),
    "long_wall": Case(
        build=lambda: [shapes.box("wall", (-0.2, -200, 0), (0.0, 200, H_WALL)),
                       shapes.plane("ground", 30, 40, centre=(15, 0, 0))],
        select=lambda r, p: _ground(r, p) & (p[:, 0] > 2) & (p[:, 0] < 28) & (np.abs(p[:, 1]) < 15),
        exact=lambda p, w: wall_reference(p[:, 0], H_WALL, w),
        horizon_max_error=0.01, horizon_max_bias=0.002, settings={"cell_size": 0.125},
        min_texels=3000),
    "street_canyon": Case(
        build=lambda: [
            shapes.box("west", (-W_CANYON / 2 - 0.5, -150, 0), (-W_CANYON / 2, 150, H_CANYON)),
            shapes.box("east", (W_CANYON / 2, -150, 0), (W_CANYON / 2 + 0.5, 150, H_CANYON)),
            shapes.plane("street", W_CANYON, 20)],
        select=lambda r, p: _ground(r, p) & (np.abs(p[:, 0]) < W_CANYON / 2 - 1)
        & (np.abs(p[:, 1]) < 8),
        exact=lambda p, w: canyon_reference(W_CANYON / 2 - p[:, 0], W_CANYON / 2 + p[:, 0],
                                            H_CANYON, w),
        horizon_max_error=0.01, horizon_max_bias=0.006, settings={"cell_size": 0.125},
        min_texels=400),
    "circular_pit": Case(
        build=lambda: [shapes.pit_rim("pit", R_PIT, D_PIT, outer=20.0)],
        select=lambda r, p: _ground(r, p) & (np.hypot(p[:, 0], p[:, 1]) < R_PIT - 1),
        exact=lambda p, w: pit_reference(np.hypot(p[:, 0], p[:, 1]), R_PIT, D_PIT, w),
        horizon_max_error=0.01, horizon_max_bias=0.006,
        settings={"texels_per_unit": 4, "cell_size": 0.125}, min_texels=500),
}


def bake_case(case: Case, weighting: str, **settings):
    """Bake a case: (baked values, exact values, the BakeResult, the selection mask).

    ``settings`` are ``--set``-style overrides over the case's own.
    """
    scene = Scene(instances=case.build(), name="case")
    result = bake(scene, config_from_overrides(
        {"weighting": weighting, **(case.settings or {}), **settings}))
    pos = result.texels.position + result.centre
    sel = case.select(result, pos)
    if sel.sum() < case.min_texels:
        raise AssertionError(f"only {sel.sum()} texels selected, expected {case.min_texels}")
    return result.visibility[sel], case.exact(pos[sel], weighting), result, sel
