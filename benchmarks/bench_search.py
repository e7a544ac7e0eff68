"""Speed of the core bake on delft.glb: stages, and the search kernel's throughput.

    python benchmarks/bench_search.py [--scene tests/data/delft.glb] [--subset 20000]

Prints the texel count and seconds per stage of a default bake, then the
horizon search's throughput (texel-direction queries per second) for the
hierarchical and the brute-force traversal, at height buffers whose longer
side is 512 to 4096 cells.  Both traversals run on the same texel subset
(brute force is linear in the buffer size); the hierarchical one also on
every texel.  Kernels are compiled before timing (a warm-up call).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from baker.pipeline import bake
from baker.heightbuffer import buffer_grid, build_height_buffer
from baker.horizon import direction_offsets, horizon_elevation, receiver_points
from baker.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]


def _timed_search(buffer, points, normals, phi0, k, mode):
    horizon_elevation(buffer, points[:64], normals[:64], phi0[:64], k, mode)  # compile / warm
    start = time.perf_counter()
    horizon_elevation(buffer, points, normals, phi0, k, mode)
    seconds = time.perf_counter() - start
    return len(points) * k / seconds, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default=str(ROOT / "tests" / "data" / "delft.glb"))
    parser.add_argument("--subset", type=int, default=20000, help="texels for the brute force")
    parser.add_argument("--sizes", default="512,1024,2048,4096")
    args = parser.parse_args()

    scene = load_scene(args.scene)
    bake(scene)  # compile every kernel once
    result = bake(scene)
    report = result.report
    horizon = report["paths"]["horizon"]
    grid = horizon["height_buffer"]
    print(f"scene {Path(args.scene).name}: {report['texels']['baked']} texels, "
          f"{report['atlas']['width']}x{report['atlas']['height']} x {report['atlas']['pages']} "
          f"page(s), buffer {grid['columns']}x{grid['rows']} cells of {grid['cell_size']} m")
    for stage, seconds in report["seconds"].items():
        print(f"  {stage:<14} {seconds:8.3f} s")
    print(f"  search stage: {horizon['queries_per_second'] / 1e6:.2f} M queries/s "
          f"({result.config.horizon.directions} directions, sky integral included)")

    texels = result.texels
    k = result.config.horizon.directions
    corners = np.concatenate([
        (inst.world_vertices() - result.centre)[inst.faces] for inst in scene.instances])
    lo, hi = corners.reshape(-1, 3).min(0), corners.reshape(-1, 3).max(0)
    subset = np.random.default_rng(0).choice(len(texels), min(args.subset, len(texels)),
                                             replace=False)
    print(f"\nsearch kernel, {k} directions; brute force and 'hier (subset)' on "
          f"{len(subset)} texels, 'hier (all)' on {len(texels)}")
    print(f"{'cells':>6} {'cell m':>7} {'brute Mq/s':>11} {'hier (subset)':>14} "
          f"{'hier (all)':>11} {'speed-up':>9}")
    for size in [int(s) for s in args.sizes.split(",")]:
        cell = float(max(hi[:2] - lo[:2]) / size)
        origin, shape = buffer_grid(lo[:2], hi[:2], cell, 0)
        buffer = build_height_buffer(corners, origin, cell, shape)
        points = receiver_points(texels.position, texels.normal, cell, texels.face_normal)
        phi0 = direction_offsets(np.arange(len(texels)), k)
        rate = {}
        for mode, pick in (("brute", subset), ("hier_subset", subset),
                           ("hier_all", slice(None))):
            rate[mode], _ = _timed_search(buffer, points[pick], texels.normal[pick], phi0[pick],
                                          k, "brute" if mode == "brute" else "hierarchical")
        print(f"{max(shape):>6} {cell:>7.3f} {rate['brute'] / 1e6:>11.3f} "
              f"{rate['hier_subset'] / 1e6:>14.3f} {rate['hier_all'] / 1e6:>11.3f} "
              f"{rate['hier_subset'] / rate['brute']:>8.1f}x")


if __name__ == "__main__":
    main()
