"""baker: sky-light lightmaps from a hierarchical height-buffer horizon search.

The public entry points are imported lazily so that light modules (config,
unwrap's child process) do not pay for numba and trimesh at import time.
"""

__version__ = "0.1.0"

_LAZY = {
    "bake": "baker.pipeline",
    "bake_file": "baker.pipeline",
    "BakeResult": "baker.pipeline",
    "BakeConfig": "baker.config",
    "config_from_dict": "baker.config",
    "config_from_overrides": "baker.config",
    "load_scene": "baker.scene",
    "BakerError": "baker.errors",
}

__all__ = sorted(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'baker' has no attribute {name!r}")
