"""Accuracy against references: closed-form cases and the extremes, as one table.

    python benchmarks/accuracy.py

For each closed-form case of baker.closed_form (the scenes and exact values
of tests/test_closed_form.py): the max and mean |error| of the horizon bake
(64 directions) and of the Embree bake (256 samples), both weightings.  Then
the invariance checks: the demo scene moved by 1e5-1e7 m, scaled by 1e-3 and
1e3 (texel density scaled too) and turned a quarter about the up axis, each
against the untouched bake (max and mean |difference|, share of texels equal
to 1e-6).
"""

from __future__ import annotations


import numpy as np

from baker import shapes
from baker.closed_form import CASES, K, bake_case
from baker.config import config_from_overrides
from baker.pipeline import bake


def _row(label, d):
    d = np.abs(d)
    print(f"{label:<44} {d.max():10.2e} {d.mean():10.2e} {(d < 1e-6).mean():8.1%}")


def main() -> None:
    print(f"{'closed-form case':<44} {'max|err|':>10} {'mean|err|':>10} {'exact':>8}")
    for name, case in CASES.items():
        for weighting in ("cosine", "solid_angle"):
            value, exact, _, _ = bake_case(case, weighting, directions=K)
            _row(f"{name} {weighting} horizon K={K}", value - exact)
            value, exact, _, _ = bake_case(case, weighting, method="embree", samples=256)
            _row(f"{name} {weighting} embree S=256", value - exact)

    demo = shapes.demo_scene()
    turn = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    print(f"\n{'invariance (demo scene)':<44} {'max|d|':>10} {'mean|d|':>10} {'<1e-6':>8}")
    def run(scene, **settings):
        return bake(scene, config_from_overrides(settings)).visibility

    for method in ("horizon", "embree"):
        reference = run(demo, method=method, samples=64)
        for offset in (1e5, 1e6, 1e7):
            m = np.eye(4)
            m[:3, 3] = (offset, -0.7 * offset, 0.01 * offset)
            moved = run(demo.transformed(m), method=method, samples=64)
            _row(f"{method} moved by {offset:.0e} m", moved - reference)
        for scale in (1e-3, 1e3):
            scaled = run(demo.transformed(np.diag([scale, scale, scale, 1.0])), method=method,
                         samples=64, texels_per_unit=2 / scale)
            _row(f"{method} scaled by {scale:g}", scaled - reference)
        turned = run(demo.transformed(turn), method=method, samples=64)
        _row(f"{method} turned 90 degrees", turned - reference)


if __name__ == "__main__":
    main()
