"""glTF output: the scene's meshes with the lightmap UVs as TEXCOORD_1 (pygltflib).

Each mesh instance becomes a node (its name, its transform into the glTF
frame: y up, metres) with a mesh of the lightmap's vertex layout (xatlas
splits vertices along chart seams), one primitive per atlas page.  Each
page has a material whose ``occlusionTexture`` (``texCoord: 1``) is the
page's lightmap as an embedded PNG; the EXR beside the file is named in the
material's ``extras`` (glTF has no ratified EXR or lightmap extension).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import write_bytes_atomic
from .scene import Scene
from .unwrap import Atlas

_ARRAY_BUFFER = 34962
_ELEMENT_ARRAY_BUFFER = 34963
_FLOAT = 5126
_UNSIGNED_INT = 5125
_LINEAR = 9729
_CLAMP_TO_EDGE = 33071


class _Blob:
    """Accumulates the binary chunk and its buffer views and accessors."""

    def __init__(self, gltf):
        self.gltf = gltf
        self.data = bytearray()

    def view(self, payload: bytes, target: int | None = None) -> int:
        import pygltflib

        self.data.extend(b"\0" * (-len(self.data) % 4))
        self.gltf.bufferViews.append(pygltflib.BufferView(
            buffer=0, byteOffset=len(self.data), byteLength=len(payload), target=target))
        self.data.extend(payload)
        return len(self.gltf.bufferViews) - 1

    def accessor(self, array: np.ndarray, kind: str, target: int, bounds: bool = False) -> int:
        import pygltflib

        component = _UNSIGNED_INT if array.dtype == np.uint32 else _FLOAT
        view = self.view(np.ascontiguousarray(array).tobytes(), target)
        flat = array.reshape(len(array), -1)
        self.gltf.accessors.append(pygltflib.Accessor(
            bufferView=view, componentType=component, count=len(array), type=kind,
            min=flat.min(axis=0).tolist() if bounds else None,
            max=flat.max(axis=0).tolist() if bounds else None))
        return len(self.gltf.accessors) - 1


def write_glb(path: str | Path, scene: Scene, atlas: Atlas, page_pngs: list[bytes],
              page_exr_names: list[str]) -> None:
    """Write the scene with its lightmap UVs and textures as a binary glTF, atomically.

    Parameters
    ----------
    path : path-like
        Output ``.glb``.
    scene : Scene
    atlas : Atlas
        The unwrap, one :class:`~baker.unwrap.MeshUV` per scene instance.
    page_pngs : list of bytes
        PNG of each atlas page (lightmap visibility, linear grey).
    page_exr_names : list of str
        File name of each page's EXR, relative to the glb.
    """
    import pygltflib
    from . import __version__

    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator=f"baker {__version__}"))
    blob = _Blob(gltf)
    gltf.samplers.append(pygltflib.Sampler(magFilter=_LINEAR, minFilter=_LINEAR,
                                           wrapS=_CLAMP_TO_EDGE, wrapT=_CLAMP_TO_EDGE))
    for page, png in enumerate(page_pngs):
        gltf.images.append(pygltflib.Image(bufferView=blob.view(png), mimeType="image/png",
                                           name=f"lightmap.{page}"))
        gltf.textures.append(pygltflib.Texture(source=page, sampler=0))
        gltf.materials.append(pygltflib.Material(
            name=f"lightmap.{page}",
            pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(metallicFactor=0.0,
                                                                roughnessFactor=1.0),
            occlusionTexture=pygltflib.OcclusionTextureInfo(index=page, texCoord=1),
            extras={"lightmap_exr": page_exr_names[page]}))

    for inst, uv in zip(scene.instances, atlas.meshes):
        attributes = pygltflib.Attributes(
            POSITION=blob.accessor(inst.vertices[uv.source_vertex].astype(np.float32), "VEC3",
                                   _ARRAY_BUFFER, bounds=True),
            TEXCOORD_1=blob.accessor(uv.uv.astype(np.float32), "VEC2", _ARRAY_BUFFER))
        if inst.normals is not None:
            normals = inst.normals[uv.source_vertex]
            length = np.linalg.norm(normals, axis=1, keepdims=True)
            normals = np.where(length > 0, normals / np.maximum(length, 1e-30), [0.0, 0.0, 1.0])
            attributes.NORMAL = blob.accessor(normals.astype(np.float32), "VEC3", _ARRAY_BUFFER)
        # glTF requires TEXCOORD_0 before TEXCOORD_1: without a UV set of its own the
        # mesh gets the lightmap UVs as both (the same accessor)
        attributes.TEXCOORD_0 = attributes.TEXCOORD_1 if inst.uv0 is None else blob.accessor(
            inst.uv0[uv.source_vertex].astype(np.float32), "VEC2", _ARRAY_BUFFER)
        matrix = scene.output_frame @ inst.to_world
        # baking winds a mirrored node's faces counter-clockwise in the world; glTF
        # has them clockwise under a mirroring matrix, as the file had them
        faces = uv.faces[:, ::-1] if np.linalg.det(matrix[:3, :3]) < 0 else uv.faces
        face_page = uv.page[faces[:, 0]]
        primitives = [
            pygltflib.Primitive(
                attributes=attributes, material=int(page),
                indices=blob.accessor(faces[face_page == page].astype(np.uint32).ravel(),
                                      "SCALAR", _ELEMENT_ARRAY_BUFFER))
            for page in np.unique(face_page)]
        gltf.meshes.append(pygltflib.Mesh(name=inst.mesh_name, primitives=primitives))
        gltf.nodes.append(pygltflib.Node(
            name=inst.name, mesh=len(gltf.meshes) - 1,
            matrix=None if np.allclose(matrix, np.eye(4), atol=0, rtol=0)
            else matrix.T.ravel().tolist()))  # glTF matrices are column-major

    gltf.scenes.append(pygltflib.Scene(nodes=list(range(len(gltf.nodes)))))
    gltf.scene = 0
    gltf.buffers.append(pygltflib.Buffer(byteLength=len(blob.data)))
    gltf.set_binary_blob(bytes(blob.data))
    write_bytes_atomic(path, b"".join(gltf.save_to_bytes()))
