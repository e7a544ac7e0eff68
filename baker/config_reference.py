"""The configuration reference, rendered from the config dataclasses.

``docs/configuration.md`` is this module's output, so the reference cannot
drift from :mod:`baker.config`: every key of :data:`baker.config.SECTIONS`
with its default, its meaning (the field's ``doc`` metadata; the section's
docstring where a field has none) and the values it accepts, worded as the
validation errors word them.  Regenerate it after changing a field::

    python -m baker.config_reference [PATH]

(PATH defaults to ``docs/configuration.md`` beside the package.)
``tests/test_config_reference.py`` fails when the file is stale.
"""

from __future__ import annotations

import dataclasses
import inspect
import sys
from pathlib import Path

from .config import SECTIONS, _describe

#: where ``python -m baker.config_reference`` writes by default
DEFAULT_PATH = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"

_HEADER = """\
# Configuration reference

<!-- Generated from baker/config.py by `python -m baker.config_reference`; do not edit. -->

One schema serves the YAML file (`--config FILE.yaml`), the `--set` overrides
and `baker.config_from_dict`. A YAML file has one mapping per section:

```yaml
horizon:
  directions: 64
```

`--set` takes `section.key=value` or the bare key (`--set directions=64`):
every key is unique across sections. Values are read as YAML (`null`, numbers,
`[1, 0.9, 0.8]`). An unknown key or a value outside what the key accepts stops
the command with one line naming the key and what it accepts.
`configs/default.yaml` lists every key at its default. A meaning in italics is
the description of the key's section: the key has no description of its own.

| key | default | meaning | accepted values |
|---|---|---|---|
"""


def format_default(value) -> str:
    """A default as it is written in YAML: ``null``, ``1.0``, ``[1.0, 1.0, 1.0]``, ``y``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(format_default(v) for v in value) + "]"
    return str(value)


def _cell(text: str) -> str:
    """Text for one table cell: one line, pipes escaped."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _section_doc(cls: type) -> str:
    """First paragraph of a section class's docstring, on one line."""
    doc = inspect.cleandoc(cls.__doc__ or "")
    return " ".join(doc.split("\n\n")[0].split())


def _field_default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def configuration_markdown() -> str:
    """The configuration reference as Markdown: one table row per ``section.key``."""
    rows = []
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            meta = f.metadata
            meaning = meta.get("doc") or (f"*{_section_doc(cls)}*" if cls.__doc__ else "")
            accepted = _describe(meta) if "kind" in meta else ""
            rows.append(f"| `{section}.{f.name}` | `{format_default(_field_default(f))}` "
                        f"| {_cell(meaning)} | {_cell(accepted)} |")
    return _HEADER + "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m baker.config_reference",
                                     description="Write the configuration reference (Markdown).")
    parser.add_argument("path", nargs="?", type=Path, default=DEFAULT_PATH,
                        help=f"where to write it (default {DEFAULT_PATH})")
    path = parser.parse_args(sys.argv[1:] if argv is None else argv).path
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(configuration_markdown())
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
