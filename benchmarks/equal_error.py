"""The horizon bake's time against the Embree bake of the same RMSE, on one scene.

    python benchmarks/equal_error.py [--scene delft] [--set KEY=VALUE ...]
        [--embree-samples 128,192,256,384] [--rounds 3] [--reference-samples 4096]

Bakes the horizon search (default settings plus ``--set``) and Embree at
each of ``--embree-samples``, in ``--rounds`` interleaved rounds (this
machine's speed drifts by tens of percent within minutes; interleaving gives
every bake the same drift), and keeps each bake's fastest round.  Every bake
is measured against the reference of ``baker tradeoff`` (Embree at
``--reference-samples``, seed 1, cached in ``$BAKER_CACHE_DIR/reference/``).

Prints one row per bake (RMSE, seconds: its stages summed), then Embree's
time at the horizon bake's RMSE, interpolated log-log between the two
Embree bakes around it, and the ratio of the two times (issue 8 asks for
at most 0.8 on delft at the default settings).  The scenes are those of
``benchmarks/scenes.py``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from scenes import SCENES

from baker.config import apply_overrides, config_from_dict, config_from_overrides
from baker.tradeoff import SweepPoint, reference_config, sweep


def embree_seconds_at(rmse: float, embree: list[tuple[float, float]]) -> float | None:
    """Embree's seconds at ``rmse``, log-log between the (rmse, seconds) points around it;
    None outside their range."""
    embree = sorted(embree, reverse=True)  # falling error
    for (e0, s0), (e1, s1) in zip(embree, embree[1:]):
        if e1 <= rmse <= e0:
            w = np.log(rmse / e0) / np.log(e1 / e0) if e1 != e0 else 0.0
            return float(np.exp(np.log(s0) + w * (np.log(s1) - np.log(s0))))
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="delft", choices=sorted(SCENES))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--embree-samples", default="128,192,256,384")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--reference-samples", type=int, default=4096)
    args = parser.parse_args()
    loader, settings = SCENES[args.scene]
    scene = loader()
    base = config_from_overrides(settings)
    overrides = dict(item.split("=", 1) for item in args.set)
    horizon = SweepPoint({"method": "horizon", **overrides},
                         config_from_dict(apply_overrides(base.to_dict(), {
                             "method": "horizon", **overrides}, "--set"), "--set"))
    points = [horizon] + [
        SweepPoint({"method": "embree", "samples": s},
                   config_from_dict(apply_overrides(base.to_dict(), {
                       "method": "embree", "samples": s}, "embree"), "embree"))
        for s in map(int, args.embree_samples.split(","))]
    cache = Path(os.environ.get("BAKER_CACHE_DIR") or Path.home() / ".cache" / "baker")
    summary = sweep(scene, points * args.rounds,
                    reference_config(base, {"samples": args.reference_samples}),
                    cache_dir=cache)
    fastest = {}
    for row in summary["points"]:
        old = fastest.get(row["label"])
        if old is None or row["seconds"] < old["seconds"]:
            fastest[row["label"]] = row
    print(f"{args.scene}: fastest of {args.rounds} interleaved rounds, against Embree at "
          f"{args.reference_samples} samples")
    print(f"{'bake':<40} {'RMSE':>8} {'seconds':>8}")
    for label, row in fastest.items():
        print(f"{label:<40} {row['errors']['overall']['rmse']:8.4f} {row['seconds']:8.2f}")
    mine = fastest[horizon.label]
    rmse = mine["errors"]["overall"]["rmse"]
    rays = embree_seconds_at(rmse, [(r["errors"]["overall"]["rmse"], r["seconds"])
                                    for r in fastest.values() if r["method"] == "embree"])
    if rays is None:
        print(f"the Embree bakes do not bracket RMSE {rmse:.4f}: widen --embree-samples")
    else:
        print(f"Embree at RMSE {rmse:.4f}: {rays:.2f} s (interpolated); horizon "
              f"{mine['seconds']:.2f} s, ratio {mine['seconds'] / rays:.2f}")


if __name__ == "__main__":
    main()
