"""Error of bakes against an Embree reference per texel class, and their times.

    python benchmarks/bench_classes.py [--scenes delft,village] [--set KEY=VALUE ...]
        [--label NAME] [--embree-samples 32,256] [--reference-samples 1024]
        [--repeat 1] [--json PATH]

Where is the horizon bake's error?  For each scene this bakes the horizon
search (default settings plus the ``--set`` overrides, named ``--label``) and
the Embree bake at each of ``--embree-samples``, and prints one table: a row
per texel class with its texels compared (to the first bake), a column group
per bake with mean |d|, RMSE, p95 |d| and mean d, where d = bake - reference.

The reference is ``baker tradeoff``'s: the Embree bake at
``--reference-samples``, with the same scene and atlas settings (2 texels per
metre for delft, 4 for the village) and its own seed
(``baker.tradeoff.REFERENCE_SEED``), so its noise is independent of the
Embree bakes it judges.  It is cached as that command caches it, in
``$BAKER_CACHE_DIR/reference/`` (default ``~/.cache/baker``).
Texels inside geometry (by the reference's or the bake's rays) are left out,
as ``baker compare`` does.  The overrides may not change the scene, atlas or
sky settings, which the reference shares.

Classes, every scene: overall, covered (geometry straight above the texel)
and not covered, and one per mesh instance.  delft adds (distances
horizontal, between cells of a 0.25 m grid):

    trees              texels of the PlantCover and GenericCityObject meshes
    ground near trees  ground (normal z > 0.9, not building or tree) within 2 m of a tree texel
    ground by walls    ground within 1 m of a wall texel, 10 m or more from trees
    walls              building texels with |normal z| < 0.3, 10 m or more from trees
    roofs              building texels with normal z > 0.3
    open ground        ground 10 m or more from trees and 8 m or more from walls
    edge texels        partial texels (the texel centre outside its triangle)
    inner texels       the others
    roof edges         partial roof texels

A bake's time is the sum of its stages' seconds (the unwrap comes from the
cache), the best of ``--repeat``, after a warm-up bake that compiles the
kernels.  ``--json PATH`` writes every number shown.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import yaml

from baker.compare import error_stats
from baker.config import config_from_overrides, differing_section
from baker.pipeline import BakeResult, bake
from baker.scene import Scene, load_scene
from baker.shapes import village_scene
from baker.tradeoff import cached_reference, reference_config, texel_keys

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"

#: scene -> (loader, atlas settings of every bake and the reference, delft's classes or not)
SCENES = {
    "delft": (lambda: load_scene(DATA / "delft.glb"), {}, True),
    "village": (lambda: village_scene(DATA / "village"), {"texels_per_unit": 4}, False),
}

TREE_MESHES = ("PlantCover", "GenericCityObject")
BUILDING_MESHES = ("Building",)

#: side of the grid the distance classes are measured on, metres
GRID_CELL = 0.25

STATS = (("mean_abs", "mean|d|"), ("rmse", "rmse"), ("p95_abs", "p95|d|"), ("mean", "mean d"))


def cache_dir() -> Path:
    """The folder of baker's unwrap cache, where the references are kept too."""
    return Path(os.environ.get("BAKER_CACHE_DIR") or Path.home() / ".cache" / "baker")


def parse_overrides(items: list[str]) -> dict:
    """``["KEY=VALUE", ...]`` -> ``{KEY: value}``, each value read as YAML (as ``baker --set``)."""
    overrides = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--set {item!r}: expected KEY=VALUE, e.g. --set directions=64")
        overrides[key.strip()] = yaml.safe_load(value)
    return overrides


def timed_bake(scene: Scene, settings: dict, repeat: int) -> tuple[BakeResult, dict]:
    """The bake of ``settings`` and the stage seconds of its fastest of ``repeat`` runs."""
    best, result = None, None
    for _ in range(repeat):
        result = bake(scene, config_from_overrides(settings), cache_dir=cache_dir())
        seconds = result.report["seconds"]
        if best is None or sum(seconds.values()) < sum(best.values()):
            best = seconds
    return result, best


def reference_settings(atlas: dict, samples: int, seed: int = 0) -> dict:
    """Settings of an Embree bake at ``samples`` on the scene's atlas."""
    return {**atlas, "method": "embree", "samples": samples, "seed": seed}


def check_comparable(settings: dict, atlas: dict) -> None:
    """Refuse bake settings whose texels or sky differ from the reference's."""
    config, ref = config_from_overrides(settings), config_from_overrides(atlas)
    section = differing_section(config, ref, ("scene", "atlas", "sky"))
    if section:
        raise SystemExit(f"--set: the bakes are compared with the reference's '{section}' "
                         "settings; leave them unchanged")


def reference(scene: Scene, atlas: dict, samples: int, like: BakeResult):
    """Visibility and inside flags of the reference bake (the reference of ``baker
    tradeoff``: Embree at ``samples`` with its seed, cached as it caches it), and
    whether it came from the cache."""
    config = reference_config(config_from_overrides(atlas), {"samples": samples})
    ref = cached_reference(scene, config, cache_dir(),
                           lambda: bake(scene, config, cache_dir=cache_dir()))
    if not np.array_equal(ref["keys"], texel_keys(like)):
        ref = cached_reference(scene, config, cache_dir(),
                               lambda: bake(scene, config, cache_dir=cache_dir()), refresh=True)
        if not np.array_equal(ref["keys"], texel_keys(like)):
            raise SystemExit(f"{scene.name}: the reference bake has other texels than the bakes")
    return ref["visibility"], ref["inside"], ref["cached"]


def capped_squared_distance(mask: np.ndarray, radius: int) -> np.ndarray:
    """Squared distance, in cells, from every cell of a 2-D grid to the nearest True cell.

    Exact (between cell centres) up to ``radius`` cells; beyond it the value
    is only known to exceed ``radius**2``.  Along axis 0 the nearest True cell
    is found by running maxima; along axis 1 the minimum over offsets up to
    ``radius`` (the separable Euclidean distance transform, truncated).
    """
    index = np.arange(mask.shape[0])[:, None]
    far = mask.shape[0] + radius + 1
    before = np.maximum.accumulate(np.where(mask, index, -far), axis=0)
    after = np.minimum.accumulate(np.where(mask, index, 2 * far)[::-1], axis=0)[::-1]
    column = np.minimum(np.minimum(index - before, after - index), radius + 1).astype(float) ** 2
    best = column.copy()
    for dy in range(1, min(radius, mask.shape[1] - 1) + 1):
        np.minimum(best[:, dy:], column[:, :-dy] + dy**2, out=best[:, dy:])
        np.minimum(best[:, :-dy], column[:, dy:] + dy**2, out=best[:, :-dy])
    return best


def horizontal_distance(targets: np.ndarray, queries: np.ndarray, limit: float) -> np.ndarray:
    """(Q,) horizontal distance (m) from each query point to the nearest target point.

    Both (N, 2) point sets are rasterised onto a grid of ``GRID_CELL``; the
    distance is between cell centres, and inf where it exceeds ``limit``.
    """
    if len(targets) == 0:
        return np.full(len(queries), np.inf)
    lo = np.minimum(targets.min(axis=0), queries.min(axis=0))
    cell = lambda points: np.floor((points - lo) / GRID_CELL).astype(np.int64)  # noqa: E731
    target_cells, query_cells = cell(targets), cell(queries)
    mask = np.zeros(np.maximum(target_cells.max(axis=0), query_cells.max(axis=0)) + 1, bool)
    mask[target_cells[:, 0], target_cells[:, 1]] = True
    radius = int(np.ceil(limit / GRID_CELL))
    squared = capped_squared_distance(mask, radius)[query_cells[:, 0], query_cells[:, 1]]
    distance = GRID_CELL * np.sqrt(squared)
    return np.where(distance <= limit, distance, np.inf)


def common_classes(result: BakeResult) -> dict[str, np.ndarray]:
    """Overall, covered, not covered and one class per mesh instance."""
    classes = {"overall": np.ones(len(result.texels), bool), "covered": result.covered,
               "not covered": ~result.covered}
    for i, instance in enumerate(result.scene.instances):
        classes[f"mesh {instance.name}"] = result.instance == i
    return classes


def delft_classes(result: BakeResult) -> dict[str, np.ndarray]:
    """The classes of trees, ground, walls, roofs and edges (module docstring)."""
    t = result.texels
    mesh = np.array([inst.mesh_name for inst in result.scene.instances])[result.instance]
    tree, building = np.isin(mesh, TREE_MESHES), np.isin(mesh, BUILDING_MESHES)
    up = t.normal[:, 2]
    ground = (up > 0.9) & ~tree & ~building
    wall, roof = building & (np.abs(up) < 0.3), building & (up > 0.3)
    xy = t.position[:, :2]
    from_trees = horizontal_distance(xy[tree], xy, 10.0)
    from_walls = horizontal_distance(xy[wall], xy, 8.0)
    away = from_trees >= 10.0
    edge = ~t.centre_inside
    return {"trees": tree, "ground near trees": ground & (from_trees <= 2.0),
            "ground by walls": ground & (from_walls <= 1.0) & away, "walls": wall & away,
            "roofs": roof, "open ground": ground & away & (from_walls >= 8.0),
            "edge texels": edge, "inner texels": ~edge, "roof edges": roof & edge}


def class_errors(result: BakeResult, ref_visibility: np.ndarray, ref_inside: np.ndarray,
                 classes: dict[str, np.ndarray]) -> dict[str, dict]:
    """error_stats of bake - reference per class, on the texels neither finds inside geometry."""
    compared = ~(ref_inside | result.inside)  # as baker.compare.compared_texels
    difference = result.visibility - ref_visibility
    return {name: error_stats(difference[members & compared]) for name, members in classes.items()}


def format_table(name: str, summary: dict) -> str:
    """One scene's table: a row per class, a column group per bake."""
    bakes = summary["bakes"]
    first = next(iter(bakes.values()))["classes"]
    label = max(len("class"), *map(len, first))
    width = 8 * len(STATS)
    lines = [f"\n{name}: {summary['texels']} texels ({summary['inside']} inside geometry by the "
             f"reference, left out); d = bake - Embree {summary['reference']['samples']} "
             f"({'cached' if summary['reference']['cached'] else 'baked'})",
             f"{'':<{label}} {'':>8}" + "".join(
                 " | " + f"{run} {b['seconds']:.2f} s".center(width) for run, b in bakes.items()),
             f"{'class':<{label}} {'texels':>8}"
             + " | ".join([""] + ["".join(f"{head:>8}" for _, head in STATS)] * len(bakes))]
    for row, stats in first.items():
        cells = [" | " + ("".join(f"{b['classes'][row][key]:8.4f}" for key, _ in STATS)
                          if b["classes"][row]["texels"] else "-".center(width))
                 for b in bakes.values()]
        lines.append(f"{row:<{label}} {stats['texels']:>8}" + "".join(cells))
    return "\n".join(lines)


def bench_scene(name: str, overrides: dict, label: str, embree_samples: list[int],
                reference_samples: int, repeat: int) -> dict:
    """Bake one scene every way, compare each bake with the reference per class."""
    load, atlas, has_delft_classes = SCENES[name]
    check_comparable({**atlas, **overrides}, atlas)
    scene = load()
    bake(scene, config_from_overrides({**atlas, **overrides, "method": "hybrid", "samples": 4}),
         cache_dir=cache_dir())  # compiles the kernels, fills the unwrap cache
    runs = {label: {**atlas, **overrides}}
    runs.update({f"embree {s}": reference_settings(atlas, s) for s in embree_samples})
    results = {run: timed_bake(scene, settings, repeat) for run, settings in runs.items()}
    first = next(iter(results.values()))[0]
    ref_visibility, ref_inside, cached = reference(scene, atlas, reference_samples, first)
    classes = common_classes(first)
    if has_delft_classes:
        classes = {"overall": classes.pop("overall"), **delft_classes(first), **classes}
    return {"texels": len(first.texels), "inside": int(ref_inside.sum()),
            "reference": {"samples": reference_samples, "cached": cached, **atlas},
            "bakes": {run: {"settings": runs[run], "seconds": sum(stages.values()),
                            "stage_seconds": stages,
                            "classes": class_errors(result, ref_visibility, ref_inside, classes)}
                      for run, (result, stages) in results.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="delft,village", help="comma-separated: delft, village")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a setting of the horizon bake (repeatable)")
    parser.add_argument("--label", default="horizon", help="name of the horizon bake")
    parser.add_argument("--embree-samples", default="32,256",
                        help="comma-separated sample counts of the Embree bakes compared ('' for none)")
    parser.add_argument("--reference-samples", type=int, default=1024)
    parser.add_argument("--repeat", type=int, default=1, help="bakes timed per setting (best)")
    parser.add_argument("--json", type=Path, help="also write the numbers here")
    args = parser.parse_args()
    overrides = parse_overrides(args.overrides)
    embree_samples = [int(s) for s in args.embree_samples.split(",") if s]
    summary = {}
    for name in args.scenes.split(","):
        summary[name] = bench_scene(name, overrides, args.label, embree_samples,
                                    args.reference_samples, args.repeat)
        print(format_table(name, summary[name]), flush=True)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
