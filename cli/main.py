"""The ``baker`` command line.

    baker bake [SCENE] -o OUT [--config FILE] [--set KEY=VALUE ...] [--preview]
    baker compare [SCENE] -o OUT [--config FILE] [--set ...] [--against-config FILE]
                  [--against-set KEY=VALUE ...]
    baker preview [SCENE_OR_GLB] -o VIEW.png [--atlas SHEET.png] [--size WxH]
                  [--azimuth DEG] [--elevation DEG] [--config FILE] [--set ...]
    baker tradeoff [SCENE] -o OUT [--config FILE] [--set ...] [--grid GRID.yaml]
                   [--reference-config FILE] [--reference-set KEY=VALUE ...]
    baker batch BATCH.yaml [--jobs N] [--force] [--dry-run] [--executor dask://HOST:PORT] [-q]
    baker validate BATCH.yaml

User mistakes print one line, ``baker: error: ...`` (a batch file one per
mistake, each with its line), and exit 2; a batch in which a job failed exits
3; Ctrl-C exits 130.  Everything the core needs is validated here, at the edge.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import sys
from pathlib import Path

import numpy as np

from baker.config import (BakeConfig, HorizonOptions, QualityOptions, RaysOptions,
                          apply_overrides, config_from_dict)
from baker.errors import BakerError, ConfigError

from .yaml_input import list_item_places, parse_yaml, read_yaml_file

EXIT_USAGE = 2
EXIT_IO = 1
EXIT_INTERRUPTED = 130
#: a batch that ran, in which a job failed (the summary and the manifest say which)
EXIT_FAILED_JOBS = 3
EXIT_TERMINATED = 143


class _Terminated(BaseException):
    """SIGTERM arrived: unwind like Ctrl-C, so a half-written result is removed."""


def _terminate(signum, frame):
    raise _Terminated()


def _parser() -> argparse.ArgumentParser:
    from baker import __version__

    parser = argparse.ArgumentParser(prog="baker", description="Sky-light lightmap baker.")
    parser.add_argument("--version", action="version", version=f"baker {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    bake = sub.add_parser("bake", help="bake a scene's sky-visibility lightmap")
    compare = sub.add_parser("compare", help="bake a scene two ways and compare texel by texel "
                                             "(default: the configured bake against Embree rays)")
    for command in (bake, compare):
        command.add_argument("scene", nargs="?",
                             help="glTF/GLB, OBJ or PLY file (default: built-in demo)")
        command.add_argument("-o", "--out", required=True, help="output folder")
        command.add_argument("--config", help="YAML configuration file")
        command.add_argument("--set", dest="overrides", action="append", default=[],
                             metavar="KEY=VALUE",
                             help="override a setting, e.g. --set directions=64 (repeatable)")
        command.add_argument("--no-cache", action="store_true", help="do not reuse cached unwraps")
        command.add_argument("-q", "--quiet", action="store_true", help="print only errors")
    bake.add_argument("--preview", action="store_true",
                      help="also write <stem>.preview.png and <stem>.atlas.png (output.preview)")
    preview = sub.add_parser("preview", help="picture a baked GLB lit by its lightmap (a "
                                             "scene without one is baked first, into a "
                                             "temporary folder)")
    preview.add_argument("scene", nargs="?", help="a GLB baker wrote, or a scene to bake "
                                                  "(default: built-in demo)")
    preview.add_argument("-o", "--out", required=True, help="the picture (.png)")
    preview.add_argument("--atlas", help="also write the atlas contact sheet here (.png)")
    preview.add_argument("--size", default="640x480", help="picture size WxH (640x480)")
    preview.add_argument("--azimuth", type=float, default=35.0,
                         help="camera direction about the up axis, degrees (35)")
    preview.add_argument("--elevation", type=float, default=30.0,
                         help="camera height above the horizon, degrees (30)")
    preview.add_argument("--config", help="YAML configuration of the bake, if one is needed")
    preview.add_argument("--set", dest="overrides", action="append", default=[],
                         metavar="KEY=VALUE", help="override a setting of that bake")
    preview.add_argument("--no-cache", action="store_true", help="do not reuse cached unwraps")
    compare.add_argument("--against-config", help="YAML file of the second bake instead of "
                                                  "--config (--set still applies to both)")
    compare.add_argument("--against-set", dest="against_overrides", action="append", default=[],
                         metavar="KEY=VALUE", help="override a setting of the second bake only "
                         "(without either option the second bake is the first with "
                         "method=embree)")
    tradeoff = sub.add_parser("tradeoff", help="bake a scene over a grid of settings and "
                                               "measure each against a reference bake")
    tradeoff.add_argument("scene", nargs="?",
                          help="glTF/GLB, OBJ or PLY file (default: built-in demo)")
    tradeoff.add_argument("-o", "--out", required=True, help="output folder")
    tradeoff.add_argument("--config", help="YAML configuration of what the grid does not sweep")
    tradeoff.add_argument("--set", dest="overrides", action="append", default=[],
                          metavar="KEY=VALUE", help="override a setting of every bake")
    tradeoff.add_argument("--grid", help="YAML list of series to sweep, e.g. "
                                         "[{method: horizon, directions: [8, 16, 32]}] "
                                         "(default: the built-in grid, docs/tradeoff.md)")
    tradeoff.add_argument("--reference-config", help="YAML file of the reference bake "
                                                     "(default: Embree, 4096 rays)")
    tradeoff.add_argument("--reference-set", dest="reference_overrides", action="append",
                          default=[], metavar="KEY=VALUE",
                          help="override a setting of the reference, e.g. "
                               "--reference-set samples=1024")
    tradeoff.add_argument("--repeat", type=int, default=1,
                          help="bakes per point, timed by the fastest (1)")
    tradeoff.add_argument("--no-cache", action="store_true",
                          help="do not reuse cached unwraps or the cached reference")
    tradeoff.add_argument("-q", "--quiet", action="store_true", help="print only errors")
    batch = sub.add_parser("batch", help="bake the jobs of a batch file: incremental, "
                                         "parallel, fail-soft")
    validate = sub.add_parser("validate", help="check a batch file and print its plan "
                                               "without baking")
    for command in (batch, validate):
        command.add_argument("batch_file", metavar="BATCH.yaml", help="the batch file")
    batch.add_argument("--jobs", type=int, help="bakes at once (default: what the cores "
                                                "and the memory bounds allow)")
    batch.add_argument("--force", action="store_true", help="bake every job, changed or not")
    batch.add_argument("--dry-run", action="store_true",
                       help="print which jobs would bake and why, and bake nothing")
    batch.add_argument("--executor", default="local",
                       help="local (worker processes here) or dask://HOST:PORT")
    batch.add_argument("--no-cache", action="store_true", help="do not reuse cached unwraps")
    batch.add_argument("-q", "--quiet", action="store_true", help="print only errors and the "
                                                                "summary")
    return parser


def _parsed_overrides(overrides: list[str], flag: str) -> dict:
    """``["KEY=VALUE", ...]`` from option ``flag`` -> ``{KEY: value}``, values read as YAML."""
    parsed = {}
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"{flag} {item!r}: expected KEY=VALUE, e.g. {flag} directions=64")
        if not value.strip():
            raise ConfigError(f"{flag} {item}: no value; give one ({flag} {key.strip()}=null "
                              "for the default)")
        parsed[key.strip()] = parse_yaml(value, f"{flag} {key.strip()}")
    return parsed


def load_config(path: str | None, overrides: list[str], flag: str = "--set") -> BakeConfig:
    """Read the YAML file and the overrides into one validated config; errors name the
    overrides by ``flag`` (the option they came from)."""
    if path is not None and not Path(path).exists():
        preset = Path(__file__).resolve().parents[1] / "configs" / "presets" / f"{path}.yaml"
        if preset.is_file():
            raise ConfigError(f"{path}: no such config file; the preset is "
                              f"--config {preset}")
    data = {} if path is None else read_yaml_file(path)
    parsed = _parsed_overrides(overrides, flag)
    source = path or "config"
    if parsed:
        if data is not None and not isinstance(data, dict):
            config_from_dict(data, source)  # raises the top-level error
        data = apply_overrides(data or {}, parsed, flag)
        source = f"{path} with {flag}" if path else flag
    return config_from_dict(data, source)


class _Progress:
    """Stage lines on stderr, with a live bar for long stages on a terminal."""

    def __init__(self, stream, prefix: str = ""):
        self.stream = stream
        self.live = stream.isatty()
        self.prefix = prefix

    def __call__(self, event) -> None:
        step = f"[{event.index}/{event.count}]"
        if event.kind == "start":
            self._line(f"{step} {event.stage} ...", final=False)
        elif event.kind == "progress" and self.live and event.total:
            filled = int(30 * event.done / event.total)
            self._line(f"{step} {event.stage} "
                       f"[{'#' * filled}{'.' * (30 - filled)}] {event.done}/{event.total}",
                       final=False)
        elif event.kind == "end":
            self._line(f"{step} {event.stage:<14} {event.seconds:8.2f} s", final=True)

    def _line(self, text: str, final: bool) -> None:
        text = self.prefix + text
        if self.live:
            self.stream.write("\r\033[K" + text + ("\n" if final else ""))
        elif final:
            self.stream.write(text + "\n")
        self.stream.flush()


class _BatchView:
    """The batch as it goes, on stderr: a line per job as it ends and, on a terminal, one
    live line of the counts, the time left and each running bake's stage; elsewhere
    (a CI log) a line per stage ended, without control characters."""

    def __init__(self, stream):
        self.stream = stream
        self.live = stream.isatty()
        self.stages: dict[str, str] = {}  # job not ended -> its stage now ('' queued)
        self.status = ""

    def __call__(self, event) -> None:
        if event.kind == "started":  # handed to the pool: queued until its first stage
            self.stages[event.name] = ""
        elif event.kind == "stage":
            if event.name not in self.stages:
                return  # a late event of a job that has ended
            stage = event.stage
            step = f"[{stage.index}/{stage.count}] {stage.stage}"
            if stage.kind == "end" and not self.live:
                self._print(f"  {event.name}: {step:<20} {stage.seconds:8.2f} s")
            share = (f" {100 * stage.done // stage.total}%"
                     if stage.kind == "progress" and stage.total else "")
            self.stages[event.name] = step + share
        else:
            self.stages.pop(event.name, None)
            what = {"skipped": f"skipped ({event.record.get('reason', '')})",
                    "done": f"baked in {event.record.get('seconds', 0):.1f} s",
                    "failed": f"failed: {event.record.get('error', '')}"}[event.kind]
            ended = event.done + event.failed + event.skipped
            self._print(f"[{ended}/{event.total}] {event.name}: {what}")
        left = "" if event.seconds_left is None else f", ~{_duration(event.seconds_left)} left"
        running = {n: s for n, s in self.stages.items() if s}
        queued = len(self.stages) - len(running)
        self.status = (f"[{event.done + event.failed + event.skipped}/{event.total}: "
                       f"{event.done} done, {event.failed} failed, {event.skipped} skipped, "
                       f"{len(running)} running, {queued} queued{left}] "
                       + "  ".join(f"{n}: {s}" for n, s in running.items()))
        self._redraw()

    def close(self) -> None:
        if self.live and self.status:
            self.stream.write("\r\033[K")
            self.stream.flush()

    def _print(self, line: str) -> None:
        self.stream.write(("\r\033[K" if self.live else "") + line + "\n")
        self.stream.flush()

    def _redraw(self) -> None:
        if self.live:
            width = shutil.get_terminal_size().columns - 1
            self.stream.write("\r\033[K" + self.status[:width])
            self.stream.flush()


def _duration(seconds: float) -> str:
    """'45 s', '3 min', '2.5 h'."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _cache_dir(args) -> Path | None:
    if args.no_cache:
        return None
    return Path(os.environ.get("BAKER_CACHE_DIR") or Path.home() / ".cache" / "baker")


def _note_covered(report: dict, config: BakeConfig) -> None:
    """Say so when many texels lie where a solid-column buffer is blind."""
    texels = report["texels"]
    share = texels["covered_in_open_air"] / max(1, texels["baked"])
    opt = config.horizon
    if (config.shading.method == "horizon" and opt.max_gaps == 0 and opt.near_field == 0
            and share > 0.05):
        print(f"baker: note: {share:.0%} of the texels have geometry straight above them "
              "(eaves, porches, bridges), which solid columns hide; --set near_field=null "
              "sees them from the triangles, --set method=hybrid ray-traces them",
              file=sys.stderr)


def _warn(report: dict, config: BakeConfig) -> None:
    """The warnings and notes of one bake's report: a cache that failed, charts shrunk
    to fit, what of the scene was read other than the file has it."""
    for note in report["notes"]:
        print(f"baker: note: {note}", file=sys.stderr)
    if config.shading.method != "auto" and config.quality != QualityOptions():
        print(f"baker: note: quality.target_rmse applies to method auto only; this bake is "
              f"method {config.shading.method} (--set method=auto to bake to the target)",
              file=sys.stderr)
    given = [f"{key} {value}" for key, value, default in (
        ("horizon.directions", config.horizon.directions, HorizonOptions().directions),
        ("rays.samples", config.rays.samples, RaysOptions().samples)) if value != default]
    if config.shading.method == "auto" and given:
        print(f"baker: note: method auto chooses horizon.directions and rays.samples itself; "
              f"{' and '.join(given)} went unused (a fixed method bakes them)",
              file=sys.stderr)
    problem = report["atlas"]["cache_problem"]
    if problem:
        print(f"baker: warning: {problem}", file=sys.stderr)
    achieved = report["atlas"]["texels_per_unit_achieved"]
    if achieved < 0.95 * config.atlas.texels_per_unit:
        print(f"baker: warning: charts were shrunk to fit {config.atlas.max_page_size}-texel "
              f"pages: {achieved:.3g} texels per metre instead of "
              f"{config.atlas.texels_per_unit:g}; raise atlas.max_page_size or split the "
              "largest mesh", file=sys.stderr)


def _bake(args) -> int:
    from baker.pipeline import bake_file

    config = load_config(args.config, args.overrides + ["preview=true"] * args.preview)
    out = Path(args.out)
    progress = None if args.quiet else _Progress(sys.stderr)
    result = bake_file(args.scene, config, out_dir=args.out, cache_dir=_cache_dir(args),
                       progress=progress)
    report = result.report
    if not args.quiet:
        _warn(report, config)
        _note_covered(report, config)
        vis = report["visibility"]
        print(f"baked {report['texels']['baked']} texels on {report['atlas']['pages']} page(s) "
              f"({report['texels']['covered']} covered); visibility mean {vis['mean']:.3f}, "
              f"min {vis['min']:.3f}, max {vis['max']:.3f}")
        if "auto" in report:  # a target it missed is a note already, with its reason
            missed = any(n.startswith("method auto:") for n in report.get("notes", []))
            print(f"method auto chose {report['auto']['chosen']}"
                  + ("" if missed else f": {report['auto']['reason']}"))
        error = report["error_estimate"].get("overall")
        if error and error["texels"]:
            print(f"estimated error against rays ({error['texels']} texels, "
                  f"{report['error_estimate']['samples']} rays each): RMSE {error['rmse']:.4f} "
                  f"(99%: {error['rmse_low']:.4f} to {error['rmse_high']:.4f}), mean |d| at "
                  f"most {error['mean_abs']:.4f}")
        for name in [*report["files"]["exr"], report["files"]["glb"],
                     *report["files"].get("preview", []), report["files"]["report"]]:
            print(f"wrote {out / name}")
    return 0


def _compare(args) -> int:
    import dataclasses

    from baker.compare import compare_file, format_table
    from baker.config import ShadingOptions

    config = load_config(args.config, args.overrides)
    if args.against_config or args.against_overrides:
        # --set was checked above: what fails now is --against-set or --against; without
        # --against-config the second bake is the first with method embree, then --against-set
        embree = [] if args.against_config else ["method=embree"]
        against = load_config(args.against_config or args.config,
                              args.overrides + embree + args.against_overrides, "--against-set")
    else:
        against = dataclasses.replace(config, shading=ShadingOptions(method="embree"))
    lines = {}

    def progress(label, event):
        lines.setdefault(label, _Progress(sys.stderr, prefix=f"{label}: "))(event)

    summary = compare_file(args.scene, config, against, args.out, cache_dir=_cache_dir(args),
                           progress=None if args.quiet else progress)
    if not args.quiet:
        for report, cfg in zip(summary["reports"], (config, against)):
            _warn(report, cfg)
        out = Path(args.out)
        print(format_table(summary))
        for name in [*summary["files"]["exr"], *summary["files"]["png"],
                     summary["files"]["report"]]:
            print(f"wrote {out / name}")
    return 0


def _tradeoff(args) -> int:
    from baker.tradeoff import PointDone, reference_config, tradeoff_file

    if not 1 <= args.repeat <= 100:
        raise ConfigError(f"--repeat {args.repeat}: expected 1 to 100 bakes per point")
    config = load_config(args.config, args.overrides)
    grid = read_yaml_file(args.grid, "grid") if args.grid else None
    if args.reference_config:
        reference = load_config(args.reference_config,
                                args.overrides + args.reference_overrides, "--reference-set")
    else:
        reference = reference_config(config, _parsed_overrides(args.reference_overrides,
                                                               "--reference-set"))
    reference_lines = _Progress(sys.stderr, prefix="reference: ")

    def progress(label, event):
        # the stages of the reference, which may take minutes; one line per point
        if not isinstance(event, PointDone):
            if label == "reference":
                reference_lines(event)
        elif event.index == 0:
            where = "from the cache" if event.row["cached"] else "baked"
            print(f"reference {where} ({event.row['seconds']:.1f} s)", file=sys.stderr)
        else:
            rmse = event.row["errors"]["overall"].get("rmse", float("nan"))
            print(f"[{event.index}/{event.count}] {label}: {event.row['seconds']:.2f} s, "
                  f"RMSE {rmse:.4f}", file=sys.stderr, flush=True)

    summary = tradeoff_file(args.scene, config, args.out, grid=grid, reference=reference,
                            grid_source=args.grid or "grid",
                            grid_places=list_item_places(args.grid) if args.grid else (),
                            cache_dir=_cache_dir(args),
                            repeat=args.repeat,
                            progress=None if args.quiet else progress)
    if not args.quiet:
        print("Pareto front (seconds, RMSE):")
        for row in sorted((r for r in summary["points"] if r["pareto"]),
                          key=lambda r: r["seconds"]):
            print(f"  {row['seconds']:8.2f} s  {row['errors']['overall']['rmse']:.4f}  "
                  f"{row['label']}")
        if "png" not in summary["files"]:
            print("baker: note: no plot: it needs matplotlib (pip install 'baker[plot]')",
                  file=sys.stderr)
        out = Path(args.out)
        for name in summary["files"].values():
            print(f"wrote {out / name}")
    return 0


def _validate(args) -> int:
    from baker.batch import plan, read_manifest

    from .batch_config import read_batch

    batch = read_batch(args.batch_file)
    planned = plan(batch.jobs, read_manifest(batch.manifest))
    print(f"{args.batch_file}: valid, {len(batch.jobs)} job(s); manifest {batch.manifest}")
    return _print_plan(planned)


def _print_plan(planned) -> int:
    """Print the plan; the exit code: EXIT_FAILED_JOBS when a job would be refused."""
    width = max(len(p.job.name) for p in planned)
    for entry in planned:
        print(f"  {entry.action:<6} {entry.job.name:<{width}}  {entry.job.input} -> "
              f"{entry.job.output}  ({entry.reason})")
    refused = sum(p.action == "refuse" for p in planned)
    if refused:
        print(f"baker: {refused} job(s) would fail before baking (see 'refuse' above)",
              file=sys.stderr)
        return EXIT_FAILED_JOBS
    return 0


def _batch(args) -> int:
    from baker.batch import plan, read_manifest, run_batch

    from .batch_config import read_batch

    if args.jobs is not None and not 1 <= args.jobs <= 1024:
        raise ConfigError(f"--jobs {args.jobs}: expected 1 to 1024 bakes at once")
    if args.executor != "local" and not args.executor.startswith(("dask://", "tcp://")):
        raise ConfigError(f"--executor {args.executor}: expected 'local' or dask://HOST:PORT")
    batch = read_batch(args.batch_file)
    if args.dry_run:
        return _print_plan(plan(batch.jobs, read_manifest(batch.manifest), args.force))

    view = None if args.quiet else _BatchView(sys.stderr)
    try:
        summary = run_batch(batch.jobs, batch.manifest, workers=args.jobs, force=args.force,
                            executor=args.executor, cache_dir=_cache_dir(args), progress=view)
    finally:
        if view is not None:
            view.close()
    counts = summary["counts"]
    print(f"batch: {counts['done']} baked, {counts['skipped']} skipped, {counts['failed']} "
          f"failed in {summary['seconds']:.1f} s ({summary['workers']} at once); manifest "
          f"{batch.manifest}")
    for name, entry in summary["jobs"].items():
        status = {"skip": "skipped"}.get(entry["action"], entry["status"])
        detail = entry.get("error") or (f"{entry['seconds']:.1f} s" if entry["action"] == "bake"
                                        else entry["reason"])
        print(f"  {status:<8} {name}: {detail}")
    return 0 if summary["ok"] else EXIT_FAILED_JOBS


def _preview(args) -> int:
    import tempfile

    from baker.atomic import write_bytes_atomic
    from baker.images import encode_png
    from baker.preview import (contact_sheet, framing_camera, lightmap_view, read_lightmapped,
                               view_picture)

    size = re.fullmatch(r"\s*(\d{1,5})\s*[xX]\s*(\d{1,5})\s*", args.size)
    if not size or not all(16 <= int(n) <= 8192 for n in size.groups()):
        raise ConfigError(f"--size {args.size}: expected WIDTHxHEIGHT, each 16 to 8192 "
                          "pixels, e.g. --size 640x480")
    if not np.isfinite(args.azimuth):
        raise ConfigError(f"--azimuth {args.azimuth:g}: expected a finite number of degrees")
    if not (-90 < args.elevation < 90):
        raise ConfigError(f"--elevation {args.elevation:g}: expected degrees between -90 and "
                          "90 (exclusive)")
    targets = [Path(p) for p in (args.out, args.atlas) if p is not None]
    if len(targets) == 2 and targets[0].resolve() == targets[1].resolve():
        raise ConfigError(f"--atlas {args.atlas}: the same file as -o; name two files")
    for target in targets:
        _check_picture_target(target, args.scene)
    with tempfile.TemporaryDirectory(prefix="baker-preview-") as scratch:
        glb = args.scene
        try:
            lightmapped = read_lightmapped(glb) if glb else None
        except BakerError as exc:
            if "has no lightmap" not in str(exc):
                raise
            lightmapped = None
        if lightmapped is None:  # a scene, not a baked GLB: bake it first, in the scratch folder
            glb = _bake_for_preview(args, Path(scratch))
            lightmapped = read_lightmapped(glb)
        camera = framing_camera(*lightmapped.bounds, int(size[1]), int(size[2]),
                                azimuth=args.azimuth, elevation=args.elevation)
        view = lightmap_view(lightmapped, camera)
    pictures = {Path(args.out): view_picture(view)}
    if args.atlas:
        pictures[Path(args.atlas)] = contact_sheet(lightmapped)
    for target, image in pictures.items():
        write_bytes_atomic(target, encode_png(image))
        print(f"wrote {target}")
    return 0


def _check_picture_target(target: Path, scene: str | None) -> None:
    """A picture may replace only a picture baker wrote; never the scene, nor a folder."""
    from baker.images import written_by_baker

    if target.suffix.lower() != ".png":
        raise ConfigError(f"{target}: a preview is a PNG; name the file .png")
    if scene is not None and target.resolve() == Path(scene).resolve():
        raise ConfigError(f"{target}: the picture would replace the scene; name another file")
    if target.is_dir() or (target.exists() and not target.is_file()):
        raise ConfigError(f"{target}: is a folder or not a regular file; name a .png file")
    if target.exists() and not written_by_baker(target):
        raise ConfigError(f"{target}: exists and baker did not write it; move it away or "
                          "name another file")
    if not target.parent.is_dir():
        raise ConfigError(f"{target.parent}: no such folder for the picture")


def _bake_for_preview(args, scratch: Path) -> Path:
    from baker.pipeline import bake_file

    config = load_config(args.config, args.overrides)
    result = bake_file(args.scene, config, out_dir=scratch / "out", cache_dir=_cache_dir(args))
    return scratch / "out" / result.report["files"]["glb"]


#: what a stopped bake leaves (baker.publish)
_WHOLE = "the output folder holds a whole result: the previous one, or the new one if it " \
    "was already published"


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    commands = {"bake": _bake, "compare": _compare, "preview": _preview,
                "tradeoff": _tradeoff, "batch": _batch, "validate": _validate}
    try:
        return commands[args.command](args)
    except BakerError as exc:
        for line in getattr(exc, "problems", None) or [str(exc)]:
            print(f"baker: error: {line}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # the reader of our output went away (| head): nothing to say
        return EXIT_IO
    except OSError as exc:  # the disk or the system failed us mid-bake (full, gone, ...)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"baker: error: {where}{exc.strerror or exc}; the previous result, if any, is "
              "untouched", file=sys.stderr)
        return EXIT_IO
    except KeyboardInterrupt:
        if args.command == "batch":
            print("baker: interrupted; the jobs that finished are baked and in the "
                  "manifest, the others are marked 'interrupted' there", file=sys.stderr)
            return EXIT_INTERRUPTED
        print(f"baker: interrupted; {_WHOLE}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except _Terminated:
        print(f"baker: terminated; {_WHOLE}", file=sys.stderr)
        return EXIT_TERMINATED


if __name__ == "__main__":
    sys.exit(main())
