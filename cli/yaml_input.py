"""YAML input of the command line: configs, grids and batch files.

One loader for all of them: numbers in exponent form (``1e-3``) are numbers,
duplicate keys and aliases (``*name``, the way to a billion-laughs bomb) are
errors, and a file is refused past :data:`MAX_CONFIG_BYTES` or when it is not
UTF-8; every error is one line naming the file.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from baker.errors import ConfigError

#: a config file larger than this is refused (a real one is a few hundred bytes)
MAX_CONFIG_BYTES = 1 << 20


class ConfigLoader(yaml.SafeLoader):
    """YAML as a config needs it: numbers in exponent form (``1e-3``) are numbers,
    and duplicate keys and aliases (``*name``, the way to a billion-laughs bomb)
    are errors."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.events.AliasEvent):
            raise yaml.composer.ComposerError(
                None, None, "aliases (*name) are not supported in a config",
                self.peek_event().start_mark)
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        keys = []
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in keys:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key '{key}'", key_node.start_mark)
            keys.append(key)
        return super().construct_mapping(node, deep)


ConfigLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def parse_yaml(text: str, where: str):
    """One YAML document, or a one-line ConfigError naming ``where``."""
    try:
        return yaml.load(text, Loader=ConfigLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"{where}: YAML syntax error{at}: {problem}") from None
    except RecursionError:
        raise ConfigError(f"{where}: nested too deeply to be a config") from None
    except ValueError:  # Python refuses to read integers of over 4300 digits
        raise ConfigError(f"{where}: a number of thousands of digits; no setting takes "
                          "one") from None


def read_yaml_file(path: str, what: str = "config"):
    """The YAML document in ``path`` (a config or a grid), or a one-line ConfigError."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what} ({exc.strerror})") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: {len(raw):,} bytes is too large for a {what} "
                          f"(at most {MAX_CONFIG_BYTES:,})")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}); save the {what} "
                          "as UTF-8") from None
    return parse_yaml(text, path)


def list_item_places(path: str) -> list[str]:
    """``path:line:column`` of each item of the top-level list in ``path`` (a YAML file
    :func:`read_yaml_file` has read); empty when the document is not a list."""
    node = yaml.compose(Path(path).read_text("utf-8"), Loader=ConfigLoader)
    if not isinstance(node, yaml.SequenceNode):
        return []
    return [f"{path}:{item.start_mark.line + 1}:{item.start_mark.column + 1}"
            for item in node.value]
