"""Does a bake's error estimate hold its true error?  Twenty seeds on each shared scene.

    python benchmarks/estimate_intervals.py [--scenes delft,TestScene,village] [--seeds 20]
        [--reference-samples 4096] [--set KEY=VALUE ...]

For each scene (``benchmarks/scenes.py``) this bakes the default settings
(plus ``--set``) once per ``estimate_seed`` 0 to ``--seeds - 1`` (the bake is
the same every time; the texels and rays of its estimate differ) and
measures the bake against the Embree reference at ``--reference-samples``
(cached as ``baker tradeoff`` caches it).  It prints, per scene, the RMSE
measured against the reference, the estimates' range, and in how many of the
seeds the estimate's 95% interval holds the measured RMSE (the error
estimate's promise: at least 19 of 20).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import yaml
from scenes import SCENES

from baker.config import config_from_overrides
from baker.tradeoff import grid_points, reference_config, sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--reference-samples", type=int, default=4096)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    cache = Path(os.environ.get("BAKER_CACHE_DIR") or Path.home() / ".cache" / "baker")
    overrides = {k: yaml.safe_load(v) for k, _, v in (o.partition("=") for o in args.overrides)}
    print(f"{'scene':<10} {'measured':>9} {'estimates':>17} {'held':>6}")
    for name in args.scenes.split(","):
        loader, settings = SCENES[name]
        base = config_from_overrides(settings)
        points = grid_points([{**overrides, "estimate_seed": list(range(args.seeds))}], base)
        summary = sweep(loader(), points, reference_config(base, {
            "samples": args.reference_samples}), cache_dir=cache)
        measured = [r["errors"]["overall"]["rmse"] for r in summary["points"]]
        estimates = [r["estimated"] for r in summary["points"]]
        held = sum(e["rmse_low"] <= m <= e["rmse_high"] for e, m in zip(estimates, measured))
        print(f"{name:<10} {measured[0]:>9.4f} {min(e['rmse'] for e in estimates):>8.4f}-"
              f"{max(e['rmse'] for e in estimates):<8.4f} {held:>3}/{len(estimates)}",
              flush=True)


if __name__ == "__main__":
    main()
