"""Shared helpers: bake generated scenes through the whole pipeline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from baker import shapes
from baker.bake import bake
from baker.config import apply_overrides, config_from_dict
from baker.scene import Scene, load_scene

DATA = Path(__file__).parent / "data"


def bake_instances(instances, **settings):
    """Bake in-memory mesh instances with ``--set``-style settings; no files written."""
    config = config_from_dict(apply_overrides({}, settings))
    return bake(Scene(instances=list(instances), name="test"), config)


def world_positions(result) -> np.ndarray:
    """(N, 3) world positions of the baked texels (z up)."""
    return result.texels.position + result.centre


@pytest.fixture(scope="session")
def delft_path() -> Path:
    return DATA / "delft.glb"


def village_scene() -> Scene:
    """The four houses with eaves and the tree, on a ground plane twice the village's extent."""
    instances = [inst for path in sorted((DATA / "village").glob("*.glb"))
                 for inst in load_scene(path).instances]
    lo, hi = Scene(instances).bounds()
    centre, size = (lo + hi) / 2, 2 * (hi - lo)[:2].max()
    ground = shapes.plane("ground", size, size, center=(centre[0], centre[1], lo[2]))
    return Scene(instances=instances + [ground], name="village")
