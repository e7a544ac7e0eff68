"""Scenes: mesh instances in one world frame.

Internally the world is right-handed, **z up**, in metres.  Each
:class:`MeshInstance` keeps its mesh-local geometry (for writing it back) and
the transform from that local frame to the internal world frame.  A mesh used
by several nodes gives one instance per node, because each placement gets its
own lightmap.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import SceneOptions
from .errors import SceneError

#: file suffixes that :func:`load_scene` reads
SCENE_SUFFIXES = (".glb", ".gltf", ".obj", ".ply")

#: rotation taking a y-up frame to the internal z-up frame (x, y, z) -> (x, -z, y)
Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
_AXIS_TO_Z_UP = {"y": Y_UP_TO_Z_UP, "z": np.eye(4)}


@dataclass
class MeshInstance:
    """One mesh placed by one node.

    Attributes
    ----------
    name : str
        Unique instance name (the node name, made unique).
    mesh_name : str
        Name of the mesh (geometry) in the source file.
    vertices : (V, 3) float64
        Mesh-local vertex positions, as in the file.
    faces : (F, 3) int64
        Triangles, indices into ``vertices``.
    normals : (V, 3) float64 or None
        Mesh-local vertex normals when the file has them; None means the
        surface is shaded with flat face normals.
    uv0 : (V, 2) float64 or None
        The file's first texture coordinates (glTF convention, v down).
    to_world : (4, 4) float64
        Mesh-local to internal world (z up, metres).
    """

    name: str
    mesh_name: str
    vertices: np.ndarray
    faces: np.ndarray
    to_world: np.ndarray
    normals: np.ndarray | None = None
    uv0: np.ndarray | None = None

    def world_vertices(self) -> np.ndarray:
        """(V, 3) float64 vertex positions in the internal world frame."""
        m = self.to_world
        return self.vertices @ m[:3, :3].T + m[:3, 3]

    def world_normals(self) -> np.ndarray | None:
        """(V, 3) float64 unit vertex normals in the world frame, or None."""
        if self.normals is None:
            return None
        n = self.normals @ np.linalg.inv(self.to_world[:3, :3])  # inverse transpose
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


@dataclass
class Scene:
    """Mesh instances plus the frame they were read in.

    Attributes
    ----------
    instances : list of MeshInstance
    name : str
        Stem used for output file names.
    output_frame : (4, 4) float64
        Internal world frame to the output glTF frame (y up, metres).
    skipped_meshes : list of str
        Meshes without faces that were left out.
    notes : list of str
        What was read other than as the file has it, one line each (a
        skinned mesh baked in its rest pose, primitives of lines or points
        left out); the report and the command line show them.
    read_with : SceneOptions or None
        The up axis and scale the file was read with (None: built in memory,
        already z up in metres).
    """

    instances: list[MeshInstance]
    name: str = "scene"
    output_frame: np.ndarray = field(default_factory=lambda: np.linalg.inv(Y_UP_TO_Z_UP))
    skipped_meshes: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    read_with: SceneOptions | None = None

    def transformed(self, matrix: np.ndarray) -> "Scene":
        """The scene with every instance moved by a (4, 4) world-frame transform."""
        return dataclasses.replace(self, instances=[
            dataclasses.replace(inst, to_world=np.asarray(matrix, np.float64) @ inst.to_world)
            for inst in self.instances])

    def bounds(self) -> np.ndarray:
        """(2, 3) world-space min and max corner of all instances."""
        points = np.concatenate([inst.world_vertices() for inst in self.instances])
        return np.stack([points.min(axis=0), points.max(axis=0)])


def load_scene(path: str | Path, up_axis: str = "y", scale: float = 1.0) -> Scene:
    """Read a glTF/GLB, OBJ or PLY file into a :class:`Scene`.

    Parameters
    ----------
    path : path-like
    up_axis : {'y', 'z'}
        The file's up axis (glTF is y up).
    scale : float
        Metres per file unit.

    Raises
    ------
    SceneError
        Missing, unreadable or empty files, unsupported formats, glTF
        extensions that change geometry and cannot be decoded, references to
        missing meshes or accessors, triangle indices past the vertices and
        non-finite vertices, with a one-line message naming the file.

    Notes
    -----
    glTF is read by trimesh after a check of the document
    (:func:`_read_gltf_document`): sparse accessors are applied and triangle
    fans turned into triangles first, which trimesh would ignore or drop.
    """
    import trimesh  # deferred: trimesh is slow to import and only needed here

    options = SceneOptions(up_axis=up_axis, scale=scale)  # raises ConfigError when invalid
    path = Path(path)
    if path.is_dir():
        raise SceneError(f"{path}: is a folder; give a scene file ({', '.join(SCENE_SUFFIXES)})")
    if path.exists() and not path.is_file():
        raise SceneError(f"{path}: not a regular file (a pipe or device); give a scene file")
    if not path.is_file():
        raise SceneError(f"{path}: no such file")
    if path.suffix.lower() not in SCENE_SUFFIXES:
        raise SceneError(f"{path}: unsupported scene format '{path.suffix}'; "
                         f"use one of {', '.join(SCENE_SUFFIXES)}")
    source, notes = str(path), []
    if path.suffix.lower() in (".gltf", ".glb"):
        source, notes = _read_gltf_document(path)
    try:
        loaded = trimesh.load(source, force="scene", process=False,
                              **({} if isinstance(source, str) else {
                                  "file_type": "glb",
                                  "resolver": trimesh.resolvers.FilePathResolver(path.parent)}))
    except ImportError:
        # trimesh reaches for an optional text-encoding detector when a text format
        # (OBJ, ASCII PLY) will not decode: the file is binary junk or corrupt
        raise SceneError(f"{path}: cannot read scene (not valid {path.suffix[1:].upper()} "
                         "text: the file is corrupt or not that format)") from None
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise SceneError(f"{path}: cannot read scene ({_read_failure(path, exc)})") from None

    frame = _AXIS_TO_Z_UP[options.up_axis] @ np.diag([options.scale] * 3 + [1.0])
    instances, skipped, used = [], [], set()
    for node in loaded.graph.nodes_geometry:
        transform, geometry_name = loaded.graph[node]
        mesh = loaded.geometry[geometry_name]
        faces = getattr(mesh, "faces", None)
        if faces is None or len(faces) == 0:
            skipped.append(str(geometry_name))
            continue
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 \
                or faces.shape[1] != 3:
            raise SceneError(f"{path}: mesh '{geometry_name}' has vertices or triangles that "
                             "are not triples (a line with too few numbers); the file is "
                             "corrupt: re-export it")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise SceneError(f"{path}: mesh '{geometry_name}' has a triangle index "
                             f"{int(faces.max() if faces.max() >= len(vertices) else faces.min())}"
                             f" outside its {len(vertices)} vertices; the file is corrupt: "
                             "re-export it")
        if not np.isfinite(vertices).all():
            raise SceneError(f"{path}: mesh '{geometry_name}' has non-finite vertex "
                             "coordinates (NaN or inf); fix or remove them in the source")
        # trimesh computes smooth normals on demand; only trust normals the file carried
        # (they are then in the cache before anyone asks), else shade flat.
        has_normals = "vertex_normals" in mesh._cache.cache
        uv = getattr(mesh.visual, "uv", None)
        name = _unique(_node_name(loaded.graph, node, geometry_name), used)
        to_world = frame @ np.asarray(transform, dtype=np.float64)
        if np.linalg.det(to_world[:3, :3]) < 0:
            # a mirroring node turns its triangles clockwise (glTF 2.0, 3.7.2.1): wind them
            # back, so face normals point out as in the file
            faces = faces[:, ::-1].copy()
        instances.append(MeshInstance(
            name=name,
            mesh_name=str(geometry_name),
            vertices=vertices,
            faces=faces,
            to_world=to_world,
            normals=np.asarray(mesh.vertex_normals, dtype=np.float64) if has_normals else None,
            # trimesh flips v on load; store glTF's convention (v down)
            uv0=None if uv is None or len(uv) != len(vertices)
            else np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]).astype(np.float64),
        ))
    if not instances:
        raise SceneError(f"{path}: the scene has no triangles to bake")
    return Scene(instances=instances, name=path.stem,
                 output_frame=np.linalg.inv(Y_UP_TO_Z_UP), skipped_meshes=skipped,
                 notes=notes, read_with=options)


#: prefixes of glTF extensions a file may require that change no geometry
_GEOMETRY_NEUTRAL = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "KHR_lights_punctual")

#: what the required extensions baker cannot read would change (trimesh ignores them or
#: misreads them: Draco meshes became zeros, quantized ones 32767 times too large)
_UNREAD = {
    "KHR_draco_mesh_compression": "Draco-compressed meshes",
    "EXT_meshopt_compression": "meshopt-compressed buffers",
    "KHR_mesh_quantization": "quantized vertex attributes",
    "EXT_mesh_gpu_instancing": "GPU-instanced meshes",
}


#: glTF primitive modes (glTF 2.0, 3.7.2.1)
_TRIANGLES, _TRIANGLE_FAN = 4, 6
_SURFACE_MODES = (4, 5, 6)
_MODE_NAMES = {0: "POINTS", 1: "LINES", 2: "LINE_LOOP", 3: "LINE_STRIP"}

#: numpy dtype and components of glTF accessors
_COMPONENT_DTYPE = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9,
                    "MAT4": 16}


def _read_gltf_document(path: Path):
    """Check a glTF's document before trimesh reads it; returns (source, notes).

    ``source`` is the path, or the file rewritten as GLB bytes (a
    ``BytesIO``) where trimesh would misread it: sparse accessors applied
    (trimesh ignores them: a tower's sparse top stayed where the base put
    it) and triangle fans turned into triangle lists (trimesh drops them).
    ``notes`` says what is baked other than the file has it.
    """
    document = _gltf_json(path)
    if not isinstance(document, dict):
        return str(path), []  # trimesh reports the file as it finds it
    _check_required_extensions(path, document)
    meshes, accessors = _entries(document, "meshes"), _entries(document, "accessors")
    notes, rewrite = [], False
    for n, node in enumerate(_entries(document, "nodes")):
        mesh = node.get("mesh")
        if mesh is not None and not (type(mesh) is int and 0 <= mesh < len(meshes)):
            raise SceneError(f"{path}: node '{_name(node, n)}' names mesh {mesh!r}, but the "
                             f"file has {len(meshes)} meshes; the file is corrupt: re-export it")
        if "skin" in node and mesh is not None:
            notes.append(f"mesh '{_name(meshes[mesh], mesh)}' is skinned: baked in its rest "
                         "pose, without the skeleton's pose")
    for m, mesh in enumerate(meshes):
        primitives = _entries(mesh, "primitives")
        dropped = {}
        for prim in primitives:
            attributes = prim.get("attributes")
            used = [prim.get("indices"),
                    *(attributes.values() if isinstance(attributes, dict) else ())]
            for index in used:
                if index is not None and not (type(index) is int
                                              and 0 <= index < len(accessors)):
                    raise SceneError(f"{path}: mesh '{_name(mesh, m)}' names accessor "
                                     f"{index!r}, but the file has {len(accessors)}; the file "
                                     "is corrupt: re-export it")
                if index is not None and "sparse" in accessors[index]:
                    rewrite = True
            mode = prim.get("mode", _TRIANGLES)
            if type(mode) is int and mode == _TRIANGLE_FAN:
                rewrite = True
            elif not (type(mode) is int and mode in _SURFACE_MODES):
                label = _MODE_NAMES.get(mode, f"mode {mode!r}") if type(mode) is int \
                    else f"mode {mode!r}"
                dropped[label] = dropped.get(label, 0) + 1
        for label, count in dropped.items():
            notes.append(f"mesh '{_name(mesh, m)}': {count} primitive(s) of {label} left out "
                         "(no surface to bake)")
        if any(p.get("targets") for p in primitives):
            notes.append(f"mesh '{_name(mesh, m)}' has morph targets: baked in its base "
                         "shape, without their weights")
    return (_rewritten_gltf(path) if rewrite else str(path)), notes


def _read_failure(path: Path, exc: Exception) -> str:
    """What trimesh's exception says about a file, in the user's terms."""
    if path.suffix.lower() == ".obj" and isinstance(exc, IndexError):
        return "a face names a vertex the file does not have; the file is corrupt: re-export it"
    if "allow_anywhere" in str(exc):  # trimesh's resolver refusing a path outside the folder
        return ("a buffer or image URI points outside the scene's folder; baker reads only "
                "files beside the scene")
    return f"{type(exc).__name__}: {exc}" if str(exc) else \
        f"{type(exc).__name__}: its data does not match its own description"


def _entries(owner: dict, key: str) -> list[dict]:
    """The objects of a glTF array (a malformed file may hold anything: other values
    count as empty objects, trimesh reports what it cannot read)."""
    value = owner.get(key)
    return [e if isinstance(e, dict) else {} for e in value] if isinstance(value, list) else []


def _name(entry: dict, index: int) -> str:
    name = entry.get("name")
    return name if isinstance(name, str) and name else str(index)


def _rewritten_gltf(path: Path):
    """The glTF as GLB bytes with its sparse accessors applied and its triangle fans
    made triangle lists, for trimesh to read."""
    import io

    import pygltflib

    try:
        gltf = pygltflib.GLTF2().load(str(path))
        gltf.convert_buffers(pygltflib.BufferFormat.BINARYBLOB)
        blob = bytearray(gltf.binary_blob() or b"")

        def append(array: np.ndarray) -> int:
            blob.extend(b"\0" * (-len(blob) % 4))
            gltf.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob),
                                                         byteLength=array.nbytes))
            blob.extend(array.tobytes())
            return len(gltf.bufferViews) - 1

        for accessor in gltf.accessors:
            if accessor.sparse is not None:
                dense = _accessor_data(gltf, blob, accessor)
                accessor.bufferView, accessor.byteOffset = append(dense), 0
                accessor.sparse = None
        for mesh in gltf.meshes:
            for prim in mesh.primitives:
                if prim.mode == _TRIANGLE_FAN:
                    if prim.indices is None:
                        order = np.arange(gltf.accessors[prim.attributes.POSITION].count)
                    else:
                        order = _accessor_data(gltf, blob,
                                               gltf.accessors[prim.indices]).ravel()
                    fan = np.column_stack([np.full(max(0, len(order) - 2), order[:1]),
                                           order[1:-1], order[2:]]).astype("<u4").ravel()
                    gltf.accessors.append(pygltflib.Accessor(
                        bufferView=append(fan), componentType=5125, count=len(fan),
                        type="SCALAR"))
                    prim.indices, prim.mode = len(gltf.accessors) - 1, _TRIANGLES
        gltf.buffers = [pygltflib.Buffer(byteLength=len(blob))]
        gltf.set_binary_blob(bytes(blob))
        return io.BytesIO(b"".join(gltf.save_to_bytes()))
    except SceneError:
        raise
    except Exception as exc:  # pygltflib and numpy raise many types for corrupt files
        raise SceneError(f"{path}: cannot read scene ({type(exc).__name__}: {exc})") from None


def _accessor_data(gltf, blob: bytes | bytearray, accessor) -> np.ndarray:
    """(count, components) array of an accessor of a one-buffer glTF, sparse applied:
    a copy, so no view of ``blob`` outlives the call (the blob grows afterwards)."""
    dtype = np.dtype(_COMPONENT_DTYPE[accessor.componentType])
    columns = _TYPE_COMPONENTS[accessor.type]
    if accessor.bufferView is None:
        data = np.zeros((accessor.count, columns), dtype)
    else:
        view = gltf.bufferViews[accessor.bufferView]
        start = (view.byteOffset or 0) + (accessor.byteOffset or 0)
        stride = view.byteStride or dtype.itemsize * columns
        rows = np.lib.stride_tricks.as_strided(
            np.frombuffer(blob, np.uint8, count=(accessor.count - 1) * stride
                          + dtype.itemsize * columns, offset=start),
            (accessor.count, dtype.itemsize * columns), (stride, 1))
        data = np.ascontiguousarray(rows).view(dtype).reshape(accessor.count, columns).copy()
    sparse = accessor.sparse
    if sparse is not None and sparse.count:
        where = sparse.indices
        view = gltf.bufferViews[where.bufferView]
        index = np.frombuffer(blob, np.dtype(_COMPONENT_DTYPE[where.componentType]),
                              count=sparse.count,
                              offset=(view.byteOffset or 0) + (where.byteOffset or 0))
        view = gltf.bufferViews[sparse.values.bufferView]
        values = np.frombuffer(blob, dtype, count=sparse.count * columns,
                               offset=(view.byteOffset or 0) + (sparse.values.byteOffset or 0))
        if index.max() >= accessor.count:
            raise SceneError("a sparse accessor's index is past its count")
        data[index.astype(np.int64)] = values.reshape(sparse.count, columns)
    return data


def _check_required_extensions(path: Path, document: dict) -> None:
    """Refuse a glTF whose ``extensionsRequired`` names one that changes geometry and
    that baker cannot decode: it would bake wrong, not fail."""
    required = document.get("extensionsRequired")
    if not isinstance(required, list):
        return
    for name in required:
        if isinstance(name, str) and not name.startswith(_GEOMETRY_NEUTRAL):
            what = _UNREAD.get(name, "an extension baker does not know")
            raise SceneError(f"{path}: requires the glTF extension {name} ({what}), which "
                             "baker cannot read; export the scene without it")


def _gltf_json(path: Path):
    """The JSON document of a .gltf or .glb, or None where it cannot be read (trimesh
    then reports the file as it finds it)."""
    import json
    import struct

    try:
        with open(path, "rb") as fh:
            if path.suffix.lower() == ".gltf":
                return json.loads(fh.read())
            header = fh.read(20)
            if len(header) < 20 or header[:4] != b"glTF":
                return None
            length, kind = struct.unpack("<II", header[12:20])
            if kind != 0x4E4F534A or length > path.stat().st_size:  # "JSON"
                return None
            return json.loads(fh.read(length))
    except (OSError, ValueError):
        return None


def _node_name(graph, node: str, geometry: str) -> str:
    """A stable name for a geometry node.

    trimesh gives the primitives of a multi-primitive glTF mesh child frames of
    the node, named ``<node>_<6 random hex digits>`` (trimesh 5.2.4) or
    ``<node>_<1, 2, ...>`` (5.2.5); name those ``<node>/<geometry>`` instead, so
    that a bake's output names do not change from run to run or with trimesh.
    """
    parent = graph.transforms.parents.get(node)
    suffix = node[len(parent) + 1:] if parent and node.startswith(f"{parent}_") else ""
    if (len(suffix) == 6 and all(c in "0123456789abcdef" for c in suffix)) or (
            suffix.isdigit() and not suffix.startswith("0")):
        return f"{parent}/{geometry}"
    return str(node)


def _unique(name: str, used: set[str]) -> str:
    candidate, n = name, 1
    while candidate in used:
        n += 1
        candidate = f"{name}.{n}"
    used.add(candidate)
    return candidate
