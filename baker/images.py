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
    """Read an EXR (or any image OpenImageIO reads): (H, W, C) float32 pixels and its
    ``baker:`` header attributes."""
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


def decode_image(data: bytes, mime_type: str) -> np.ndarray:
    """(H, W, C) float32 pixels in [0, 1] of an encoded image (PNG, JPEG, ...), row 0 at
    the top, values as stored (no transfer curve is undone).

    Raises
    ------
    OSError
        Bytes OpenImageIO cannot decode.
    """
    suffix = {"image/png": ".png", "image/jpeg": ".jpg", "image/webp": ".webp"}.get(
        mime_type, ".png")
    fd, tmp = tempfile.mkstemp(suffix=suffix)
    try:
        os.write(fd, data)
        os.close(fd)
        try:
            pixels, _ = read_exr(tmp)  # any format OpenImageIO reads, despite the name
        except OSError as exc:  # without the temporary file's name, which says nothing
            raise OSError(str(exc).replace(f"{tmp}: ", "").strip() or "unreadable") from None
        return pixels
    finally:
        os.unlink(tmp)


#: the ``Software`` attribute of the PNGs baker writes
SOFTWARE = "baker"


def written_by_baker(path: str | Path) -> bool:
    """Whether ``path`` is a PNG that :func:`encode_png` made."""
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    if image is None:
        oiio.geterror()  # clear it
        return False
    try:
        return image.format_name() == "png" and \
            image.spec().get_string_attribute("Software") == SOFTWARE
    finally:
        image.close()


def encode_png(image: np.ndarray) -> bytes:
    """8-bit PNG bytes of an (H, W) grey, (H, W, 3) RGB or (H, W, 4) RGBA image with
    values in [0, 1].

    Values are stored linearly (no transfer curve): glTF reads occlusion
    textures as linear data.
    """
    import OpenImageIO as oiio

    data = np.clip(np.rint(np.asarray(image, np.float64) * 255.0), 0, 255).astype(np.uint8)
    if data.ndim == 2:
        data = data[:, :, None]
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], "uint8")
    spec.attribute("Software", SOFTWARE)  # how baker knows its own pictures again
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


#: glTF sampler wrap modes
REPEAT, MIRRORED_REPEAT, CLAMP_TO_EDGE = 10497, 33648, 33071


def _wrapped(index: np.ndarray, size: int, mode: int) -> np.ndarray:
    if mode == REPEAT:
        return np.mod(index, size)
    if mode == MIRRORED_REPEAT:
        period = np.mod(index, 2 * size)
        return np.where(period < size, period, 2 * size - 1 - period)
    return np.clip(index, 0, size - 1)


def bilinear_footprint(uv: np.ndarray, width: int, height: int, wrap_s: int = CLAMP_TO_EDGE,
                       wrap_t: int = CLAMP_TO_EDGE):
    """The four texels a GPU reads for a bilinear sample at each of (N, 2) UVs, and
    their weights: (xs, ys, weights), each (N, 4).

    UVs follow glTF: (0, 0) is the top-left corner of the image, texel
    centres are at half-integers of ``uv * size``.  ``wrap_s`` and ``wrap_t``
    are glTF sampler wrap modes (REPEAT, MIRRORED_REPEAT, CLAMP_TO_EDGE).
    """
    x, y = uv[:, 0] * width - 0.5, uv[:, 1] * height - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0
    xs = _wrapped(np.stack([x0, x0 + 1, x0, x0 + 1], axis=1), width, wrap_s)
    ys = _wrapped(np.stack([y0, y0, y0 + 1, y0 + 1], axis=1), height, wrap_t)
    weights = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)
    return xs, ys, weights


def sample_bilinear(image: np.ndarray, uv: np.ndarray, wrap_s: int = CLAMP_TO_EDGE,
                    wrap_t: int = CLAMP_TO_EDGE) -> np.ndarray:
    """Bilinear samples of an (H, W) image at (N, 2) glTF UVs, as a GPU samples a
    texture (:func:`bilinear_footprint`)."""
    xs, ys, weights = bilinear_footprint(uv, image.shape[1], image.shape[0], wrap_s, wrap_t)
    return (image[ys, xs] * weights).sum(axis=1)
