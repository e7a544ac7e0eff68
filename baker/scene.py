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
from .gltf_document import GltfDocument, read_document

#: file suffixes that :func:`load_scene` reads
SCENE_SUFFIXES = (".glb", ".gltf", ".obj", ".ply")

#: rotation taking a y-up frame to the internal z-up frame (x, y, z) -> (x, -z, y)
Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
_AXIS_TO_Z_UP = {"y": Y_UP_TO_Z_UP, "z": np.eye(4)}


@dataclass
class SourcePlacement:
    """Where a glTF instance came from in its document, to write it back.

    Attributes
    ----------
    node, mesh : int
        Indices of the node and of the mesh it places.
    primitives : tuple of int
        The mesh's primitives baked (those holding triangles), in order.
    vertex_start, face_start : (P + 1,) int64
        Where each of those primitives' vertices and faces start in the
        instance's arrays: vertex ``v`` of primitive ``p`` is vertex
        ``v - vertex_start[p]`` of its accessors.
    mirrored : bool
        The node mirrors (negative determinant): the instance's triangles are
        wound the other way from the file's.
    """

    node: int
    mesh: int
    primitives: tuple
    vertex_start: np.ndarray
    face_start: np.ndarray
    mirrored: bool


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
    uv1 : (V, 2) float64 or None
        The file's second (glTF ``TEXCOORD_1``, a lightmap layout it may have).
    to_world : (4, 4) float64
        Mesh-local to internal world (z up, metres).
    source : SourcePlacement or None
        The node and primitives of a glTF document it was read from.
    """

    name: str
    mesh_name: str
    vertices: np.ndarray
    faces: np.ndarray
    to_world: np.ndarray
    normals: np.ndarray | None = None
    uv0: np.ndarray | None = None
    uv1: np.ndarray | None = None
    source: SourcePlacement | None = None

    def world_vertices(self) -> np.ndarray:
        """(V, 3) float64 vertex positions in the internal world frame."""
        m = self.to_world
        return self.vertices @ m[:3, :3].T + m[:3, 3]

    def world_normals(self) -> np.ndarray | None:
        """(V, 3) float64 unit vertex normals in the world frame, or None."""
        if self.normals is None:
            return None
        # the inverse transpose, as the cofactor matrix (rows r1 x r2, r2 x r0, r0 x r1)
        # with det's sign: defined for a node that flattens its mesh (scale 0) too
        m = self.to_world[:3, :3]
        cofactor = np.cross(m[[1, 2, 0]], m[[2, 0, 1]])
        n = self.normals @ (cofactor.T * (-1.0 if np.linalg.det(m) < 0 else 1.0))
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
    document : GltfDocument or None
        The glTF document the scene was read from, written back whole with
        the lightmap added; None for other formats and built scenes.
    """

    instances: list[MeshInstance]
    name: str = "scene"
    output_frame: np.ndarray = field(default_factory=lambda: np.linalg.inv(Y_UP_TO_Z_UP))
    skipped_meshes: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    read_with: SceneOptions | None = None
    document: GltfDocument | None = None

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
    glTF is read by baker's own reader (:func:`_load_gltf`), which keeps the
    document for the output; OBJ and PLY by trimesh.
    """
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
        return _load_gltf(path, options)
    import trimesh  # deferred: trimesh is slow to import and only needed here

    try:
        loaded = trimesh.load(str(path), force="scene", process=False)
    except ImportError:
        # trimesh reaches for an optional text-encoding detector when a text format
        # (OBJ, ASCII PLY) will not decode: the file is binary junk or corrupt
        raise SceneError(f"{path}: cannot read scene (not valid {path.suffix[1:].upper()} "
                         "text: the file is corrupt or not that format)") from None
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise SceneError(f"{path}: cannot read scene ({_read_failure(path, exc)})") from None

    frame = _frame(options)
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
        # trimesh computes smooth normals on demand; only trust normals the file carried
        # (they are then in the cache before anyone asks), else shade flat.
        has_normals = "vertex_normals" in mesh._cache.cache
        uv = getattr(mesh.visual, "uv", None)
        instances.append(_instance(
            path, name=_unique(_node_name(loaded.graph, node, geometry_name), used),
            mesh_name=str(geometry_name), vertices=vertices, faces=faces,
            to_world=frame @ np.asarray(transform, dtype=np.float64),
            normals=np.asarray(mesh.vertex_normals, dtype=np.float64) if has_normals else None,
            # trimesh flips v on load; store glTF's convention (v down)
            uv0=None if uv is None or len(uv) != len(vertices)
            else np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]).astype(np.float64)))
    if not instances:
        raise SceneError(f"{path}: the scene has no triangles to bake")
    return Scene(instances=instances, name=path.stem, skipped_meshes=skipped,
                 read_with=options)


def _frame(options: SceneOptions) -> np.ndarray:
    """(4, 4) file frame (its up axis, its unit) to the internal world frame."""
    return _AXIS_TO_Z_UP[options.up_axis] @ np.diag([options.scale] * 3 + [1.0])


def _instance(path: Path, name: str, mesh_name: str, vertices: np.ndarray, faces: np.ndarray,
              to_world: np.ndarray, **fields) -> MeshInstance:
    """A checked :class:`MeshInstance`: indices inside the vertices, finite coordinates,
    and a mirroring node's triangles wound back counter-clockwise in the world."""
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise SceneError(f"{path}: mesh '{mesh_name}' has a triangle index "
                         f"{int(faces.max() if faces.max() >= len(vertices) else faces.min())}"
                         f" outside its {len(vertices)} vertices; the file is corrupt: "
                         "re-export it")
    if not np.isfinite(vertices).all():
        raise SceneError(f"{path}: mesh '{mesh_name}' has non-finite vertex "
                         "coordinates (NaN or inf); fix or remove them in the source")
    if np.linalg.det(to_world[:3, :3]) < 0:
        # a mirroring node turns its triangles clockwise (glTF 2.0, 3.7.2.1): wind them
        # back, so face normals point out as in the file
        faces = faces[:, ::-1].copy()
    return MeshInstance(name=name, mesh_name=mesh_name, vertices=vertices, faces=faces,
                        to_world=to_world, **fields)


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


def _load_gltf(path: Path, options: SceneOptions) -> Scene:
    """Read a glTF/GLB with baker's own reader, keeping the document to write it back.

    Each node of the default scene that places a mesh is one instance: the
    triangles of all its primitives (triangle lists, strips and fans; sparse
    accessors applied), their vertices one primitive after another.
    """
    try:
        return _gltf_scene(path, options)
    except OSError as exc:
        raise SceneError(f"{path}: cannot read scene ({exc.strerror or exc})") from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError,
            MemoryError) as exc:  # a property of the wrong type or size anywhere
        raise SceneError(f"{path}: cannot read scene ({_what(exc)}); the file is corrupt: "
                         "re-export it") from None


def _gltf_scene(path: Path, options: SceneOptions) -> Scene:
    document = read_document(path)
    _check_required_extensions(path, document.json)
    notes = _check_references(path, document) + document.notes
    frame = _frame(options)
    meshes = _entries(document.json, "meshes")
    instances, skipped, used = [], [], set()
    for node, matrix in _placed_nodes(path, document.json):
        m = document.json["nodes"][node]["mesh"]
        try:
            parts = _mesh_triangles(document, meshes[m])
        except (SceneError, KeyError, TypeError, ValueError, IndexError) as exc:
            raise SceneError(f"{path}: mesh '{_name(meshes[m], m)}' cannot be read ("
                             f"{_what(exc)}); the file is corrupt: re-export it") from None
        if not parts:
            skipped.append(_name(meshes[m], m))
            continue
        vertex_start = np.cumsum([0] + [len(p["vertices"]) for p in parts])
        face_start = np.cumsum([0] + [len(p["faces"]) for p in parts])
        faces = np.concatenate([p["faces"] + v for p, v in zip(parts, vertex_start)])
        normals = None
        if any(p["normals"] is not None for p in parts):
            # a primitive without normals of its own is shaded flat (zeros: the face normal)
            normals = np.concatenate([np.zeros((len(p["vertices"]), 3)) if p["normals"] is None
                                      else p["normals"] for p in parts])
        uv0, uv1 = (np.concatenate([p[k] for p in parts])
                    if all(p[k] is not None for p in parts) else None for k in ("uv0", "uv1"))
        node_entry = document.json["nodes"][node]
        name = node_entry.get("name") if isinstance(node_entry.get("name"), str) \
            and node_entry.get("name") else _name(meshes[m], m)
        to_world = frame @ matrix
        instances.append(_instance(
            path, name=_unique(name, used), mesh_name=_name(meshes[m], m),
            vertices=np.concatenate([p["vertices"] for p in parts]), faces=faces,
            to_world=to_world, normals=normals, uv0=uv0, uv1=uv1,
            source=SourcePlacement(node=node, mesh=m,
                                   primitives=tuple(p["primitive"] for p in parts),
                                   vertex_start=vertex_start, face_start=face_start,
                                   mirrored=bool(np.linalg.det(to_world[:3, :3]) < 0))))
    if not instances:
        raise SceneError(f"{path}: the scene has no triangles to bake")
    return Scene(instances=instances, name=path.stem, skipped_meshes=skipped, notes=notes,
                 read_with=options, document=document)


def _what(exc: Exception) -> str:
    if isinstance(exc, KeyError):
        return f"a required property {exc} is missing"
    return str(exc) or type(exc).__name__


def _placed_nodes(path: Path, document: dict):
    """(node index, (4, 4) node-to-file matrix) of every node of the default scene that
    places a mesh, depth first in the file's order."""
    nodes = _entries(document, "nodes")
    scenes = _entries(document, "scenes")
    if scenes:
        chosen = document.get("scene", 0)
        if not (type(chosen) is int and 0 <= chosen < len(scenes)):
            raise SceneError(f"{path}: the default scene {chosen!r} does not exist; the file "
                             "is corrupt: re-export it")
        roots = scenes[chosen].get("nodes", [])
    else:  # no scenes: every node that is no other's child
        children = {c for n in nodes for c in (n.get("children") or [])
                    if isinstance(c, int)}
        roots = [n for n in range(len(nodes)) if n not in children]
    placed, seen = [], set()
    stack = [(r, np.eye(4)) for r in reversed(roots if isinstance(roots, list) else [])]
    while stack:
        n, parent = stack.pop()
        if not (type(n) is int and 0 <= n < len(nodes)):
            raise SceneError(f"{path}: a scene or node names node {n!r}, but the file has "
                             f"{len(nodes)}; the file is corrupt: re-export it")
        if n in seen:
            raise SceneError(f"{path}: node '{_name(nodes[n], n)}' is reached twice (a cycle "
                             "or two parents); the file is corrupt: re-export it")
        seen.add(n)
        matrix = parent @ _node_matrix(path, nodes[n], n)
        if nodes[n].get("mesh") is not None:
            placed.append((n, matrix))
        children = nodes[n].get("children") or []
        stack.extend((c, matrix) for c in reversed(children if isinstance(children, list)
                                                   else []))
    return placed


def _node_matrix(path: Path, node: dict, index: int) -> np.ndarray:
    """(4, 4) local transform of a glTF node: its ``matrix`` (column-major) or T R S."""
    try:
        if "matrix" in node:
            matrix = np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T
        else:
            t = np.array(node.get("translation", [0, 0, 0]), dtype=np.float64).reshape(3)
            x, y, z, w = np.array(node.get("rotation", [0, 0, 0, 1]),
                                  dtype=np.float64).reshape(4)
            scale = np.array(node.get("scale", [1, 1, 1]), dtype=np.float64).reshape(3)
            rotation = np.array([
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            norm = np.sqrt(x * x + y * y + z * z + w * w)
            if not norm > 1e-6:
                raise SceneError(f"{path}: node '{_name(node, index)}' has the rotation "
                                 f"({x:g}, {y:g}, {z:g}, {w:g}), no unit quaternion; the file "
                                 "is corrupt: re-export it")
            x, y, z, w = x / norm, y / norm, z / norm, w / norm  # as engines read it
            matrix = np.eye(4)
            matrix[:3, :3] = rotation * scale
            matrix[:3, 3] = t
    except (TypeError, ValueError):
        raise SceneError(f"{path}: node '{_name(node, index)}' has a transform that is not "
                         "numbers of the right count; the file is corrupt: re-export it") \
            from None
    if not np.isfinite(matrix).all():
        raise SceneError(f"{path}: node '{_name(node, index)}' has a non-finite transform; "
                         "fix it in the source")
    return matrix


def _mesh_triangles(document: GltfDocument, mesh: dict) -> list[dict]:
    """The surface primitives of a mesh that hold triangles, each as a dict: its index
    (``primitive``), ``vertices`` (V, 3), ``faces`` (F, 3) into them, ``normals``,
    ``uv0`` and ``uv1`` (or None)."""
    parts = []
    for k, prim in enumerate(_entries(mesh, "primitives")):
        mode = prim.get("mode", _TRIANGLES)
        if not (type(mode) is int and mode in _SURFACE_MODES):
            continue
        attributes = prim["attributes"]
        vertices = document.floats(attributes["POSITION"])
        if vertices.shape[1] != 3:
            raise SceneError("its POSITION is not VEC3")
        order = np.arange(len(vertices)) if prim.get("indices") is None \
            else document.accessor(prim["indices"]).ravel().astype(np.int64)
        faces = _triangles(order, mode)
        if len(faces) == 0:
            continue
        found = {}
        for key, name, columns in (("normals", "NORMAL", 3), ("uv0", "TEXCOORD_0", 2),
                                   ("uv1", "TEXCOORD_1", 2)):
            found[key] = None if attributes.get(name) is None \
                else document.floats(attributes[name])
            if found[key] is not None and found[key].shape != (len(vertices), columns):
                raise SceneError(f"its {name} does not match its POSITION")
        parts.append({"primitive": k, "vertices": vertices, "faces": faces, **found})
    return parts


def _triangles(order: np.ndarray, mode: int) -> np.ndarray:
    """(F, 3) triangles of a primitive's vertex order (glTF 2.0, 3.7.2.1)."""
    if mode == _TRIANGLES:
        if len(order) % 3:
            raise SceneError(f"its {len(order)} indices are not whole triangles")
        return order.reshape(-1, 3)
    n = max(0, len(order) - 2)
    i = np.arange(n)
    if mode == _TRIANGLE_FAN:  # (v0, v(i+1), v(i+2)): glTF's (v(i+1), v(i+2), v0) turned
        return np.column_stack([np.full(n, order[0]), order[i + 1], order[i + 2]]) \
            if n else np.zeros((0, 3), np.int64)
    # strip: every other triangle swaps its first two corners to keep the winding
    return np.column_stack([order[i + i % 2], order[i + 1 - i % 2], order[i + 2]])


def _check_references(path: Path, document: GltfDocument) -> list[str]:
    """Refuse nodes naming missing meshes and primitives naming missing accessors;
    returns notes on what is baked other than the file has it (skins, morph targets,
    points and lines left out)."""
    meshes = _entries(document.json, "meshes")
    accessors = _entries(document.json, "accessors")
    notes = []
    version = document.json.get("asset", {}).get("version") \
        if isinstance(document.json.get("asset"), dict) else None
    if not (isinstance(version, str) and version.startswith("2.")):
        raise SceneError(f"{path}: cannot read scene (glTF version {version!r}; baker reads "
                         "glTF 2.0: convert the file)")
    scenes = _entries(document.json, "scenes")
    chosen = document.json.get("scene", 0)
    if len(scenes) > 1 and type(chosen) is int and 0 <= chosen < len(scenes):
        notes.append(f"the file has {len(scenes)} scenes: the default one, "
                     f"'{_name(scenes[chosen], chosen)}', is baked; the output keeps them all")

    def refuse(what: str):
        raise SceneError(f"{path}: {what}; the file is corrupt: re-export it")

    def check(owner: str, value, count: int, what: str):
        if value is not None and not (type(value) is int and 0 <= value < count):
            refuse(f"{owner} names {what} {value!r}, but the file has {count}")

    for t, texture in enumerate(_entries(document.json, "textures")):
        check(f"texture {t}", texture.get("source"), len(_entries(document.json, "images")),
              "image")
        check(f"texture {t}", texture.get("sampler"), len(_entries(document.json, "samplers")),
              "sampler")
    for n, node in enumerate(_entries(document.json, "nodes")):
        mesh = node.get("mesh")
        if mesh is not None and not (type(mesh) is int and 0 <= mesh < len(meshes)):
            raise SceneError(f"{path}: node '{_name(node, n)}' names mesh {mesh!r}, but the "
                             f"file has {len(meshes)} meshes; the file is corrupt: re-export it")
        check(f"node '{_name(node, n)}'", node.get("skin"), len(_entries(document.json, "skins")),
              "skin")
        if not isinstance(node.get("children", []), list):
            refuse(f"node '{_name(node, n)}' has children {node['children']!r}, not a list")
        if "skin" in node and mesh is not None:
            notes.append(f"mesh '{_name(meshes[mesh], mesh)}' is skinned: baked in its rest "
                         "pose, without the skeleton's pose")
    materials = _entries(document.json, "materials")
    for m, mesh in enumerate(meshes):
        primitives = _entries(mesh, "primitives")
        if not primitives:
            refuse(f"mesh '{_name(mesh, m)}' has no primitives")
        dropped = {}
        for prim in primitives:
            check(f"mesh '{_name(mesh, m)}'", prim.get("material"), len(materials), "material")
            if not (type(prim.get("mode", _TRIANGLES)) is int and 0 <= prim.get(
                    "mode", _TRIANGLES) <= _TRIANGLE_FAN):
                refuse(f"mesh '{_name(mesh, m)}' has a primitive of mode "
                       f"{prim.get('mode')!r}, not a glTF one (0 to 6)")
            attributes = prim.get("attributes")
            used = [prim.get("indices"),
                    *(attributes.values() if isinstance(attributes, dict) else ())]
            for index in used:
                if index is not None and not (type(index) is int
                                              and 0 <= index < len(accessors)):
                    raise SceneError(f"{path}: mesh '{_name(mesh, m)}' names accessor "
                                     f"{index!r}, but the file has {len(accessors)}; the file "
                                     "is corrupt: re-export it")
            mode = prim.get("mode", _TRIANGLES)  # 0 to 6, checked above
            if mode not in _SURFACE_MODES:
                dropped[_MODE_NAMES[mode]] = dropped.get(_MODE_NAMES[mode], 0) + 1
        for label, count in dropped.items():
            notes.append(f"mesh '{_name(mesh, m)}': {count} primitive(s) of {label} left out "
                         "(no surface to bake)")
        if any(p.get("targets") for p in primitives):
            notes.append(f"mesh '{_name(mesh, m)}' has morph targets: baked in its base "
                         "shape, without their weights")
    return notes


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
