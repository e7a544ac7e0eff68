"""Where the presets come from: the Pareto fronts of the shared scenes, and each preset on them.

    python benchmarks/presets.py [--scenes delft,village,TestScene] [--out tradeoff/]
        [--reference-samples 4096]

For each scene this runs the sweep of ``baker tradeoff`` (its default grid
and the presets' own settings) against Embree at ``--reference-samples``
(cached in ``$BAKER_CACHE_DIR/reference/``, as the command caches it), and
writes its tables and plot under ``--out/<scene>/``.  It then prints one
table: per preset (``configs/presets/*.yaml``) and its RMSE budget, the
fastest point of each scene's front within the budget, and the preset's own
RMSE and seconds on each scene.  A preset is right when it meets its budget
on every scene at about the time of the fastest point that does.

The scenes are those of ``benchmarks/scenes.py``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import yaml

from scenes import SCENES

from baker.config import apply_overrides, config_from_dict, config_from_overrides
from baker.tradeoff import (SweepPoint, default_grid, grid_points, pareto_front,
                            reference_config, sweep, write_tradeoff)

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ROOT / "configs" / "presets"

#: preset -> the RMSE budget it is chosen for
BUDGETS = {"draft": 0.05, "preview": 0.02, "production": 0.005}


def preset_points(base) -> dict[str, SweepPoint]:
    """Each shipped preset as a point of the sweep over ``base``."""
    points = {}
    for name in BUDGETS:
        data = yaml.safe_load((PRESETS / f"{name}.yaml").read_text())
        config = config_from_dict(apply_overrides(data, {
            f"atlas.{k}": v for k, v in base.to_dict()["atlas"].items()}), name)
        points[name] = SweepPoint({"preset": name}, config)
    return points


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--out", default="tradeoff")
    parser.add_argument("--reference-samples", type=int, default=4096)
    args = parser.parse_args()
    cache = Path(os.environ.get("BAKER_CACHE_DIR") or Path.home() / ".cache" / "baker")
    found = {}
    for name in args.scenes.split(","):
        loader, settings = SCENES[name]
        scene = loader()
        base = config_from_overrides(settings)
        presets = preset_points(base)
        points = grid_points(default_grid(base), base) + list(presets.values())
        reference = reference_config(base, {"samples": args.reference_samples})
        summary = sweep(scene, points, reference, cache_dir=cache,
                        progress=lambda label, event: None)
        write_tradeoff(summary, Path(args.out) / name)
        found[name] = summary["points"]
        print(f"{name}: {len(points)} points, reference {summary['reference']['seconds']:.1f} s"
              f"{' (cached)' if summary['reference']['cached'] else ''}", flush=True)
    print()
    print(f"{'preset':<11} {'budget':>6}  " + "  ".join(f"{n:<44}" for n in found))
    for preset, budget in BUDGETS.items():
        cells = []
        for rows in found.values():
            # the front of the grid alone: a preset repeats a grid point, and its twin
            # (a little faster or slower) would push that point off the front
            grid = [r for r in rows if "preset" not in r["settings"]]
            front = pareto_front([r["seconds"] for r in grid],
                                 [r["errors"]["overall"]["rmse"] for r in grid])
            within = [r for r, on in zip(grid, front)
                      if on and r["errors"]["overall"]["rmse"] <= budget]
            best = min(within, key=lambda r: r["seconds"], default=None)
            own = next(r for r in rows if r["settings"].get("preset") == preset)
            shown = (f"{best['label'].replace('method=', '')} "
                     f"{best['errors']['overall']['rmse']:.4f}/{best['seconds']:.1f}s"
                     if best else "none on the front")
            cells.append(f"{shown}; preset {own['errors']['overall']['rmse']:.4f}/"
                         f"{own['seconds']:.1f}s")
        print(f"{preset:<11} {budget:>6}  " + "  ".join(f"{c:<44}" for c in cells))


if __name__ == "__main__":
    main()
