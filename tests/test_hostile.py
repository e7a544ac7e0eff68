"""Generated hostile input: every scene file and config is read exactly or refused in one line.

Each property feeds what hypothesis makes (a glTF document with one field
replaced, accessors with random layouts, OBJ text from random lines, YAML
from random mappings and bytes) to the same readers the command line uses.
A reader may return a result or raise :class:`baker.errors.BakerError` (which
the command line prints as one line, exit 2); any other exception is a
traceback for a user and fails the test.  Results that come back are checked:
finite vertices and triangle indices inside the vertices.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from gltf_files import GltfBuilder
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from baker.errors import BakerError
from baker.scene import load_scene
from baker_cli.main import load_config

#: every generated case runs in a fresh file; hypothesis's default deadline is too
#: tight for trimesh's first import, and the function-scoped tmp_path is reused on purpose
HOSTILE = settings(max_examples=100, deadline=None,
                   suppress_health_check=[HealthCheck.function_scoped_fixture])

#: JSON values of every kind a hostile file can hold where a glTF field is
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64) | st.floats(allow_nan=True)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=4),
    max_leaves=8)


def _quad_builder() -> GltfBuilder:
    builder = GltfBuilder()
    builder.mesh("quad", [[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1]], ((0, 1, 2), (0, 2, 3)))
    return builder


def _paths(value, prefix=()):
    """Every (path, value) inside a JSON document."""
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _paths(item, (*prefix, index))


def _check_read(path) -> None:
    """Read a scene: a valid result, or a one-line BakerError."""
    try:
        scene = load_scene(path)
    except BakerError as error:
        assert "\n" not in str(error) and str(path) in str(error)
        return
    for inst in scene.instances:
        assert np.isfinite(inst.world_vertices()).all()
        assert inst.faces.min() >= 0 and inst.faces.max() < len(inst.vertices)


@HOSTILE
@given(data=st.data(), binary=st.booleans())
def test_a_gltf_with_any_one_field_replaced(tmp_path, data, binary):
    builder = _quad_builder()
    suffix = ".glb" if binary else ".gltf"
    builder.finish(suffix)
    paths = [p for p in _paths(builder.document) if p]
    where = data.draw(st.sampled_from(paths), label="field")
    value = data.draw(json_values, label="value")
    document = copy.deepcopy(builder.document)
    target = document
    for key in where[:-1]:
        target = target[key]
    target[where[-1]] = value
    builder.document = document
    _check_read(builder.write(tmp_path / f"case{suffix}"))


@HOSTILE
@given(count=st.integers(-1, 2**32), offset=st.integers(-8, 2**31),
       component=st.sampled_from([5120, 5121, 5122, 5123, 5125, 5126, 5130, 0]),
       kind=st.sampled_from(["SCALAR", "VEC2", "VEC3", "VEC4", "MAT4", "BOGUS"]),
       stride=st.one_of(st.none(), st.integers(-4, 300)), which=st.integers(0, 1))
def test_accessors_with_any_layout(tmp_path, count, offset, component, kind, stride, which):
    """Positions (accessor 0) or indices (1) that point anywhere in or past the buffer."""
    builder = _quad_builder()
    builder.finish(".glb")
    accessor = builder.document["accessors"][which]
    accessor.update(count=count, byteOffset=offset, componentType=component, type=kind)
    if stride is not None:
        builder.document["bufferViews"][accessor["bufferView"]]["byteStride"] = stride
    _check_read(builder.write(tmp_path / "case.glb"))


numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.integers(-10, 10).map(str), st.sampled_from(["", "x", "1e999", "-0"]))
obj_lines = st.one_of(
    st.tuples(st.just("v"), numbers, numbers, numbers).map(" ".join),
    st.tuples(st.just("vt"), numbers, numbers).map(" ".join),
    st.tuples(st.just("vn"), numbers, numbers, numbers).map(" ".join),
    st.lists(st.one_of(st.integers(-6, 8).map(str),
                       st.tuples(st.integers(-6, 8), st.integers(-3, 3)).map(
                           lambda t: f"{t[0]}/{t[1]}"),
                       st.just("x")), min_size=0, max_size=5).map(lambda f: " ".join(["f", *f])),
    st.sampled_from(["o thing", "g", "usemtl nothing", "mtllib missing.mtl", "s 1", "#", ""]),
    st.text(max_size=12))


@HOSTILE
@given(lines=st.lists(obj_lines, max_size=12))
def test_obj_text_from_any_lines(tmp_path, lines):
    base = ["v 0 0 0", "v 1 0 0", "v 1 1 0", "f 1 2 3"]
    path = tmp_path / "case.obj"
    path.write_text("\n".join(base + lines) + "\n", errors="surrogatepass")
    _check_read(path)


yaml_keys = st.sampled_from(["horizon", "rays", "atlas", "sky", "scene", "shading", "output",
                             "directions", "cell_size", "near_field", "samples", "method",
                             "texels_per_unit", "sky_color", "up_axis", "scale", "bogus"])
yaml_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True)
    | st.text(max_size=10),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(yaml_keys, inner, max_size=3),
    max_leaves=10)


@HOSTILE
@given(document=st.dictionaries(yaml_keys, yaml_values, max_size=4),
       junk=st.binary(max_size=24), spoil=st.booleans())
def test_yaml_configs_from_any_mapping_or_bytes(tmp_path, document, junk, spoil):
    path = tmp_path / "config.yaml"
    text = json.dumps(document, allow_nan=True).encode()  # JSON is YAML
    path.write_bytes(text + junk if spoil else text)
    try:
        load_config(str(path), [])
    except BakerError as error:
        assert "\n" not in str(error)


@pytest.mark.parametrize("text", ["a: &a [*a]\n", "{" * 20000, "directions: " + "9" * 5000,
                                  "horizon:\n  directions: 8\nhorizon:\n  directions: 9\n"])
def test_yaml_known_hostile_cases(tmp_path, text):
    """An alias cycle, deep nesting, a 5000-digit number and a duplicate section."""
    path = tmp_path / "config.yaml"
    path.write_text(text)
    with pytest.raises(BakerError) as caught:
        load_config(str(path), [])
    assert "\n" not in str(caught.value) and len(str(caught.value)) < 400
