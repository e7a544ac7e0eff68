"""Image files: lightmap EXRs and the PNG embedded in the glTF (OpenImageIO)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .atomic import atomic_path

EXR_DTYPES = ("half", "float")


def write_exr(path: str | Path, rgba: np.ndarray, dtype: str = "half",
              attributes: dict[str, str | int | float] | None = None) -> None:
    """Write an (H, W, 4) RGBA image as a zip-compressed EXR, atomically.

    ``attributes`` go into the header as ``baker:<name>`` (strings, ints or
    floats); row 0 of ``rgba`` is the first scanline (top of the image).
    """
    import OpenImageIO as oiio

    if dtype not in EXR_DTYPES:
        raise ValueError(f"dtype must be one of {EXR_DTYPES}, got {dtype!r}")
    height, width, channels = rgba.shape
    spec = oiio.ImageSpec(width, height, channels, dtype)
    spec.channelnames = ("R", "G", "B", "A")[:channels]
    spec.attribute("compression", "zip")
    # no DateTime (OpenImageIO adds the time of writing unless it is set empty): the same
    # bake writes the same bytes, so an unchanged page keeps its content-named file
    spec.attribute("DateTime", "")
    for key, value in (attributes or {}).items():
        spec.attribute(f"baker:{key}", value)
    _write(path, spec, np.ascontiguousarray(rgba, np.float32))


def read_exr(path: str | Path) -> tuple[np.ndarray, dict[str, object]]:
    """Read an EXR: (H, W, C) float32 pixels and its ``baker:`` header attributes."""
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise OSError(f"{path}: {oiio.geterror()}")
    try:
        spec = image.spec()
        pixels = image.read_image("float")
        attributes = {a.name[len("baker:"):]: a.value for a in spec.extra_attribs
                      if a.name.startswith("baker:")}
    finally:
        image.close()
    return np.asarray(pixels, np.float32).reshape(spec.height, spec.width, spec.nchannels), \
        attributes


def encode_png(image: np.ndarray) -> bytes:
    """8-bit PNG bytes of an (H, W) grey or (H, W, 3) RGB image with values in [0, 1].

    Values are stored linearly (no transfer curve): glTF reads occlusion
    textures as linear data.
    """
    import OpenImageIO as oiio

    data = np.clip(np.rint(np.asarray(image, np.float64) * 255.0), 0, 255).astype(np.uint8)
    if data.ndim == 2:
        data = data[:, :, None]
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], "uint8")
    fd, tmp = tempfile.mkstemp(suffix=".png")
    os.close(fd)
    try:
        _write_plain(tmp, spec, data)
        return Path(tmp).read_bytes()
    finally:
        os.unlink(tmp)


def _write(path, spec, pixels) -> None:
    with atomic_path(path) as tmp:
        _write_plain(tmp, spec, pixels)


def _write_plain(path, spec, pixels) -> None:
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise OSError(f"{path}: {oiio.geterror()}")
    try:
        if not out.open(str(path), spec) or not out.write_image(pixels):
            raise OSError(f"{path}: {out.geterror()}")
    finally:
        out.close()
