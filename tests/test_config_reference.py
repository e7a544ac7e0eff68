"""docs/configuration.md is generated from the config dataclasses and kept current."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from baker.config import SECTIONS, BakeConfig, _describe
from baker.config_reference import configuration_markdown

REFERENCE = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"


def _rows(text: str) -> dict[str, list[str]]:
    """Table rows of the reference by key: ``section.key`` -> [default, meaning, accepted]."""
    rows = {}
    for line in text.splitlines():
        if not line.startswith("| `"):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        rows[cells[0].strip("`")] = cells[1:]
    return rows


def test_reference_is_current():
    assert REFERENCE.is_file(), ("docs/configuration.md is missing: "
                                 "run python -m baker.config_reference")
    assert REFERENCE.read_text() == configuration_markdown(), (
        "docs/configuration.md is out of date with baker/config.py: "
        "run python -m baker.config_reference")


def test_every_key_appears_with_its_default():
    rows = _rows(REFERENCE.read_text())
    defaults = BakeConfig().to_dict()
    expected = {f"{section}.{f.name}" for section, cls in SECTIONS.items()
                for f in dataclasses.fields(cls)}
    assert set(rows) == expected
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            key = f"{section}.{f.name}"
            default, meaning, accepted = rows[key]
            # the default column is what a YAML file would say
            assert yaml.safe_load(default.strip("`")) == defaults[section][f.name], key
            assert accepted == _describe(f.metadata).replace("|", "\\|"), key
            if f.metadata.get("doc"):
                assert meaning == " ".join(f.metadata["doc"].split()), key


def test_reference_is_a_table_with_four_columns():
    text = configuration_markdown()
    assert "| key | default | meaning | accepted values |" in text
    for cells in _rows(text).values():
        assert len(cells) == 3


def test_help_writes_nothing(tmp_path, monkeypatch, capsys):
    """--help was taken for the output path: it wrote the reference to a file named so."""
    from baker.config_reference import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "configuration reference" in capsys.readouterr().out and not list(tmp_path.iterdir())
