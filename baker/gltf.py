"""glTF output: the input scene written back whole, with the lightmap added.

For a glTF input the output is the input document (its scenes, node
hierarchy, names, transforms, materials, textures, samplers, cameras,
animations, skins, extensions and extras) with three changes:

- every baked primitive is rewritten in the lightmap's vertex layout (xatlas
  splits vertices along chart seams): each of its vertex attributes and morph
  targets is carried over through that split, the lightmap UVs are added as
  ``TEXCOORD_1`` (a ``TEXCOORD_n`` of the input moves to ``TEXCOORD_n+1``,
  and the material's ``texCoord`` with it), and it is split into one
  primitive per atlas page it lies on;
- each material is given, per page, the page's lightmap as
  ``occlusionTexture`` on ``texCoord: 1`` (an embedded PNG) and ``extras``
  naming the page's EXR; a material's own occlusion texture, which the
  lightmap PNG is multiplied by (:mod:`baker.material_occlusion`), is named
  in ``extras.material_occlusionTexture``;
- a mesh placed by several nodes is copied for each node after the first,
  since each placement has its own lightmap.

Other formats (OBJ, PLY, scenes built in memory) are written as one node per
instance, in the glTF frame (y up, metres), with one plain material.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path

import numpy as np

from .atomic import write_bytes_atomic
from .gltf_document import ELEMENT_ARRAY_BUFFER, GltfDocument
from .material_occlusion import lightmapped_by_baker, own_occlusion
from .errors import SceneError
from .scene import Scene, SourcePlacement
from .unwrap import Atlas

_LINEAR = 9729
_CLAMP_TO_EDGE = 33071

#: extensions whose objects name no accessor or buffer view, so unused ones can be dropped
_NO_DATA_REFERENCES = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "KHR_lights_punctual",
                       "KHR_xmp_json_ld", "KHR_animation_pointer")

_TEXCOORD = re.compile(r"TEXCOORD_(\d+)")

#: the properties glTF 2.0 defines for a material
_MATERIAL_PROPERTIES = {"name", "extensions", "extras", "pbrMetallicRoughness", "normalTexture",
                        "occlusionTexture", "emissiveTexture", "emissiveFactor", "alphaMode",
                        "alphaCutoff", "doubleSided"}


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
        PNG of each atlas page (the occlusion the glTF carries, linear grey).
    page_exr_names : list of str
        File name of each page's EXR, relative to the glb.
    """
    try:
        document = lightmapped_document(scene, atlas, page_pngs, page_exr_names)
    except (TypeError, AttributeError, KeyError, IndexError, ValueError) as exc:
        # the reader checks what the bake reads; the rest of a hostile document
        # (morph targets, variants, extensions of other types) shows here
        raise SceneError(f"{scene.name}: the glTF has a property of the wrong type that "
                         f"the output must carry over ({type(exc).__name__}: {exc}); the "
                         "file is corrupt: re-export it") from None
    write_bytes_atomic(path, document.glb_bytes())


def lightmapped_document(scene: Scene, atlas: Atlas, page_pngs: list[bytes],
                         page_exr_names: list[str]) -> GltfDocument:
    """The scene's glTF document with the lightmap added (see the module notes)."""
    from . import __version__

    if scene.document is not None:
        doc = GltfDocument(json=copy.deepcopy(scene.document.json),
                           blob=bytearray(scene.document.blob), notes=[])
        placements = [inst.source for inst in scene.instances]
    else:
        doc, placements = _built_document(scene)
    asset = doc.json.setdefault("asset", {"version": "2.0"})
    asset["generator"] = f"baker {__version__}"

    sampler = doc.add("samplers", {"magFilter": _LINEAR, "minFilter": _LINEAR,
                                   "wrapS": _CLAMP_TO_EDGE, "wrapT": _CLAMP_TO_EDGE})
    textures = []
    for page, png in enumerate(page_pngs):
        image = doc.add("images", {"bufferView": doc.add_view(png), "mimeType": "image/png",
                                   "name": f"lightmap.{page}"})
        textures.append(doc.add("textures", {"source": image, "sampler": sampler,
                                             "name": f"lightmap.{page}"}))
    # a kept layout is the file's own TEXCOORD_1: nothing moves to make room for it
    shift = not atlas.from_file
    materials = _MaterialVariants(doc, placements, textures, page_exr_names, shift)
    meshes = copy.deepcopy(doc.entries("meshes"))  # as read: copies start from these
    placed = set()
    for inst, uv, place in zip(scene.instances, atlas.meshes, placements):
        mesh = place.mesh
        if mesh in placed:
            mesh = doc.add("meshes", copy.deepcopy(meshes[place.mesh]))
            doc.json["nodes"][place.node]["mesh"] = mesh
        placed.add(place.mesh)
        doc.json["meshes"][mesh]["primitives"] = _lightmapped_primitives(
            doc, meshes[place.mesh]["primitives"], place, uv, materials, shift)
    old_lightmaps = {m["occlusionTexture"].get("index") for m in materials.original
                     if lightmapped_by_baker(m) and isinstance(m.get("occlusionTexture"), dict)}
    compact = GltfDocument(json=copy.deepcopy(doc.json), blob=doc.blob, notes=[])
    try:
        _drop_unused_data(compact, old_lightmaps)
    except (TypeError, AttributeError, KeyError, IndexError):
        return doc  # a malformed part of the file: everything is kept as it is
    return compact


class _MaterialVariants:
    """The material of each (input material, atlas page): a copy of the input's with
    the page's lightmap as its occlusion texture.  A material's first page reuses its
    index, unless a primitive that is not baked also uses it."""

    def __init__(self, doc: GltfDocument, placements: list[SourcePlacement],
                 textures: list[int], exr_names: list[str], shift: bool):
        self.doc, self.textures, self.exr_names, self.shift = doc, textures, exr_names, shift
        self.original = copy.deepcopy(doc.entries("materials"))
        baked = {(p.mesh, k) for p in placements for k in p.primitives}
        self.claimed = {prim.get("material")
                        for m, mesh in enumerate(doc.entries("meshes"))
                        for k, prim in enumerate(mesh.get("primitives", []))
                        if (m, k) not in baked}
        self.index: dict[tuple, int] = {}

    def __call__(self, material, page: int) -> int:
        key = (material, int(page))
        if key not in self.index:
            usable = type(material) is int and 0 <= material < len(self.original) \
                and isinstance(self.original[material], dict)
            # a primitive without a material gets a plain one (glTF's default is fully
            # metallic, which engines draw black without an environment map)
            entry = copy.deepcopy(self.original[material]) if usable else {
                "name": f"lightmap.{page}", "pbrMetallicRoughness": {
                    "metallicFactor": 0.0, "roughnessFactor": 1.0}}
            if self.shift and not lightmapped_by_baker(entry):
                _shift_texcoords(entry)
            own = own_occlusion(entry)
            extras = entry.setdefault("extras", {})
            if isinstance(extras, dict):
                # properties glTF does not define (an exporter's own) are kept in extras,
                # where glTF puts application data, rather than where validators object
                for key in [k for k in entry if k not in _MATERIAL_PROPERTIES]:
                    extras[key] = entry.pop(key)
                extras.pop("material_occlusionTexture", None)
                if own is not None:
                    extras["material_occlusionTexture"] = own
                extras["lightmap_exr"] = self.exr_names[page]
                extras["lightmap_page"] = int(page)
            entry["occlusionTexture"] = {"index": self.textures[page], "texCoord": 1}
            if usable and material not in self.claimed:
                self.doc.json["materials"][material] = entry
                self.claimed.add(material)
                self.index[key] = material
            else:
                self.index[key] = self.doc.add("materials", entry)
        return self.index[key]


def _lightmapped_primitives(doc: GltfDocument, primitives: list[dict], place: SourcePlacement,
                            uv, materials: _MaterialVariants, shift: bool) -> list[dict]:
    """A mesh's primitives with the baked ones in the lightmap's vertex layout, one
    per atlas page; the others as they were.  ``shift``: the input's TEXCOORD_n
    (n >= 1) move up one (else its TEXCOORD_1 is the lightmap's, replaced: a kept
    layout, or a GLB baker wrote)."""
    materials_in = materials.original  # as read: variants are written over them
    accessors = doc.entries("accessors")
    # the atlas's faces follow the instance's, wound as the world sees them
    faces = uv.faces[:, ::-1] if place.mirrored else uv.faces
    face_page = uv.page[uv.faces[:, 0]]
    baked = {k: j for j, k in enumerate(place.primitives)}
    out = []
    for k, prim in enumerate(primitives):
        if k not in baked:
            out.append(copy.deepcopy(prim))
            continue
        j = baked[k]
        material = prim.get("material")
        # a GLB baker wrote, baked again: its TEXCOORD_1 is the old lightmap, replaced
        again = type(material) is int and 0 <= material < len(materials_in) \
            and lightmapped_by_baker(materials_in[material])
        rename = _shifted if shift and not again \
            else (lambda name: None if name == "TEXCOORD_1" else name)
        own_faces = faces[place.face_start[j]:place.face_start[j + 1]]
        own_pages = face_page[place.face_start[j]:place.face_start[j + 1]]
        used = np.unique(own_faces)
        renumber = np.full(len(uv.uv), -1, np.int64)
        renumber[used] = np.arange(len(used))
        source = uv.source_vertex[used] - place.vertex_start[j]

        def carried(attributes: dict) -> dict:
            return {rename(name): doc.add_accessor(doc.accessor(a)[source],
                                                   like=accessors[a],
                                                   bounds=name == "POSITION")
                    for name, a in attributes.items() if rename(name) is not None}

        attributes = carried(prim["attributes"])
        attributes["TEXCOORD_1"] = doc.add_accessor(uv.uv[used].astype(np.float32))
        # glTF numbers a mesh's UV sets from 0 without gaps: a mesh without UVs of its
        # own gets the lightmap's as both (the same accessor)
        attributes.setdefault("TEXCOORD_0", attributes["TEXCOORD_1"])
        targets = [carried(t) for t in prim.get("targets", [])]
        for page in np.unique(own_pages):
            entry = copy.deepcopy(prim)
            entry.pop("mode", None)  # strips and fans are written as triangle lists
            entry["attributes"] = dict(attributes)
            if targets:
                entry["targets"] = [dict(t) for t in targets]
            entry["indices"] = doc.add_accessor(
                renumber[own_faces[own_pages == page]].astype(np.uint32).ravel(),
                target=ELEMENT_ARRAY_BUFFER)
            entry["material"] = materials(prim.get("material"), page)
            variants = entry.get("extensions", {}).get("KHR_materials_variants")
            for mapping in (variants or {}).get("mappings", []):
                mapping["material"] = materials(mapping.get("material"), page)
            out.append(entry)
    return out


def _shifted(attribute: str) -> str:
    """The output name of a vertex attribute: TEXCOORD_1 is the lightmap's, so an
    input's TEXCOORD_n (n >= 1) moves to TEXCOORD_n+1."""
    match = _TEXCOORD.fullmatch(attribute)
    if match and int(match.group(1)) >= 1:
        return f"TEXCOORD_{int(match.group(1)) + 1}"
    return attribute


def _shift_texcoords(value) -> None:
    """Move every texture reference of a material on texCoord n >= 1 to n + 1, as
    :func:`_shifted` moves the attributes (KHR_texture_transform's override too)."""
    if isinstance(value, dict):
        if "index" in value or "texCoord" in value:
            if type(value.get("texCoord")) is int and value["texCoord"] >= 1:
                value["texCoord"] += 1
        for key, item in value.items():
            if key != "extras":
                _shift_texcoords(item)
    elif isinstance(value, list):
        for item in value:
            _shift_texcoords(item)


def _built_document(scene: Scene) -> tuple[GltfDocument, list[SourcePlacement]]:
    """A glTF document of a scene read from OBJ or PLY or built in memory: one node per
    instance placed in the glTF frame, one mesh each, one plain material."""
    doc = GltfDocument(json={"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": []}],
                             "nodes": [], "meshes": [], "materials": [{
                                 "name": "plain", "pbrMetallicRoughness": {
                                     "metallicFactor": 0.0, "roughnessFactor": 1.0}}]},
                       blob=bytearray(), notes=[])
    placements = []
    for i, inst in enumerate(scene.instances):
        matrix = scene.output_frame @ inst.to_world
        mirrored = bool(np.linalg.det(matrix[:3, :3]) < 0)
        attributes = {"POSITION": doc.add_accessor(inst.vertices.astype(np.float32),
                                                   bounds=True)}
        if inst.normals is not None:
            length = np.linalg.norm(inst.normals, axis=1, keepdims=True)
            normals = np.where(length > 0, inst.normals / np.maximum(length, 1e-30),
                               [0.0, 0.0, 1.0])
            attributes["NORMAL"] = doc.add_accessor(normals.astype(np.float32))
        if inst.uv0 is not None:
            attributes["TEXCOORD_0"] = doc.add_accessor(inst.uv0.astype(np.float32))
        # the instance's faces are wound as the world sees them; the file's, under a
        # mirroring matrix, the other way
        faces = inst.faces[:, ::-1] if mirrored else inst.faces
        doc.json["meshes"].append({"name": inst.mesh_name, "primitives": [{
            "attributes": attributes, "material": 0,
            "indices": doc.add_accessor(faces.astype(np.uint32).ravel(),
                                        target=ELEMENT_ARRAY_BUFFER)}]})
        node = {"name": inst.name, "mesh": i}
        if not np.array_equal(matrix, np.eye(4)):
            node["matrix"] = matrix.T.ravel().tolist()  # glTF matrices are column-major
        doc.json["nodes"].append(node)
        doc.json["scenes"][0]["nodes"].append(i)
        placements.append(SourcePlacement(
            node=i, mesh=i, primitives=(0,), vertex_start=np.array([0, len(inst.vertices)]),
            face_start=np.array([0, len(inst.faces)]), mirrored=mirrored))
    return doc, placements


def _drop_unused_data(doc: GltfDocument, old_lightmaps: set) -> None:
    """Remove the accessors and buffer views nothing names any more (the baked
    primitives' old attributes), and the textures ``old_lightmaps`` (the lightmaps of
    a GLB baker wrote, baked again) once unnamed, and compact the blob.  Skipped when
    the document uses an extension that may name them itself."""
    if any(not (isinstance(e, str) and e.startswith(_NO_DATA_REFERENCES))
           for e in doc.entries("extensionsUsed")):
        return
    accessor_refs = []  # (container, key) pairs holding an accessor index
    for mesh in doc.entries("meshes"):
        for prim in mesh.get("primitives", []):
            attrs = [prim["attributes"], *prim.get("targets", [])]
            accessor_refs += [(a, name) for a in attrs for name in a]
            if "indices" in prim:
                accessor_refs.append((prim, "indices"))
    for skin in doc.entries("skins"):
        if "inverseBindMatrices" in skin:
            accessor_refs.append((skin, "inverseBindMatrices"))
    for animation in doc.entries("animations"):
        for sampler in animation.get("samplers", []):
            accessor_refs += [(sampler, "input"), (sampler, "output")]
    _renumber(doc, "accessors", accessor_refs)
    # a GLB baker wrote, baked again: its old lightmaps' textures, images and sampler go
    # once no material names them (the input's own unused textures stay)
    old = {t for t in old_lightmaps if type(t) is int and 0 <= t < len(doc.entries("textures"))}
    old_textures = [doc.json["textures"][t] for t in old]
    texture_refs = [(info, "index") for material in doc.entries("materials")
                    for info in _texture_infos(material)]
    _renumber(doc, "textures", texture_refs, old)
    image_refs = [(holder, "source") for texture in doc.entries("textures")
                  for holder in [texture, *(texture.get("extensions") or {}).values()]
                  if isinstance(holder, dict) and type(holder.get("source")) is int]
    _renumber(doc, "images", image_refs, {t.get("source") for t in old_textures})
    sampler_refs = [(t, "sampler") for t in doc.entries("textures")
                    if type(t.get("sampler")) is int]
    _renumber(doc, "samplers", sampler_refs, {t.get("sampler") for t in old_textures})

    view_refs = []
    for acc in doc.json["accessors"]:
        if "bufferView" in acc:
            view_refs.append((acc, "bufferView"))
        for part in ("indices", "values"):
            if part in acc.get("sparse", {}):
                view_refs.append((acc["sparse"][part], "bufferView"))
    view_refs += [(image, "bufferView") for image in doc.entries("images")
                  if "bufferView" in image]
    views = doc.entries("bufferViews")
    kept = _renumber(doc, "bufferViews", view_refs)
    blob = bytearray()
    for old in kept:
        view = views[old]
        start = view.get("byteOffset", 0)
        # keep each view's offset modulo 4, which its accessors' alignment relies on
        blob.extend(b"\0" * ((start - len(blob)) % 4))
        payload = doc.blob[start:start + view["byteLength"]]
        view["byteOffset"] = len(blob)
        blob.extend(payload)
    doc.blob = blob


def _renumber(doc: GltfDocument, key: str, refs: list, droppable=None) -> list[int]:
    """Keep the entries of array ``key`` that ``refs`` ((holder, field) pairs) name, and
    those not ``droppable`` (default: all are), renumbering the references; returns
    the old indices kept, in order."""
    entries = doc.entries(key)
    named = {holder[field] for holder, field in refs
             if type(holder[field]) is int and 0 <= holder[field] < len(entries)}
    kept = [i for i in range(len(entries))
            if i in named or (droppable is not None and i not in droppable)]
    new_index = {old: new for new, old in enumerate(kept)}
    for holder, field in refs:
        holder[field] = new_index.get(holder[field], holder[field])
    if key in doc.json:
        doc.json[key] = [entries[i] for i in kept]
    return kept


def _texture_infos(value):
    """The texture references of a material: every object with an ``index`` under a key
    ending in ``Texture`` (core, extensions, and baker's extras alike)."""
    if isinstance(value, dict):
        for key, item in value.items():
            if key.endswith("Texture") and isinstance(item, dict) \
                    and type(item.get("index")) is int:
                yield item
            yield from _texture_infos(item)
    elif isinstance(value, list):
        for item in value:
            yield from _texture_infos(item)
