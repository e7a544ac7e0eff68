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
    read_with : SceneOptions or None
        The up axis and scale the file was read with (None: built in memory,
        already z up in metres).
    """

    instances: list[MeshInstance]
    name: str = "scene"
    output_frame: np.ndarray = field(default_factory=lambda: np.linalg.inv(Y_UP_TO_Z_UP))
    skipped_meshes: list[str] = field(default_factory=list)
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
        Missing, unreadable or empty files, unsupported formats and
        non-finite vertices, with a one-line message naming the file.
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
    if path.suffix.lower() in (".gltf", ".glb"):
        _check_required_extensions(path)
    try:
        loaded = trimesh.load(str(path), force="scene", process=False)
    except ImportError:
        # trimesh reaches for an optional text-encoding detector when a text format
        # (OBJ, ASCII PLY) will not decode: the file is binary junk or corrupt
        raise SceneError(f"{path}: cannot read scene (not valid {path.suffix[1:].upper()} "
                         "text: the file is corrupt or not that format)") from None
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise SceneError(f"{path}: cannot read scene ({type(exc).__name__}: {exc})") from None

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
        if not np.isfinite(vertices).all():
            raise SceneError(f"{path}: mesh '{geometry_name}' has non-finite vertex "
                             "coordinates (NaN or inf); fix or remove them in the source")
        # trimesh computes smooth normals on demand; only trust normals the file carried
        # (they are then in the cache before anyone asks), else shade flat.
        has_normals = "vertex_normals" in mesh._cache.cache
        uv = getattr(mesh.visual, "uv", None)
        name = _unique(_node_name(loaded.graph, node, geometry_name), used)
        to_world = frame @ np.asarray(transform, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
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
                 read_with=options)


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


def _check_required_extensions(path: Path) -> None:
    """Refuse a glTF whose ``extensionsRequired`` names one that changes geometry and
    that baker cannot decode: it would bake wrong, not fail."""
    document = _gltf_json(path)
    required = document.get("extensionsRequired") if isinstance(document, dict) else None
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

    trimesh gives the second and later primitives of a glTF mesh frames named
    ``<node>_<6 random hex digits>``; name those ``<node>/<geometry>`` instead,
    so that a bake's output names do not change from run to run.
    """
    parent = graph.transforms.parents.get(node)
    suffix = node[len(parent) + 1:] if parent and node.startswith(f"{parent}_") else ""
    if len(suffix) == 6 and all(c in "0123456789abcdef" for c in suffix):
        return f"{parent}/{geometry}"
    return str(node)


def _unique(name: str, used: set[str]) -> str:
    candidate, n = name, 1
    while candidate in used:
        n += 1
        candidate = f"{name}.{n}"
    used.add(candidate)
    return candidate
