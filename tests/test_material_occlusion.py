"""A material's own occlusion texture is multiplied into the GLB's lightmap PNG."""

from __future__ import annotations

import numpy as np
import pytest
from gltf_files import GltfBuilder

from baker.config import config_from_dict
from baker.images import decode_image, encode_png
from baker.pipeline import bake_file

# a y-up file: the unit square facing up, its TEXCOORD_0 u running with x
_QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1]], np.float32)
_UV = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)


def _scene(tmp_path, occlusion: dict, texture: np.ndarray, sampler: dict | None = None):
    builder = GltfBuilder()
    png = encode_png(texture)
    builder.document["images"] = [{"bufferView": builder.view(np.frombuffer(png, np.uint8)),
                                   "mimeType": "image/png"}]
    builder.document["textures"] = [{"source": 0, **({"sampler": 0} if sampler else {})}]
    if sampler:
        builder.document["samplers"] = [sampler]
    builder.document["materials"] = [{"name": "stone",
                                      "occlusionTexture": {"index": 0, **occlusion}}]
    builder.mesh("quad", _QUAD, [[0, 1, 2], [0, 2, 3]], material=0)
    builder.document["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = \
        builder.accessor(_UV)
    path = builder.write(tmp_path / "quad.glb")
    return bake_file(path, config_from_dict({"horizon": {"directions": 4},
                                             "atlas": {"texels_per_unit": 16}}),
                     out_dir=tmp_path / "out")


_HALVES = np.repeat([[0.0] * 4 + [1.0] * 4], 8, axis=0)  # 8 x 8: left half black


@pytest.mark.parametrize("occlusion,dark_side", [
    ({"strength": 0.5}, "left"),
    # KHR_texture_transform's offset of half the texture swaps the halves (REPEAT)
    ({"strength": 0.5, "extensions": {"KHR_texture_transform": {"offset": [0.5, 0]}}},
     "right"),
])
def test_the_png_is_sky_visibility_times_the_material_occlusion(tmp_path, occlusion,
                                                                 dark_side):
    result = _scene(tmp_path, occlusion, _HALVES)
    x = result.texels.position[:, 0] + result.centre[0]  # world x = the file's x = u
    material = result.channels["material_occlusion"]
    # (within half a texture pixel of u = 0 or 1, REPEAT blends in the other edge)
    left, right = (x > 0.07) & (x < 0.4), (x > 0.6) & (x < 0.93)
    dark, light = (left, right) if dark_side == "left" else (right, left)
    # 1 + strength * (texture - 1): 0.5 on the black half, 1 on the white
    np.testing.assert_allclose(material[dark], 0.5, atol=1e-6)
    np.testing.assert_allclose(material[light], 1.0, atol=1e-6)
    assert result.visibility.min() > 0.999  # open sky: the EXR is the sky's alone
    glb_png = _lightmap_png(tmp_path / "out" / "quad.glb")
    covered = result.texels
    grey = glb_png[covered.y, covered.x, 0]
    np.testing.assert_allclose(grey[dark], 0.5, atol=1 / 255)
    np.testing.assert_allclose(grey[light], 1.0, atol=1 / 255)
    assert "material_occlusion" in result.report and result.report["notes"] == []


def test_clamped_sampler_and_a_texture_on_another_uv_set(tmp_path):
    """texCoord 1 of the input is its TEXCOORD_1 (the same UVs here); CLAMP_TO_EDGE keeps
    u = 1 on the white column instead of wrapping onto the black."""
    ramp = np.tile(np.linspace(0, 1, 8), (8, 1))
    result = _scene(tmp_path, {"texCoord": 0}, ramp, sampler={"wrapS": 33071, "wrapT": 33071})
    x = result.texels.position[:, 0] + result.centre[0]
    material = result.channels["material_occlusion"]
    # the ramp rises with u: the material occlusion does too, from about 0 to about 1
    order = np.argsort(x)
    assert np.all(np.diff(material[order]) >= -1e-9)
    assert material[x > 0.97].min() > 0.99 and material[x < 0.03].max() < 0.01


def _lightmap_png(glb) -> np.ndarray:
    import json
    import struct

    data = glb.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    document = json.loads(data[20:20 + length])
    blob = data[20 + length + 8:]
    image = next(i for i in document["images"] if i.get("name") == "lightmap.0")
    view = document["bufferViews"][image["bufferView"]]
    start = view.get("byteOffset", 0)
    return decode_image(blob[start:start + view["byteLength"]], "image/png")
