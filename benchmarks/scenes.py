"""The shared scenes the benchmarks measure, each with the settings it is baked at."""

from __future__ import annotations

from pathlib import Path

from baker.scene import load_scene
from baker.shapes import village_scene

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"

#: scene -> (loader, base settings): delft.glb at the default 2 texels per metre, the
#: Khronos TestScene, and the four houses and the tree of tests/data/village on a ground
#: plane at 4 texels per metre
SCENES = {
    "delft": (lambda: load_scene(DATA / "delft.glb"), {}),
    "TestScene": (lambda: load_scene(DATA / "TestScene.gltf"), {}),
    "village": (lambda: village_scene(DATA / "village"), {"texels_per_unit": 4}),
}
