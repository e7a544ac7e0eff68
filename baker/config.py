"""Bake configuration: one dataclass per section, validated once at the edge.

The schema is the same for a YAML file, for ``--set`` overrides and (later)
for each job of a batch file::

    scene:   {up_axis: y, scale: 1.0}
    shading: {method: horizon}
    atlas:   {texels_per_unit: 2.0, max_page_size: 2048, padding: 2, max_memory_mb: 8192}
    horizon: {directions: 32, search: hierarchical, cell_size: null, max_buffer_mb: 512,
              max_gaps: 4, min_gap: null, near_field: null}
    rays:    {samples: 256, max_distance: null, seed: 0}
    sky:     {weighting: cosine, sky_color: [1, 1, 1]}
    output:  {exr_dtype: half}

Every key is unique across sections, so an override may name it bare
(``directions=64``) or dotted (``horizon.directions=64``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from .errors import ConfigError


def _number(lo=None, hi=None, *, integer=False, lo_open=False, optional=False, doc=""):
    """Field metadata for a bounded number (``optional`` admits null = automatic)."""
    return {"kind": "int" if integer else "float", "lo": lo, "hi": hi,
            "lo_open": lo_open, "optional": optional, "doc": doc}


def _choice(*choices, doc=""):
    return {"kind": "choice", "choices": choices, "doc": doc}


def _color(doc=""):
    return {"kind": "color", "doc": doc}


def _flag(doc=""):
    return {"kind": "bool", "doc": doc}


class _Checked:
    """Validates every field against its metadata when a section is built, so the
    library refuses exactly what the YAML file and ``--set`` refuse."""

    def __post_init__(self):
        section = next(name for name, cls in SECTIONS.items() if cls is type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None and f.metadata.get("optional"):
                continue
            checked = _validate_value(f.metadata, value)
            if checked is None or checked is _NULL:
                raise ConfigError(f"{section}.{f.name} = {_short(value)} is invalid; "
                                  f"expected {_describe(f.metadata)}")
            object.__setattr__(self, f.name, checked)


@dataclass(frozen=True)
class SceneOptions(_Checked):
    """How the scene file is interpreted."""

    up_axis: str = field(default="y", metadata=_choice("y", "z", doc="the file's up axis"))
    scale: float = field(default=1.0, metadata=_number(0.0, lo_open=True,
                                                        doc="metres per file unit"))


@dataclass(frozen=True)
class ShadingOptions(_Checked):
    """Which bake computes the sky visibility."""

    method: str = field(default="horizon", metadata=_choice(
        "horizon", "embree", "hybrid", "auto",
        doc="horizon search, Embree rays, the search with rays for covered texels, or the "
            "cheapest of horizon and embree settings that the error estimate says meets "
            "quality.target_rmse on this scene"))


@dataclass(frozen=True)
class RaysOptions(_Checked):
    """The Embree ray bake (method embree, and the texels method hybrid traces)."""

    samples: int = field(default=256, metadata=_number(1, 65536, integer=True,
                                                       doc="rays per texel"))
    max_distance: float | None = field(default=None, metadata=_number(
        0.0, lo_open=True, optional=True, doc="ray length in metres (null: sky visibility)"))
    seed: int = field(default=0, metadata=_number(0, 2**31 - 1, integer=True,
                                                  doc="seed of the stratified directions"))


@dataclass(frozen=True)
class AtlasOptions(_Checked):
    """Lightmap UV layout (xatlas)."""

    unwrap: str = field(default="xatlas", metadata=_choice(
        "xatlas", "keep", doc="unwrap with xatlas, or keep the file's own TEXCOORD_1 "
        "(glTF; every mesh needs one, in [0, 1], without overlaps)"))
    texels_per_unit: float = field(default=2.0, metadata=_number(0.0, lo_open=True,
                                                                  doc="lightmap texels per metre"))
    max_page_size: int = field(default=2048, metadata=_number(16, 16384, integer=True,
                                                               doc="largest atlas page side, texels"))
    padding: int = field(default=2, metadata=_number(2, 64, integer=True,
                                                     doc="texels between charts"))
    max_memory_mb: float = field(default=8192.0, metadata=_number(
        1.0, doc="memory bound of the atlas pages while baking, MiB"))


@dataclass(frozen=True)
class HorizonOptions(_Checked):
    """Height buffer and horizon search."""

    directions: int = field(default=32, metadata=_number(1, 1024, integer=True,
                                                         doc="azimuths per texel"))
    search: str = field(default="hierarchical", metadata=_choice(
        "hierarchical", "brute", doc="pyramid traversal, or every cell (identical results)"))
    cell_size: float | None = field(default=None, metadata=_number(
        0.0, lo_open=True, optional=True, doc="height-buffer cell side in metres (null: one texel)"))
    max_buffer_mb: float = field(default=512.0, metadata=_number(
        1.0, doc="memory bound of the height buffer and its pyramid, MiB"))
    max_gaps: int = field(default=4, metadata=_number(0, 64, integer=True, doc=(
        "open gaps kept per height-buffer column (under crowns, eaves, bridges); "
        "0: solid columns, the seed paper's buffer")))
    min_gap: float | None = field(default=None, metadata=_number(
        0.0, optional=True, doc="gaps thinner than this (metres) are filled; null: half a cell"))
    near_field: float | None = field(default=None, metadata=_number(
        0.0, optional=True, doc=(
            "metres from a texel within which cells are answered exactly from their "
            "triangles, columns beyond; 0: columns everywhere (the seed paper's buffer); "
            "null: 80 cells; less than 4 cells counts as 4")))


@dataclass(frozen=True)
class EstimateOptions(_Checked):
    """The error estimate every horizon and hybrid bake makes against rays, on a
    random sample of its texels (baker.error_estimate)."""

    texels: int = field(default=2000, metadata=_number(0, 10_000_000, integer=True,
                                                       doc="texels traced (0: no estimate)"))
    estimate_samples: int = field(default=512, metadata=_number(
        2, 65536, integer=True, doc="rays per traced texel, in two independent halves"))
    estimate_seed: int = field(default=0, metadata=_number(
        0, 2**31 - 1, integer=True, doc="seed of the texel sample and its rays"))


@dataclass(frozen=True)
class QualityOptions(_Checked):
    """The error budget of ``shading.method: auto`` (baker.auto_method)."""

    target_rmse: float = field(default=0.02, metadata=_number(
        0.0, 1.0, lo_open=True, doc="largest RMSE against rays that auto may choose settings "
        "for, by the upper end of the estimate's 99% interval"))


@dataclass(frozen=True)
class SkyOptions(_Checked):
    """The sky being integrated over the horizon profile."""

    weighting: str = field(default="cosine", metadata=_choice(
        "cosine", "solid_angle",
        doc="irradiance of a uniform sky (open ground = 1), or the sky view factor"))
    sky_color: tuple[float, float, float] = field(default=(1.0, 1.0, 1.0), metadata=_color(
        "linear RGB radiance of the uniform sky"))


@dataclass(frozen=True)
class OutputOptions(_Checked):
    """Output file formats."""

    exr_dtype: str = field(default="half", metadata=_choice(
        "half", "float", doc="EXR pixel type"))
    stitch_seams: bool = field(default=True, metadata=_flag(
        doc="make the two sides of each chart seam on a smooth surface agree in the pages "
            "(least squares); the per-texel results and the report's statistics stay as "
            "baked"))
    preview: bool = field(default=False, metadata=_flag(
        doc="also write `<stem>.preview.png` (the scene lit by its lightmap, from a "
            "three-quarter view) and `<stem>.atlas.png` (the pages with chart outlines and "
            "a colour bar)"))


@dataclass(frozen=True)
class BakeConfig:
    """Every setting of one bake."""

    scene: SceneOptions = field(default_factory=SceneOptions)
    shading: ShadingOptions = field(default_factory=ShadingOptions)
    atlas: AtlasOptions = field(default_factory=AtlasOptions)
    horizon: HorizonOptions = field(default_factory=HorizonOptions)
    rays: RaysOptions = field(default_factory=RaysOptions)
    sky: SkyOptions = field(default_factory=SkyOptions)
    output: OutputOptions = field(default_factory=OutputOptions)
    estimate: EstimateOptions = field(default_factory=EstimateOptions)
    quality: QualityOptions = field(default_factory=QualityOptions)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (JSON/YAML ready)."""
        return {name: {k: (list(v) if isinstance(v, tuple) else v)
                       for k, v in dataclasses.asdict(getattr(self, name)).items()}
                for name in SECTIONS}


SECTIONS: dict[str, type] = {
    "scene": SceneOptions,
    "shading": ShadingOptions,
    "atlas": AtlasOptions,
    "horizon": HorizonOptions,
    "rays": RaysOptions,
    "sky": SkyOptions,
    "output": OutputOptions,
    "estimate": EstimateOptions,
    "quality": QualityOptions,
}

#: bare key -> section, for ``--set key=value``
KEY_SECTION = {f.name: s for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)}


def did_you_mean(word: str, options, shown: Mapping[str, str] | None = None) -> str:
    """`` (did you mean 'x'?)`` for the closest of the names ``options``, shown as
    ``shown`` maps it (default: as it is)."""
    close = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean '{(shown or {}).get(close[0], close[0])}'?)" if close else ""


def _describe(meta: dict) -> str:
    kind = meta["kind"]
    if kind == "bool":
        return "true or false"
    if kind == "choice":
        return "one of " + ", ".join(meta["choices"])
    if kind == "color":
        return "three finite non-negative numbers [r, g, b]"
    lo, hi = meta["lo"], meta["hi"]
    what = "an integer" if kind == "int" else "a finite number"
    if lo is not None:
        what += f" {'>' if meta['lo_open'] else '>='} {lo}"
    if hi is not None:
        what += f" and <= {hi}"
    if meta.get("optional"):
        what += " or null"
    return what


def _validate_value(meta: dict, value: Any):
    """Return the value converted to its field type, or None if it is invalid."""
    kind = meta["kind"]
    if kind == "bool":
        return value if isinstance(value, bool) else None
    if kind == "choice":
        return value if isinstance(value, str) and value in meta["choices"] else None
    if kind == "color":
        if (isinstance(value, (list, tuple)) and len(value) == 3
                and all(isinstance(c, (int, float)) and not isinstance(c, bool)
                        and _finite(c) and c >= 0 for c in value)):
            return tuple(float(c) for c in value)
        return None
    if value is None:
        return None if not meta.get("optional") else _NULL
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if not _finite(value):  # NaN, inf, or an integer too large for a float
        return None
    if kind == "int":
        if isinstance(value, float) and not value.is_integer():
            return None
        value = int(value)
    else:
        value = float(value)
    lo, hi = meta["lo"], meta["hi"]
    if lo is not None and (value <= lo if meta["lo_open"] else value < lo):
        return None
    if hi is not None and value > hi:
        return None
    return value


_NULL = object()


def _finite(value) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _short(value: Any) -> str:
    """A value as YAML spells it (true, null) or its repr, cut to one short line (a
    value may be huge)."""
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    try:
        text = repr(value)
    except ValueError:  # an integer of thousands of digits
        return "an integer of over 4000 digits"
    return text if len(text) <= 60 else text[:57] + "..."


def settings_problems(data: Any) -> list[tuple[tuple, str, str]]:
    """Every problem of a nested mapping of sections (as read from YAML), not only the
    first: ``(path, message, at)`` with ``path`` the keys leading to it (``()``,
    ``(section,)`` or ``(section, key)``) and ``at`` 'key' or 'value', which part of
    the YAML is wrong (a batch file points at its line)."""
    if data is None:
        return []
    if not isinstance(data, Mapping):
        return [((), "the top level must be a mapping of sections "
                     f"({', '.join(SECTIONS)})", "value")]
    problems = []
    for name, body in data.items():
        if name not in SECTIONS:
            # a misspelt key at the top level is suggested with its section
            dotted = {k: f"{section}.{k}" for k, section in KEY_SECTION.items()}
            hint = (f" ('{name}' belongs in section '{KEY_SECTION[name]}')"
                    if name in KEY_SECTION else
                    did_you_mean(str(name), [*dotted, *SECTIONS], dotted))
            problems.append(((name,), f"unknown section '{name}'{hint}; "
                                      f"sections are {', '.join(SECTIONS)}", "key"))
            continue
        if body is None:
            continue
        if not isinstance(body, Mapping):
            problems.append(((name,), f"section '{name}' must be a mapping of keys", "value"))
            continue
        fields = {f.name: f for f in dataclasses.fields(SECTIONS[name])}
        for key, value in body.items():
            if key not in fields:
                problems.append(((name, key), f"unknown key '{name}.{key}'"
                                 f"{did_you_mean(str(key), fields)}; keys of '{name}' are "
                                 f"{', '.join(fields)}", "key"))
            elif _validate_value(fields[key].metadata, value) is None:
                problems.append(((name, key), f"{name}.{key} = {_short(value)} is invalid; "
                                 f"expected {_describe(fields[key].metadata)}", "value"))
    return problems


def override_problems(overrides: Any) -> list[tuple[tuple, str, str]]:
    """Every problem of ``{'key' or 'section.key': value}`` overrides, as
    :func:`settings_problems` gives them (``path`` is ``(key,)``)."""
    if not isinstance(overrides, Mapping):
        return [((), "expected a mapping of settings to values, e.g. {directions: 64}",
                 "value")]
    problems = []
    for dotted, value in overrides.items():
        section, _, key = str(dotted).rpartition(".")
        if not section:
            if key not in KEY_SECTION:
                problems.append(((dotted,), f"unknown key '{key}'{did_you_mean(key, KEY_SECTION)}",
                                 "key"))
                continue
            section = KEY_SECTION[key]
        for path, message, at in settings_problems({section: {key: value}}):
            problems.append(((dotted,), message, at))
    return problems


def config_from_dict(data: Mapping[str, Any] | None, source: str = "config") -> BakeConfig:
    """Validate a nested mapping (as read from YAML) into a :class:`BakeConfig`.

    Raises :class:`ConfigError` naming ``source``, the key and what it accepts
    (the first of :func:`settings_problems`).
    """
    problems = settings_problems(data)
    if problems:
        raise ConfigError(f"{source}: {problems[0][1]}")
    sections = {}
    for name, body in (data or {}).items():
        fields = {f.name: f for f in dataclasses.fields(SECTIONS[name])}
        values = {}
        for key, value in (body or {}).items():
            checked = _validate_value(fields[key].metadata, value)
            values[key] = None if checked is _NULL else checked
        sections[name] = SECTIONS[name](**values)
    return BakeConfig(**sections)


def differing_section(a: BakeConfig, b: BakeConfig, sections) -> str | None:
    """The first of ``sections`` (names) whose settings differ between two configs, or
    None."""
    return next((s for s in sections if getattr(a, s) != getattr(b, s)), None)


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any],
                    source: str = "--set") -> dict[str, Any]:
    """Merge ``{'key' or 'section.key': value}`` into a nested mapping (copied)."""
    merged = {k: dict(v or {}) for k, v in (data or {}).items()}
    for dotted, value in overrides.items():
        section, _, key = dotted.rpartition(".")
        if not section:
            if key not in KEY_SECTION:
                raise ConfigError(f"{source}: unknown key '{key}'{did_you_mean(key, KEY_SECTION)}")
            section = KEY_SECTION[key]
        merged.setdefault(section, {})[key] = value
    return merged


def config_from_overrides(settings: Mapping[str, Any], source: str = "settings") -> BakeConfig:
    """A validated config from ``{'key' or 'section.key': value}`` over the defaults."""
    return config_from_dict(apply_overrides({}, settings, source), source)
