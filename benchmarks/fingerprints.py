"""Fingerprints of bakes of the shared scenes, to show a refactor changes no result.

    python benchmarks/fingerprints.py --save before.json     # on the old code
    python benchmarks/fingerprints.py --check before.json    # on the new code: exit 1 on change

Each case bakes a scene through the export and records SHA-256 digests of the
per-texel visibility and flags, the dilated pages, the EXR pixels and header
attributes, and the GLB bytes.  Bit-identical results give identical digests.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from baker.config import config_from_overrides
from baker.pipeline import bake
from baker.images import read_exr
from baker.scene import load_scene
from baker.shapes import demo_scene, village_scene

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"

CASES = {
    "demo horizon": (demo_scene, {}),
    "demo embree": (demo_scene, {"method": "embree", "samples": 32}),
    "demo hybrid solid angle": (demo_scene, {"method": "hybrid", "samples": 32,
                                             "weighting": "solid_angle", "sky_color": [0.5, 1, 2]}),
    "delft horizon": (lambda: load_scene(DATA / "delft.glb"), {"texels_per_unit": 1}),
    "delft brute": (lambda: load_scene(DATA / "delft.glb"),
                    {"texels_per_unit": 0.5, "search": "brute", "directions": 8}),
    "delft hybrid": (lambda: load_scene(DATA / "delft.glb"),
                     {"texels_per_unit": 1, "method": "hybrid", "samples": 16}),
    "TestScene horizon": (lambda: load_scene(DATA / "TestScene.gltf"),
                          {"texels_per_unit": 8, "directions": 32}),
    "village horizon": (lambda: village_scene(DATA / "village"), {"texels_per_unit": 4, "exr_dtype": "float"}),
    "village embree": (lambda: village_scene(DATA / "village"), {"texels_per_unit": 4, "method": "embree", "samples": 16}),
}


def _digest(array) -> str:
    return hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()[:16]


def fingerprint(make_scene, settings) -> dict:
    scene = make_scene()
    with tempfile.TemporaryDirectory() as out:
        result = bake(scene, config_from_overrides(settings), out_dir=out)
        files = {}
        for path in sorted(Path(out).iterdir()):
            if path.suffix == ".glb":
                files[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
            elif path.suffix == ".exr":  # pixels and baker's attributes (OIIO adds a date)
                pixels, attributes = read_exr(path)
                files[path.name] = _digest(pixels) + hashlib.sha256(
                    json.dumps(attributes, sort_keys=True).encode()).hexdigest()[:8]
    return {"visibility": _digest(result.visibility), "pages": _digest(result.pages),
            "covered": _digest(result.covered), "inside": _digest(result.inside), **files}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=Path)
    group.add_argument("--check", type=Path)
    args = parser.parse_args()
    found = {}
    for name, (make_scene, settings) in CASES.items():
        found[name] = fingerprint(make_scene, settings)
        print(f"{name:<26} {found[name]['visibility']}", flush=True)
    if args.save:
        args.save.write_text(json.dumps(found, indent=1) + "\n")
        return 0
    expected = json.loads(args.check.read_text())
    changed = [f"{case}: {key}" for case in expected for key in expected[case]
               if found.get(case, {}).get(key) != expected[case][key]]
    print("\n".join(changed) if changed else "all bit-identical")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
