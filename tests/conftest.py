"""Shared helpers: bake generated scenes through the whole pipeline."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from baker import shapes
from baker.config import config_from_overrides
from baker.pipeline import bake
from baker.scene import Scene

DATA = Path(__file__).parent / "data"
VALIDATOR = Path(__file__).parent / "node" / "validate.mjs"


def validate(path: Path) -> dict:
    """The Khronos glTF validator's report on a glTF or GLB file."""
    if not (VALIDATOR.parent / "node_modules" / "gltf-validator").is_dir():
        pytest.fail("the glTF validator is not installed: run npm ci --prefix tests/node")
    proc = subprocess.run(["node", str(VALIDATOR), str(path)], capture_output=True, text=True,
                          check=True)
    return json.loads(proc.stdout)


def page_file(folder: Path, stem: str = "demo", page: int = 0, kind: str = "lightmap",
              suffix: str = "exr") -> Path:
    """The one content-named page ``<stem>.<kind>.<page>.<digest>.<suffix>`` in ``folder``."""
    found = sorted(Path(folder).glob(f"{stem}.{kind}.{page}.{'[0-9a-f]' * 12}.{suffix}"))
    assert len(found) == 1, f"{folder}: {[p.name for p in Path(folder).iterdir()]}"
    return found[0]


def bake_instances(instances, **settings):
    """Bake in-memory mesh instances with ``--set``-style settings; no files written."""
    return bake(Scene(instances=list(instances), name="test"), config_from_overrides(settings))


def world_positions(result) -> np.ndarray:
    """(N, 3) world positions of the baked texels (z up)."""
    return result.texels.position + result.centre


@pytest.fixture(scope="session")
def delft_path() -> Path:
    return DATA / "delft.glb"


def village_scene() -> Scene:
    """The four houses with eaves and the tree, on a ground plane (baker.shapes)."""
    return shapes.village_scene(DATA / "village")
