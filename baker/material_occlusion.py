"""The scene's own occlusion textures, sampled at the lightmap's texels.

glTF gives a material one occlusion texture.  The output puts the lightmap in
that slot (on ``TEXCOORD_1``), so a material that had an occlusion texture of
its own (baked cavities, on its own UV set) would lose it.  Instead the
lightmap PNG carries the product: at each texel, the sky visibility times the
material's occlusion, ``1 + strength * (texture - 1)``, read from the
texture's red channel at the texel's point of the material's UV set (with
its sampler's wrapping and ``KHR_texture_transform``), bilinearly.  The EXR
keeps the sky visibility alone.  The product is at the lightmap's
resolution, so detail of the material's texture finer than a lightmap
texel is averaged away.
"""

from __future__ import annotations

import numpy as np

from .errors import SceneError
from .images import sample_bilinear
from .scene import Scene


def occlusion_texture(scene: Scene, instance: int, primitive: int) -> dict | None:
    """The ``occlusionTexture`` of the material of a baked primitive (the j-th of the
    instance), or None."""
    doc, place = scene.document, scene.instances[instance].source
    if doc is None or place is None:
        return None
    prim = doc.json["meshes"][place.mesh]["primitives"][place.primitives[primitive]]
    materials = doc.entries("materials")
    m = prim.get("material")
    if not (type(m) is int and 0 <= m < len(materials)) or not isinstance(materials[m], dict):
        return None
    info = own_occlusion(materials[m])
    return info if isinstance(info, dict) and type(info.get("index")) is int else None


def own_occlusion(material: dict):
    """A material's own occlusion texture info: its ``occlusionTexture``, or, in a GLB
    baker wrote (``extras.lightmap_exr``), the one baker moved to
    ``extras.material_occlusionTexture`` (its ``occlusionTexture`` is the lightmap,
    which a new bake replaces)."""
    if lightmapped_by_baker(material):
        return material["extras"].get("material_occlusionTexture")
    return material.get("occlusionTexture")


def lightmapped_by_baker(material) -> bool:
    """Whether a material is one baker gave a lightmap (a GLB baker wrote, baked again)."""
    return isinstance(material, dict) and isinstance(material.get("extras"), dict) \
        and "lightmap_exr" in material["extras"]


def has_occlusion_textures(scene: Scene) -> bool:
    """Whether any baked primitive's material has an occlusion texture."""
    return any(occlusion_texture(scene, i, j) is not None
               for i, inst in enumerate(scene.instances) if inst.source is not None
               for j in range(len(inst.source.primitives)))


def material_occlusion(scene: Scene, texel_instance: np.ndarray, texel_face: np.ndarray,
                       barycentric: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Each texel's material occlusion, and notes on textures that could not be read.

    Parameters
    ----------
    scene : Scene
    texel_instance : (N,) int
        Instance of each texel.
    texel_face : (N,) int
        Face of each texel within its instance's faces.
    barycentric : (N, 3) float64
        The texel's point in its face, as weights of the face's corners.

    Returns
    -------
    (N,) float64 in [0, 1] (1 where a material has no occlusion texture), and
    a list of one-line notes.
    """
    doc = scene.document
    values = np.ones(len(texel_instance))
    images, notes = {}, []
    for i, inst in enumerate(scene.instances):
        mine = np.flatnonzero(texel_instance == i)
        if len(mine) == 0 or inst.source is None:
            continue
        place = inst.source
        for j, k in enumerate(place.primitives):
            info = occlusion_texture(scene, i, j)
            if info is None:
                continue
            transform = (info.get("extensions") or {}).get("KHR_texture_transform") or {}
            texcoord = transform.get("texCoord", info.get("texCoord", 0))
            prim = doc.json["meshes"][place.mesh]["primitives"][k]
            accessor = prim["attributes"].get(f"TEXCOORD_{texcoord}")
            image = _texture_image(doc, info["index"], images, notes)
            if accessor is None or image is None:
                continue
            at = mine[(texel_face[mine] >= place.face_start[j])
                      & (texel_face[mine] < place.face_start[j + 1])]
            corners = inst.faces[texel_face[at]] - place.vertex_start[j]
            uv = np.einsum("nk,nkc->nc", barycentric[at], doc.floats(accessor)[corners])
            uv = _transformed(uv, transform)
            red = sample_bilinear(image[0], uv, *image[1])
            strength = float(info.get("strength", 1.0))
            values[at] = np.clip(1.0 + strength * (red - 1.0), 0.0, 1.0)
    return values, notes


def _texture_image(doc, texture: int, cache: dict, notes: list):
    """((H, W) red channel, (wrapS, wrapT)) of a texture, or None (noted) when its image
    cannot be had."""
    if texture not in cache:
        try:
            pixels, wrap = doc.texture(texture)
            cache[texture] = (pixels[..., 0].astype(np.float64), wrap)
        except (OSError, SceneError) as exc:
            notes.append(f"occlusion texture {texture}: {exc}; its material's occlusion is "
                         "left out of the lightmap PNG")
            cache[texture] = None
    return cache[texture]


def _transformed(uv: np.ndarray, transform: dict) -> np.ndarray:
    """UVs through KHR_texture_transform: translation * rotation * scale, the matrices of
    its specification's GLSL (column-major)."""
    if not transform:
        return uv
    sx, sy = transform.get("scale", [1.0, 1.0])
    angle = transform.get("rotation", 0.0)
    ox, oy = transform.get("offset", [0.0, 0.0])
    c, s = np.cos(angle), np.sin(angle)
    u, v = uv[:, 0] * sx, uv[:, 1] * sy
    return np.column_stack([c * u - s * v + ox, s * u + c * v + oy])
