"""Small glTF files built from arrays, for tests of what the reader does with odd content."""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

_COMPONENT = {np.dtype(np.int8): 5120, np.dtype(np.uint8): 5121, np.dtype(np.int16): 5122,
              np.dtype(np.uint16): 5123, np.dtype(np.uint32): 5125, np.dtype(np.float32): 5126}
_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}


class GltfBuilder:
    """A glTF document with one buffer: add arrays as accessors, then write .gltf or .glb."""

    def __init__(self):
        self.data = bytearray()
        self.document = {"asset": {"version": "2.0"}, "scenes": [{"nodes": []}], "scene": 0,
                         "nodes": [], "meshes": [], "accessors": [], "bufferViews": [],
                         "buffers": [{"byteLength": 0}]}

    def view(self, array: np.ndarray) -> int:
        """A buffer view holding ``array``'s bytes; returns its index."""
        self.data.extend(b"\0" * (-len(self.data) % 4))
        payload = np.ascontiguousarray(array).tobytes()
        self.document["bufferViews"].append({"buffer": 0, "byteOffset": len(self.data),
                                             "byteLength": len(payload)})
        self.data.extend(payload)
        return len(self.document["bufferViews"]) - 1

    def accessor(self, array: np.ndarray, **fields) -> int:
        """An accessor of ``array`` ((N,) or (N, C)); returns its index."""
        array = np.asarray(array)
        columns = 1 if array.ndim == 1 else array.shape[1]
        entry = {"bufferView": self.view(array), "componentType": _COMPONENT[array.dtype],
                 "count": len(array), "type": _TYPE[columns]}
        if array.dtype == np.float32 and columns == 3:
            entry["min"] = array.min(axis=0).tolist()
            entry["max"] = array.max(axis=0).tolist()
        entry.update(fields)
        self.document["accessors"].append(entry)
        return len(self.document["accessors"]) - 1

    def mesh(self, name: str, vertices, faces=None, **primitive) -> int:
        """A one-primitive mesh (float32 positions, uint32 indices) and a node placing it."""
        prim = {"attributes": {"POSITION": self.accessor(np.asarray(vertices, np.float32))}}
        if faces is not None:
            prim["indices"] = self.accessor(np.asarray(faces, np.uint32).ravel())
        prim.update(primitive)
        self.document["meshes"].append({"name": name, "primitives": [prim]})
        return self.node(name, len(self.document["meshes"]) - 1)

    def node(self, name: str, mesh: int, **fields) -> int:
        self.document["nodes"].append({"name": name, "mesh": mesh, **fields})
        index = len(self.document["nodes"]) - 1
        self.document["scenes"][0]["nodes"].append(index)
        return index

    def finish(self, suffix: str) -> None:
        """Complete the document for a ``.gltf`` (data URI) or ``.glb`` file: after
        this, :meth:`write` writes the document as it is (edits to it included)."""
        self.data.extend(b"\0" * (-len(self.data) % 4))
        self.document["buffers"][0]["byteLength"] = len(self.data)
        if suffix == ".gltf":
            self.document["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                                  + base64.b64encode(self.data).decode())
        self.finished = suffix

    def write(self, path: Path) -> Path:
        """Write the document as .gltf or .glb, by ``path``'s suffix."""
        if getattr(self, "finished", None) != path.suffix:
            self.finish(path.suffix)
        text = json.dumps(self.document)
        if path.suffix == ".gltf":
            path.write_text(text)
            return path
        text = text.encode()
        text += b" " * (-len(text) % 4)
        body = (struct.pack("<II", len(text), 0x4E4F534A) + text
                + struct.pack("<II", len(self.data), 0x004E4942) + bytes(self.data))
        path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
        return path
