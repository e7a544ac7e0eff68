"""Horizon, hybrid and Embree bakes on real scenes: time, ray throughput, error.

    python benchmarks/bench_methods.py [--scenes delft,village] [--samples 64,256,1024]

For each scene: seconds per bake of the horizon search (default settings),
the hybrid (rays for covered texels, 256 samples) and the Embree bake at each
sample count; Embree's rays per second with every core; and the errors that
``baker compare`` reports of each bake against the Embree bake with the most
samples (mean |d|, RMSE, p95 |d|, max |d|; height-field and covered texels).
The village (houses with eaves and a tree, no ground) is put on a ground
plane twice its extent.  Every kernel is compiled before timing.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from baker.compare import compare_bakes
from baker.config import config_from_overrides
from baker.pipeline import bake
from baker.scene import load_scene
from baker.shapes import village_scene

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"

SCENES = {"delft": lambda: load_scene(DATA / "delft.glb"), "village": lambda: village_scene(DATA / "village")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="delft,village")
    parser.add_argument("--samples", default="64,256,1024")
    args = parser.parse_args()
    sample_counts = [int(s) for s in args.samples.split(",")]
    cache = tempfile.mkdtemp(prefix="baker-bench-")

    def run(scene, **settings):
        config = config_from_overrides(settings)
        result = bake(scene, config, cache_dir=cache)
        return result, sum(result.report["seconds"].values()) - result.report["seconds"]["unwrap"]

    for name in args.scenes.split(","):
        scene = SCENES[name]()
        run(scene, method="hybrid", samples=4)  # compile kernels, fill the unwrap cache
        bakes = {"horizon": run(scene), "hybrid": run(scene, method="hybrid", samples=256)}
        for s in sample_counts:
            bakes[f"embree {s}"] = run(scene, method="embree", samples=s)
        reference_name = f"embree {max(sample_counts)}"
        reference = bakes[reference_name][0]
        texels = reference.report["texels"]
        print(f"\n{name}: {texels['baked']} texels, {texels['covered']} covered, "
              f"{texels['inside_geometry']} inside geometry (left out of the errors); "
              f"seconds exclude the (cached) unwrap; errors against {reference_name}")
        print(f"{'bake':<13} {'seconds':>8} {'Mrays/s':>8} {'mean|d|':>8} {'rmse':>8} "
              f"{'p95|d|':>8} {'max|d|':>8} {'hf mean|d|':>11} {'cov mean|d|':>12}")
        for label, (result, seconds) in bakes.items():
            rays = result.report["paths"].get("rays")
            rate = f"{rays['rays_per_second'] / 1e6:8.2f}" if rays else f"{'':8}"
            if label == reference_name:
                print(f"{label:<13} {seconds:8.2f} {rate}   (reference)")
                continue
            e = compare_bakes(reference, result)["errors"]
            o = e["overall"]
            print(f"{label:<13} {seconds:8.2f} {rate} {o['mean_abs']:8.4f} {o['rmse']:8.4f} "
                  f"{o['p95_abs']:8.4f} {o['max_abs']:8.4f} "
                  f"{e['height_field'].get('mean_abs', 0):11.4f} "
                  f"{e['covered'].get('mean_abs', 0):12.4f}")


if __name__ == "__main__":
    main()
