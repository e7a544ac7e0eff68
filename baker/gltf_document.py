"""glTF documents as their JSON and one binary buffer: reading, accessors, writing GLB.

A :class:`GltfDocument` is the file's JSON as plain dicts and lists (so every
property, extension and extra survives untouched) with all of its buffers
joined into one binary blob and its images embedded in it, the layout a GLB
has.  Reading is strict: a buffer or image outside the scene's folder, or
data shorter than the document says, is refused with a one-line
:class:`~baker.errors.SceneError`.
"""

from __future__ import annotations

import base64
import binascii
import json
import struct
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import SceneError

#: numpy dtype of each glTF accessor componentType
COMPONENT_DTYPE = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
#: componentType of each numpy dtype baker writes
DTYPE_COMPONENT = {np.dtype(v): k for k, v in COMPONENT_DTYPE.items()}
#: components of each accessor type
TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9,
                   "MAT4": 16}
_COMPONENTS_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}

ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963

_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = b"glTF", 0x4E4F534A, 0x004E4942
_IMAGE_TYPES = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
                ".webp": "image/webp", ".ktx2": "image/ktx2"}


@dataclass
class GltfDocument:
    """A glTF's JSON with one binary buffer.

    Attributes
    ----------
    json : dict
        The document; ``buffers`` is ``[{"byteLength": len(blob)}]`` and every
        buffer view names buffer 0.
    blob : bytearray
        The binary buffer (the GLB's BIN chunk).
    notes : list of str
        What could not be carried over (an image file that is missing), one
        line each.
    """

    json: dict
    blob: bytearray
    notes: list

    def entries(self, key: str) -> list:
        """The document's array ``key`` (empty when absent)."""
        value = self.json.get(key)
        return value if isinstance(value, list) else []

    def add(self, key: str, entry: dict) -> int:
        """Append ``entry`` to the array ``key``; returns its index."""
        self.json.setdefault(key, []).append(entry)
        return len(self.json[key]) - 1

    def add_view(self, payload: bytes, target: int | None = None,
                 stride: int | None = None) -> int:
        """Append bytes to the blob (4-byte aligned) as a new buffer view; returns its index."""
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(payload)}
        if target is not None:
            view["target"] = target
        if stride is not None:
            view["byteStride"] = stride
        self.blob.extend(payload)
        return self.add("bufferViews", view)

    def add_accessor(self, array: np.ndarray, like: dict | None = None,
                     target: int = ARRAY_BUFFER, bounds: bool = False) -> int:
        """Append a (count, components) or (count,) array as a new accessor.

        ``like`` is an accessor whose ``type`` and ``normalized`` flag the new one
        keeps (its dtype is the array's).  Vertex attributes whose elements are
        not a multiple of 4 bytes (a VEC3 of bytes) are padded with a stride,
        as glTF requires.
        """
        rows = array.reshape(len(array), -1)
        dtype = np.dtype(rows.dtype).newbyteorder("<")
        rows = np.ascontiguousarray(rows, dtype)
        element = rows.shape[1] * dtype.itemsize
        stride = None
        if target == ARRAY_BUFFER and element % 4:
            stride = element + (-element % 4)
            padded = np.zeros((len(rows), stride), np.uint8)
            padded[:, :element] = rows.view(np.uint8).reshape(len(rows), element)
            payload = padded.tobytes()
        else:
            payload = rows.tobytes()
        accessor = {"bufferView": self.add_view(payload, target, stride),
                    "componentType": DTYPE_COMPONENT[np.dtype(dtype.str)],
                    "count": len(rows),
                    "type": like["type"] if like else _COMPONENTS_TYPE[rows.shape[1]]}
        if like and like.get("normalized"):
            accessor["normalized"] = True
        if bounds:
            accessor["min"] = rows.min(axis=0).tolist()
            accessor["max"] = rows.max(axis=0).tolist()
        return self.add("accessors", accessor)

    def accessor(self, index: int) -> np.ndarray:
        """(count, components) array of accessor ``index`` in its own dtype, sparse
        values applied; a copy."""
        accessors = self.entries("accessors")
        if not (type(index) is int and 0 <= index < len(accessors)) \
                or not isinstance(accessors[index], dict):
            raise SceneError(f"accessor {index!r} does not exist")
        acc = accessors[index]
        if acc.get("componentType") not in COMPONENT_DTYPE or acc.get("type") not in \
                TYPE_COMPONENTS:
            raise SceneError(f"accessor {index} has componentType {acc.get('componentType')!r}"
                             f" and type {acc.get('type')!r}, not glTF's")
        dtype = np.dtype(COMPONENT_DTYPE[acc["componentType"]])
        columns = TYPE_COMPONENTS[acc["type"]]
        count = acc.get("count")
        if not (type(count) is int and count >= 0):
            raise SceneError(f"accessor {index} has count {count!r}")
        data = self._rows(acc.get("bufferView"), acc.get("byteOffset", 0), count,
                          dtype, columns) if acc.get("bufferView") is not None \
            else np.zeros((count, columns), dtype)
        sparse = acc.get("sparse")
        if sparse:
            n = sparse["count"]
            where = self._rows(sparse["indices"]["bufferView"],
                               sparse["indices"].get("byteOffset", 0), n,
                               np.dtype(COMPONENT_DTYPE[sparse["indices"]["componentType"]]),
                               1, packed=True).ravel().astype(np.int64)
            values = self._rows(sparse["values"]["bufferView"],
                                sparse["values"].get("byteOffset", 0), n, dtype, columns,
                                packed=True)
            if len(where) and (where.min() < 0 or where.max() >= count):
                raise SceneError(f"accessor {index}'s sparse index is past its count")
            data[where] = values
        return data

    def floats(self, index: int) -> np.ndarray:
        """Accessor ``index`` as float64, normalized integers mapped to [0, 1] or [-1, 1]."""
        data = self.accessor(index)
        if self.json["accessors"][index].get("normalized") and data.dtype.kind in "iu":
            return np.maximum(data.astype(np.float64) / np.iinfo(data.dtype).max, -1.0)
        return data.astype(np.float64)

    def texture(self, index: int) -> tuple[np.ndarray, tuple[int, int]]:
        """((H, W, C) float32 pixels in [0, 1], (wrapS, wrapT)) of texture ``index``.

        Raises
        ------
        SceneError
            A texture without an image in the file.
        OSError
            An image that cannot be decoded.
        """
        from .images import REPEAT, decode_image

        textures, images = self.entries("textures"), self.entries("images")
        entry = textures[index] if type(index) is int and 0 <= index < len(textures) else {}
        source = entry.get("source")
        image = images[source] if type(source) is int and 0 <= source < len(images) else {}
        if "bufferView" not in image:
            raise SceneError("it has no image in the file")
        data = self.view_bytes(image["bufferView"])
        try:
            pixels = decode_image(data, image.get("mimeType", "image/png"))
        except OSError as exc:
            raise OSError(f"its image cannot be decoded ({exc})") from None
        samplers, sampler = self.entries("samplers"), entry.get("sampler")
        sampler = samplers[sampler] if type(sampler) is int and 0 <= sampler < len(samplers) \
            else {}
        return pixels, (sampler.get("wrapS", REPEAT), sampler.get("wrapT", REPEAT))

    def view_bytes(self, index: int) -> bytes:
        """The bytes of buffer view ``index``."""
        views = self.entries("bufferViews")
        if not (type(index) is int and 0 <= index < len(views)):
            raise SceneError(f"buffer view {index!r} does not exist")
        start, length = views[index].get("byteOffset", 0), views[index].get("byteLength")
        if not (type(start) is int and type(length) is int and 0 <= start
                and 0 <= length <= len(self.blob) - start):
            raise SceneError(f"buffer view {index} lies outside the file's buffer")
        return bytes(self.blob[start:start + length])

    def _rows(self, view_index, offset, count, dtype, columns, packed=False) -> np.ndarray:
        views = self.entries("bufferViews")
        if not (type(view_index) is int and 0 <= view_index < len(views)):
            raise SceneError(f"buffer view {view_index!r} does not exist")
        view = views[view_index]
        element = dtype.itemsize * columns
        stride = element if packed else view.get("byteStride", element)
        fields = (view.get("byteOffset", 0), view.get("byteLength", 0), offset, stride)
        if not all(type(f) is int and f >= 0 for f in fields):
            raise SceneError(f"buffer view {view_index} or its accessor has a byte offset, "
                             "length or stride that is not a count of bytes")
        if stride < element:
            raise SceneError(f"buffer view {view_index}'s byteStride {stride} is shorter than "
                             f"its elements ({element} bytes)")
        start = view.get("byteOffset", 0) + offset
        if count == 0:
            return np.zeros((0, columns), dtype)
        span = (count - 1) * stride + element
        if offset < 0 or offset + span > view.get("byteLength", 0) or start + span > len(self.blob):
            raise SceneError(f"buffer view {view_index} is shorter than the accessor reading it")
        end = start + span
        raw = np.frombuffer(self.blob, np.uint8, count=end - start, offset=start)
        rows = np.lib.stride_tricks.as_strided(raw, (count, element), (stride, 1))
        return np.ascontiguousarray(rows).view(dtype).reshape(count, columns).copy()

    def glb_bytes(self) -> bytes:
        """The document as a GLB file (the JSON chunk padded with spaces, the
        binary one with zeros, as glTF 2.0 section 4.4 requires)."""
        self.json["buffers"] = [{"byteLength": len(self.blob)}] if self.blob else []
        text = json.dumps(self.json, separators=(",", ":"), ensure_ascii=False).encode()
        text += b" " * (-len(text) % 4)
        binary = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
        chunks = struct.pack("<II", len(text), _JSON_CHUNK) + text
        if self.blob:
            chunks += struct.pack("<II", len(binary), _BIN_CHUNK) + binary
        return _GLB_MAGIC + struct.pack("<II", 2, 12 + len(chunks)) + chunks


def read_document(path: Path) -> GltfDocument:
    """Read a .gltf or .glb into a :class:`GltfDocument`: buffers joined into one blob,
    images embedded as buffer views.

    Raises
    ------
    SceneError
        A file that is not glTF, a buffer that is missing, shorter than its
        ``byteLength`` or outside the scene's folder.
    """
    raw = path.read_bytes()
    if raw[:4] == _GLB_MAGIC:
        document, chunk = _parse_glb(path, raw)
    else:
        try:
            document, chunk = json.loads(raw), None
        except (UnicodeDecodeError, ValueError) as exc:
            raise SceneError(f"{path}: cannot read scene (not glTF JSON: {exc})") from None
    if not isinstance(document, dict):
        raise SceneError(f"{path}: cannot read scene (the glTF JSON is not an object)")
    doc = GltfDocument(json=document, blob=bytearray(), notes=[])
    starts = []
    for b, buffer in enumerate(doc.entries("buffers")):
        if not isinstance(buffer, dict):
            raise SceneError(f"{path}: buffer {b} is not an object; the file is corrupt")
        data = _buffer_bytes(path, buffer, b, chunk)
        length = buffer.get("byteLength")
        if not (type(length) is int and 0 <= length <= len(data)):
            raise SceneError(f"{path}: buffer {b} holds {len(data)} bytes, not the "
                             f"byteLength {length!r} it declares; the file is corrupt or "
                             "truncated")
        doc.blob.extend(b"\0" * (-len(doc.blob) % 8))
        starts.append(len(doc.blob))
        doc.blob.extend(data[:length])
    for v, view in enumerate(doc.entries("bufferViews")):
        if not isinstance(view, dict) or not (type(view.get("buffer")) is int
                                              and 0 <= view["buffer"] < len(starts)):
            raise SceneError(f"{path}: buffer view {v} names no buffer of the file; the file "
                             "is corrupt: re-export it")
        view["byteOffset"] = starts[view.pop("buffer")] + view.get("byteOffset", 0)
        view["buffer"] = 0
    doc.json["buffers"] = [{"byteLength": len(doc.blob)}]
    for i, image in enumerate(doc.entries("images")):
        if isinstance(image, dict) and isinstance(image.get("uri"), str):
            _embed_image(path, doc, image, i)
    return doc


def _parse_glb(path: Path, raw: bytes):
    """(JSON document, BIN chunk or None) of a GLB file."""
    if len(raw) < 20:
        raise SceneError(f"{path}: cannot read scene (a GLB header without content; the file "
                         "is truncated)")
    version = struct.unpack_from("<I", raw, 4)[0]
    if version != 2:
        raise SceneError(f"{path}: cannot read scene (a GLB of version {version}; baker reads "
                         "glTF 2.0: convert the file)")
    offset, document, binary = 12, None, None
    while offset + 8 <= len(raw):
        length, kind = struct.unpack_from("<II", raw, offset)
        chunk = raw[offset + 8:offset + 8 + length]
        if len(chunk) < length:
            raise SceneError(f"{path}: cannot read scene (a GLB chunk runs past the end of "
                             "the file; the file is truncated)")
        if kind == _JSON_CHUNK and document is None:
            try:
                document = json.loads(chunk)
            except (UnicodeDecodeError, ValueError) as exc:
                raise SceneError(f"{path}: cannot read scene (its JSON chunk is not JSON: "
                                 f"{exc})") from None
        elif kind == _BIN_CHUNK and binary is None:
            binary = chunk
        offset += 8 + length + (-length % 4)
    if document is None:
        raise SceneError(f"{path}: cannot read scene (a GLB without a JSON chunk; the file is "
                         "corrupt)")
    return document, binary


def _buffer_bytes(path: Path, buffer: dict, index: int, chunk: bytes | None) -> bytes:
    uri = buffer.get("uri")
    if uri is None:
        if chunk is None:
            raise SceneError(f"{path}: buffer {index} has no data (no uri and no GLB binary "
                             "chunk); the file is corrupt")
        return chunk
    if not isinstance(uri, str):
        raise SceneError(f"{path}: buffer {index} has a uri that is not a string; the file is "
                         "corrupt")
    return _uri_bytes(path, uri, f"buffer {index}")


def _uri_bytes(path: Path, uri: str, what: str) -> bytes:
    """Bytes of a data URI, or of a file beside the scene (never outside its folder)."""
    if uri.startswith("data:"):
        header, _, payload = uri.partition(",")
        try:
            if header.endswith(";base64"):
                return base64.b64decode(payload, validate=True)
            return urllib.parse.unquote_to_bytes(payload)
        except (binascii.Error, ValueError):
            raise SceneError(f"{path}: {what} has a data URI that is not valid base64; the "
                             "file is corrupt") from None
    folder = path.resolve().parent
    target = (folder / urllib.parse.unquote(uri)).resolve()
    if "://" in uri or not target.is_relative_to(folder):
        raise SceneError(f"{path}: {what} points outside the scene's folder ({uri}); baker "
                         "reads only files beside the scene")
    try:
        return target.read_bytes()
    except OSError as exc:
        raise SceneError(f"{path}: {what} names {uri}, which cannot be read "
                         f"({exc.strerror or exc}); put it beside the scene") from None


def _embed_image(path: Path, doc: GltfDocument, image: dict, index: int) -> None:
    """Move an image given by URI into the blob, so that the GLB is self-contained.  A
    missing image file does not stop the bake: it is left by URI and noted."""
    uri = image["uri"]
    try:
        data = _uri_bytes(path, uri, f"image {index}")
    except SceneError as exc:
        if uri.startswith("data:"):
            raise
        doc.notes.append(f"{str(exc).split(': ', 1)[1]}: it is left as a URI the output "
                         "cannot resolve")
        return
    mime = image.get("mimeType")
    if not isinstance(mime, str):
        mime = uri[5:].split(";")[0].split(",")[0] if uri.startswith("data:") \
            else _IMAGE_TYPES.get(Path(urllib.parse.unquote(uri)).suffix.lower(), "image/png")
    del image["uri"]
    image["mimeType"] = mime
    image["bufferView"] = doc.add_view(data)
