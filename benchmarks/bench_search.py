"""Speed of the horizon bake: its stages, and how the search scales.

    python benchmarks/bench_search.py [--scene tests/data/delft.glb]
        [--sections stages,buffer,texels,directions,threads] [--subset 20000]
        [--sizes 512,1024,2048,4096,8192] [--counts 10000,...,3000000]

Each section prints one table:

* ``stages``: the texel count and seconds per stage of a default bake, and
  the search stage's throughput (texel-direction queries per second, the
  sky integral included);
* ``buffer``: the search kernel (columns and gaps, no near field: what the
  pyramid traverses) at height buffers whose longer side is 512 to 8192
  cells, for the brute-force and the hierarchical traversal on the same
  ``--subset`` texels (brute force is linear in the buffer's side), and the
  hierarchical one on every texel;
* ``texels``: the default search (near field and gaps, as the bake builds
  them) on 10 thousand to 3 million texels of one bake at a density that
  has that many (6 texels per metre on delft), 8 directions;
* ``directions``: the default search on ``--subset`` texels at 4 to 128
  directions;
* ``threads``: the default search on 100 thousand texels with one thread
  and with every core.

Kernels are compiled before timing (a warm-up call); each time is one run
(this machine's timings drift by up to 30% between runs).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numba
import numpy as np

from baker.config import config_from_overrides
from baker.heightbuffer import buffer_grid, build_height_buffer
from baker.horizon import direction_offsets, horizon_elevation, receiver_points
from baker.horizon import texel_sky_visibility
from baker.pipeline import bake
from baker.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]

SECTIONS = ("stages", "buffer", "texels", "directions", "threads")


def _timed_search(buffer, points, normals, phi0, k, mode):
    horizon_elevation(buffer, points[:64], normals[:64], phi0[:64], k, mode)  # compile / warm
    start = time.perf_counter()
    horizon_elevation(buffer, points, normals, phi0, k, mode)
    seconds = time.perf_counter() - start
    return len(points) * k / seconds, seconds


def _timed_bake_search(result, pick, k) -> float:
    """Seconds of the bake's own search (near field, gaps, sky integral) on texels ``pick``."""
    t = result.texels
    start = time.perf_counter()
    texel_sky_visibility(result.buffer, t.position[pick], t.normal[pick], t.face_normal[pick],
                         pick, k)
    return time.perf_counter() - start


def stages(scene, name) -> None:
    result = bake(scene)
    report = result.report
    horizon = report["paths"]["horizon"]
    grid = horizon["height_buffer"]
    print(f"scene {name}: {report['texels']['baked']} texels, "
          f"{report['atlas']['width']}x{report['atlas']['height']} x {report['atlas']['pages']} "
          f"page(s), buffer {grid['columns']}x{grid['rows']} cells of {grid['cell_size']} m")
    for stage, seconds in report["seconds"].items():
        print(f"  {stage:<18} {seconds:8.3f} s")
    print(f"  {'total':<18} {sum(report['seconds'].values()):8.3f} s")
    print(f"  search stage: {horizon['queries_per_second'] / 1e6:.2f} M queries/s "
          f"({result.config.horizon.directions} directions, sky integral included)")


def buffer_sizes(scene, sizes, subset_size) -> None:
    result = bake(scene, config_from_overrides({"estimate.texels": 0}))
    texels = result.texels
    k = result.config.horizon.directions
    corners = np.concatenate([
        (inst.world_vertices() - result.centre)[inst.faces] for inst in scene.instances])
    lo, hi = corners.reshape(-1, 3).min(0), corners.reshape(-1, 3).max(0)
    subset = np.random.default_rng(0).choice(len(texels), min(subset_size, len(texels)),
                                             replace=False)
    print(f"\nsearch kernel without near field, {k} directions; brute force and "
          f"'hier (subset)' on {len(subset)} texels, 'hier (all)' on {len(texels)}")
    print(f"{'cells':>6} {'cell m':>7} {'brute Mq/s':>11} {'hier (subset)':>14} "
          f"{'hier (all)':>11} {'speed-up':>9}")
    for size in sizes:
        cell = float(max(hi[:2] - lo[:2]) / size)
        origin, shape = buffer_grid(lo[:2], hi[:2], cell, 0)
        buffer = build_height_buffer(corners, origin, cell, shape, max_gaps=4)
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


def texel_counts(scene, counts) -> None:
    # the texels and buffer of a dense bake (one direction: only its texels are used)
    result = bake(scene, config_from_overrides({"texels_per_unit": 6, "directions": 1,
                                                "estimate.texels": 0, "stitch_seams": False}))
    n = len(result.texels)
    rng = np.random.default_rng(0)
    print(f"\ndefault search (near field, gaps) against texel count, 8 directions, texels "
          f"drawn from {n} at 6 texels per metre, buffer cell {result.buffer.cell_size} m")
    print(f"{'texels':>9} {'seconds':>9} {'M queries/s':>12}")
    _timed_bake_search(result, np.arange(64), 8)
    for count in counts:
        if count > n:
            print(f"{count:>9}  (the scene has {n})")
            continue
        pick = np.sort(rng.choice(n, count, replace=False))
        seconds = _timed_bake_search(result, pick, 8)
        print(f"{count:>9} {seconds:>9.3f} {count * 8 / seconds / 1e6:>12.3f}")


def direction_counts(scene, subset_size) -> None:
    result = bake(scene, config_from_overrides({"estimate.texels": 0}))
    pick = np.sort(np.random.default_rng(0).choice(len(result.texels),
                                                   min(subset_size, len(result.texels)),
                                                   replace=False))
    print(f"\ndefault search against direction count, {len(pick)} texels")
    print(f"{'directions':>10} {'seconds':>9} {'M queries/s':>12} {'us/texel':>9}")
    _timed_bake_search(result, pick[:64], 4)
    for k in (4, 8, 16, 32, 64, 128):
        seconds = _timed_bake_search(result, pick, k)
        print(f"{k:>10} {seconds:>9.3f} {len(pick) * k / seconds / 1e6:>12.3f} "
              f"{seconds / len(pick) * 1e6:>9.2f}")


def thread_counts(scene) -> None:
    result = bake(scene, config_from_overrides({"estimate.texels": 0}))
    k = result.config.horizon.directions
    pick = np.sort(np.random.default_rng(0).choice(len(result.texels),
                                                   min(100_000, len(result.texels)),
                                                   replace=False))
    print(f"\ndefault search, {len(pick)} texels, {k} directions, against threads")
    print(f"{'threads':>7} {'seconds':>9} {'M queries/s':>12} {'speed-up':>9}")
    _timed_bake_search(result, pick[:64], k)
    cores = numba.config.NUMBA_NUM_THREADS
    previous, base = numba.get_num_threads(), None
    try:
        for threads in sorted({1, cores}):
            numba.set_num_threads(threads)
            seconds = _timed_bake_search(result, pick, k)
            base = base or seconds
            print(f"{threads:>7} {seconds:>9.3f} {len(pick) * k / seconds / 1e6:>12.3f} "
                  f"{base / seconds:>8.2f}x")
    finally:
        numba.set_num_threads(previous)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default=str(ROOT / "tests" / "data" / "delft.glb"))
    parser.add_argument("--sections", default=",".join(SECTIONS))
    parser.add_argument("--subset", type=int, default=20000, help="texels for the brute force "
                        "and the direction counts")
    parser.add_argument("--sizes", default="512,1024,2048,4096,8192")
    parser.add_argument("--counts", default="10000,40000,160000,640000,1280000,3000000")
    args = parser.parse_args()
    sections = args.sections.split(",")
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        raise SystemExit(f"--sections: unknown {', '.join(sorted(unknown))}; "
                         f"choose from {', '.join(SECTIONS)}")
    scene = load_scene(args.scene)
    bake(scene)  # compile every kernel once
    if "stages" in sections:
        stages(scene, Path(args.scene).name)
    if "buffer" in sections:
        buffer_sizes(scene, [int(s) for s in args.sizes.split(",")], args.subset)
    if "texels" in sections:
        texel_counts(scene, [int(s) for s in args.counts.split(",")])
    if "directions" in sections:
        direction_counts(scene, args.subset)
    if "threads" in sections:
        thread_counts(scene)


if __name__ == "__main__":
    main()
