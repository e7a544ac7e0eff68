"""A batch file, validated before any work: every mistake at once, with its line.

    defaults: {atlas: {texels_per_unit: 2}}    # sections of a bake config, for every job
    presets:                                    # named partial configs (and configs/presets/)
      fine: {horizon: {directions: 64}}
    manifest: out/manifest.json                 # default: manifest.json in the outputs' folder
    jobs:
      - input: scenes/*.glb                     # a path or a glob, from the batch file's folder
        output: out/{stem}/                     # {stem}: the scene's, {name}: the job's
        preset: fine                            # a name or a list, applied in order
        set: {directions: 32}                   # overrides, as --set takes them
        name: city                              # default: the scene's stem

A job's settings are the defaults, then its presets, then its ``set``.  The
problems are collected from the YAML's nodes, so each names its line and
column (``batch.yaml:7:14: ...``).
"""

from __future__ import annotations

import glob
import os
import string
from dataclasses import dataclass
from pathlib import Path

import yaml

from baker.batch import BatchJob, check_distinct
from baker.config import (apply_overrides, config_from_dict, did_you_mean, override_problems,
                          settings_problems)
from baker.errors import ConfigError

from .yaml_input import ConfigLoader, read_yaml_file

TOP_KEYS = ("defaults", "presets", "manifest", "jobs")
JOB_KEYS = ("name", "input", "output", "preset", "set")
TEMPLATE_FIELDS = ("stem", "name")
SCENE_SUFFIXES = (".glb", ".gltf", ".obj", ".ply")

#: presets shipped with baker (configs/presets/<name>.yaml in a source checkout)
BUILT_IN_PRESETS = Path(__file__).resolve().parents[1] / "configs" / "presets"


class BatchFileError(ConfigError):
    """A batch file with mistakes: ``problems`` holds one ``file:line:column: message``
    line for each."""

    def __init__(self, problems: list[str]):
        super().__init__(problems[0])
        self.problems = problems


@dataclass
class Batch:
    """The jobs of a batch file and where its manifest goes."""

    jobs: list[BatchJob]
    manifest: Path


def read_batch(path: str | Path) -> Batch:
    """Parse and validate the batch file at ``path``.

    Raises :class:`BatchFileError` with every problem found, each with its
    line and column, or a one-line :class:`ConfigError` when the file is not
    readable YAML.
    """
    path = Path(path)
    read_yaml_file(str(path), "batch file")  # size, encoding, syntax, aliases, duplicates
    root = yaml.compose(path.read_text(encoding="utf-8"), Loader=ConfigLoader)
    reader = _Reader(path)
    batch = reader.batch(root)
    if reader.problems:
        reader.problems.sort(key=lambda p: p[0])
        raise BatchFileError([f"{path}:{line}:{column}: {message}"
                              for (line, column), message in reader.problems])
    return batch


class _Reader:
    """Walks the batch file's YAML nodes, collecting problems with their marks."""

    def __init__(self, path: Path):
        self.path = path
        # absolute: a job runs in a worker process, maybe on another machine
        self.folder = Path(os.path.abspath(path.parent))
        self.problems: list[tuple[tuple[int, int], str]] = []

    def problem(self, node, message: str) -> None:
        mark = node.start_mark
        self.problems.append(((mark.line + 1, mark.column + 1), message))

    def value(self, node):
        loader = ConfigLoader("")
        return loader.construct_object(node, deep=True)

    def mapping(self, node, what: str, keys=None) -> dict | None:
        """``{key: (key node, value node)}`` of a mapping node, or None (a problem)."""
        if not isinstance(node, yaml.MappingNode):
            self.problem(node, f"{what} must be a mapping")
            return None
        out = {}
        for key_node, value_node in node.value:
            key = self.value(key_node)
            if keys is not None and key not in keys:
                close = did_you_mean(str(key), keys)
                self.problem(key_node, f"unknown key '{key}' in {what}{close}; "
                                       f"keys are {', '.join(keys)}")
                continue
            out[key] = (key_node, value_node)
        return out

    def settings(self, node, what: str) -> dict | None:
        """A mapping of bake config sections, checked; None when it has problems."""
        data = self.value(node)
        problems = settings_problems(data)
        for keys, message, at in problems:
            self.problem(_locate(node, keys, at), f"{what}: {message}")
        return None if problems else (data or {})

    def batch(self, root) -> Batch:
        empty = Batch([], self.folder / "manifest.json")
        if root is None:
            self.problems.append(((1, 1), "the batch file is empty; it needs a list of jobs"))
            return empty
        top = self.mapping(root, "the batch file", TOP_KEYS)
        if top is None:
            return empty
        defaults = {}
        if "defaults" in top:
            defaults = self.settings(top["defaults"][1], "defaults") or {}
        presets = self.presets(top["presets"][1]) if "presets" in top else {}
        if "jobs" not in top:
            self.problems.append(((1, 1), "no 'jobs': list the scenes to bake, e.g. "
                                          "jobs: [{input: city.glb, output: 'out/{stem}/'}]"))
            return empty
        jobs_node = top["jobs"][1]
        if not isinstance(jobs_node, yaml.SequenceNode) or not jobs_node.value:
            self.problem(jobs_node, "'jobs' must be a non-empty list of jobs")
            return empty
        jobs, marks = [], []
        for index, node in enumerate(jobs_node.value, 1):
            for job in self.job(node, index, defaults, presets):
                jobs.append(job)
                marks.append(node)
        for problem in check_distinct(jobs):
            # name the later of the two jobs, where the clash becomes visible
            later = problem.split("'")[3]
            node = next(m for j, m in zip(reversed(jobs), reversed(marks)) if j.name == later)
            self.problem(node, problem)
        manifest = self.manifest(top.get("manifest"), jobs)
        return Batch(jobs, manifest)

    def presets(self, node) -> dict:
        entries = self.mapping(node, "presets")
        out = {}
        for name, (key_node, value_node) in (entries or {}).items():
            # None for one with problems: they are reported here, not again per job
            out[name] = self.settings(value_node, f"preset '{name}'")
        return out

    def preset(self, name: str, presets: dict, node, what: str) -> dict | None:
        if name in presets:
            return presets[name]
        built_in = BUILT_IN_PRESETS / f"{name}.yaml"
        if built_in.is_file():
            return read_yaml_file(str(built_in), "preset") or {}
        known = sorted({*presets, *(p.stem for p in BUILT_IN_PRESETS.glob("*.yaml"))})
        self.problem(node, f"{what}: unknown preset '{name}'{did_you_mean(name, known)}; "
                           f"presets are {', '.join(known) or 'none'}")
        return None

    def job(self, node, index: int, defaults: dict, presets: dict) -> list[BatchJob]:
        what = f"job {index}"
        entries = self.mapping(node, what, JOB_KEYS)
        if entries is None:
            return []
        ok = True
        for key in ("input", "output"):
            if key not in entries:
                self.problem(node, f"{what}: no '{key}'; give the scene file (or a glob) "
                                   "and the output folder, e.g. {input: city.glb, output: "
                                   "'out/{stem}/'}")
                ok = False
        data = dict(defaults)
        if "preset" in entries:
            value_node = entries["preset"][1]
            names = self.value(value_node)
            names = names if isinstance(names, list) else [names]
            for name in names:
                if not isinstance(name, str):
                    self.problem(value_node, f"{what}: a preset is named by a string")
                    ok = False
                    continue
                settings = self.preset(name, presets, value_node, what)
                if settings is None:
                    ok = False
                    continue
                data = _merged(data, settings)
        overrides = {}
        if "set" in entries:
            set_node = entries["set"][1]
            overrides = self.value(set_node)
            problems = override_problems(overrides)
            for keys, message, at in problems:
                self.problem(_locate(set_node, keys, at), f"{what}: set: {message}")
            ok = ok and not problems
        name = None
        if "name" in entries:
            name = self.value(entries["name"][1])
            if not isinstance(name, str) or not name.strip() or "/" in name:
                self.problem(entries["name"][1], f"{what}: a name is a non-empty string "
                                                 "without '/'")
                ok = False
        template = None
        if "output" in entries:
            template = self.template(entries["output"][1], what)
            ok = ok and template is not None
        inputs = self.inputs(entries["input"][1], what) if "input" in entries else []
        if not ok or not inputs:
            return []
        try:
            config = config_from_dict(apply_overrides(data, overrides), what)
        except ConfigError as exc:
            self.problem(node, str(exc))
            return []
        jobs = []
        for scene in inputs:
            job_name = scene.stem if name is None else (
                name if len(inputs) == 1 else f"{name}/{scene.stem}")
            output = template.format(stem=scene.stem, name=name or scene.stem)
            jobs.append(BatchJob(job_name, Path(os.path.normpath(scene)),
                                 Path(os.path.normpath(self.folder / output)), config))
        return jobs

    def template(self, node, what: str) -> str | None:
        value = self.value(node)
        if not isinstance(value, str) or not value.strip():
            self.problem(node, f"{what}: 'output' must be a folder, e.g. out/{{stem}}/")
            return None
        try:
            fields = [f for _, f, _, _ in string.Formatter().parse(value) if f is not None]
        except ValueError as exc:
            self.problem(node, f"{what}: output '{value}': {exc}; write {{stem}} or {{name}}")
            return None
        for field in fields:
            if field not in TEMPLATE_FIELDS:
                self.problem(node, f"{what}: output '{value}': unknown field '{{{field}}}'"
                                   f"{did_you_mean(field, TEMPLATE_FIELDS)}; fields are {{stem}} "
                                   "and {name}")
                return None
        return value

    def inputs(self, node, what: str) -> list[Path]:
        value = self.value(node)
        if not isinstance(value, str) or not value.strip():
            self.problem(node, f"{what}: 'input' must be a scene file or a glob")
            return []
        pattern = os.path.normpath(self.folder / value)
        if glob.has_magic(value):
            found = sorted(Path(p) for p in glob.glob(pattern, recursive=True)
                           if Path(p).is_file() and Path(p).suffix.lower() in SCENE_SUFFIXES)
            if not found:
                where = "" if os.path.isabs(value) else f" in {self.folder}"
                self.problem(node, f"{what}: input '{value}' matches no scene file "
                                   f"({', '.join(SCENE_SUFFIXES)}){where}")
            return found
        scene = Path(pattern)
        if not scene.is_file():
            where = "" if os.path.isabs(value) else f" in {self.folder}"
            self.problem(node, f"{what}: input '{value}': no such file{where}")
            return []
        return [scene]

    def manifest(self, entry, jobs: list[BatchJob]) -> Path:
        if entry is not None:
            value = self.value(entry[1])
            if isinstance(value, str) and value.strip():
                return Path(os.path.normpath(self.folder / value))
            self.problem(entry[1], "'manifest' must be a file path, e.g. out/manifest.json")
        if not jobs:
            return self.folder / "manifest.json"
        # beside the outputs: in the folder that holds every job's output folder (the
        # batch file's own when they share no folder below the file system's root)
        common = Path(os.path.commonpath([os.path.abspath(j.output) for j in jobs]))
        if len(jobs) == 1:
            common = common.parent
        if common == Path(common.anchor):
            common = self.folder
        return common / "manifest.json"


def _locate(node, keys: tuple, at: str):
    """The node under mapping ``node`` that ``keys`` lead to (its key node when
    ``at`` is 'key'); the deepest one found."""
    target = node
    for depth, key in enumerate(keys):
        if not isinstance(target, yaml.MappingNode):
            break
        for key_node, value_node in target.value:
            if ConfigLoader("").construct_object(key_node) == key:
                last = depth == len(keys) - 1
                target = key_node if (last and at == "key") else value_node
                break
        else:
            break
    return target


def _merged(data: dict, settings: dict) -> dict:
    """Sections of ``settings`` laid over those of ``data`` key by key (copied)."""
    out = {k: dict(v or {}) for k, v in data.items()}
    for section, body in settings.items():
        out.setdefault(section, {}).update(body or {})
    return out
