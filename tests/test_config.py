"""Configuration: one schema for YAML and --set, refused with clear messages."""

from __future__ import annotations

import pytest

from baker.config import BakeConfig, apply_overrides, config_from_dict
from baker.errors import ConfigError


def test_defaults_are_the_documented_ones():
    cfg = BakeConfig()
    assert cfg.atlas.texels_per_unit == 2.0 and cfg.atlas.max_page_size == 2048
    assert cfg.atlas.padding == 2 and cfg.horizon.directions == 32
    assert cfg.horizon.search == "hierarchical" and cfg.sky.weighting == "cosine"
    assert cfg.output.exr_dtype == "half" and cfg.scene.up_axis == "y"
    assert config_from_dict(None) == cfg and config_from_dict({}) == cfg


def test_sections_and_bare_or_dotted_overrides():
    data = apply_overrides({"atlas": {"padding": 4}},
                           {"directions": 64, "sky.sky_color": [1, 0.5, 0.25], "cell_size": None})
    cfg = config_from_dict(data)
    assert cfg.atlas.padding == 4 and cfg.horizon.directions == 64
    assert cfg.sky.sky_color == (1.0, 0.5, 0.25) and cfg.horizon.cell_size is None
    assert config_from_dict(cfg.to_dict()) == cfg  # round trip


@pytest.mark.parametrize("data,message", [
    ({"atlas": {"texel_per_unit": 2}}, "unknown key 'atlas.texel_per_unit' (did you mean 'texels_per_unit'?)"),
    ({"horizn": {}}, "unknown section 'horizn' (did you mean 'horizon'?)"),
    ({"directions": 8}, "'directions' belongs in section 'horizon'"),
    ({"horizon": {"search": "fast"}}, "horizon.search = 'fast' is invalid; expected one of hierarchical, brute"),
    ({"horizon": {"directions": 0}}, "expected an integer >= 1 and <= 1024"),
    ({"horizon": {"directions": 2.5}}, "expected an integer"),
    ({"atlas": {"padding": 1}}, "atlas.padding = 1 is invalid"),
    ({"scene": {"scale": -1}}, "expected a finite number > 0.0"),
    ({"scene": {"scale": "big"}}, "scene.scale = 'big' is invalid"),
    ({"sky": {"sky_color": [1, 1]}}, "three finite non-negative numbers"),
    ({"output": {"exr_dtype": "uint8"}}, "one of half, float"),
    ({"horizon": {"cell_size": True}}, "horizon.cell_size = true is invalid"),
    ([1, 2], "the top level must be a mapping"),
])
def test_bad_values_name_the_key_and_what_is_accepted(data, message):
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, "job.yaml")
    text = str(info.value)
    assert text.startswith("job.yaml: ") and message in text and "\n" not in text


def test_unknown_bare_override_suggests():
    with pytest.raises(ConfigError, match="did you mean 'directions'"):
        apply_overrides({}, {"direction": 8})


def test_shipped_configs_are_valid():
    import yaml
    from conftest import DATA

    configs = DATA.parent.parent / "configs"
    default = yaml.safe_load((configs / "default.yaml").read_text())
    assert config_from_dict(default) == BakeConfig()
    # it names every setting, as it says
    assert {s: set(keys) for s, keys in default.items()} == {
        s: set(keys) for s, keys in BakeConfig().to_dict().items()}
    bake_configs = [p for p in configs.glob("*.yaml") if not p.name.startswith("batch")]
    for path in [*bake_configs, *configs.glob("presets/*.yaml")]:
        config_from_dict(yaml.safe_load(path.read_text()), str(path))
