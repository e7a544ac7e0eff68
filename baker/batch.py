"""Many bakes from one plan: incremental, parallel and fail-soft (``baker batch``).

A batch is a list of :class:`BatchJob` (a scene file, an output folder and a
validated :class:`~baker.config.BakeConfig`).  :func:`plan` decides which jobs
must bake: a job whose input files (their contents, a ``.gltf``'s buffers and
images included) and settings are what the manifest recorded at its last
successful bake, and whose outputs are still there, is skipped.
:func:`run_batch` bakes the others on a pool of worker processes, or on a
Dask cluster, each job with its share of the cores, and records every job
in the manifest (``manifest.json``, replaced atomically after each job) as
it ends.  A failing job is recorded with its message and does not stop the
others.

Every job runs :func:`run_job`, which calls :func:`baker.pipeline.bake_file`,
the library entry the command line uses for one scene: a batch bakes
exactly what ``baker bake`` bakes.  Its stages' progress comes back to the
batch as it goes: through a queue from the local pool's processes, as
Dask events (``Worker.log_event``, ``Client.subscribe_topic``) from a cluster.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import hashlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

from . import __version__
from .atomic import write_bytes_atomic
from .config import BakeConfig
from .errors import BakerError
from .memory import added_peak_mb, reset_peak
from .publish import file_sha256

if TYPE_CHECKING:  # the pipeline is imported where a job runs, not with the batch
    from .pipeline import StageEvent

#: what a manifest says it is; a file at the manifest's path without it is not replaced
MANIFEST_FORMAT = "baker batch manifest 1"


@dataclass(frozen=True)
class BatchJob:
    """One bake of a batch.

    Attributes
    ----------
    name : str
        Unique within the batch; the manifest's key.
    input : Path
        The scene file.
    output : Path
        Its output folder.
    config : BakeConfig
    """

    name: str
    input: Path
    output: Path
    config: BakeConfig


@dataclass
class PlannedJob:
    """A job and what the plan does with it: ``action`` 'bake', 'skip' or 'refuse' (its
    output cannot be written: :func:`output_problem`), and why."""

    job: BatchJob
    action: str
    reason: str
    inputs: dict = field(default_factory=dict)
    settings: str = ""


@dataclass
class BatchEvent:
    """Progress of a batch: ``kind`` 'skipped', 'started', 'done' or 'failed' for job
    ``name``, with ``record`` (its manifest entry) once it ended, or 'stage' with
    ``stage`` (a :class:`baker.pipeline.StageEvent` of the job's bake); and the
    counts so far.  ``seconds_left`` is the mean time of the jobs baked times the
    jobs still to end, over the jobs at once (None before one has ended)."""

    kind: str
    name: str
    record: dict
    done: int
    failed: int
    skipped: int
    running: int
    total: int
    seconds_left: float | None = None
    stage: StageEvent | None = None


#: least seconds between two 'progress' reports of one bake's stage (starts and ends
#: always go): a batch's view needs no more, and a cluster's scheduler gets no flood
STAGE_REPORT_INTERVAL = 1.0


def input_files(path: str | Path) -> list[Path]:
    """The files a scene reads: the file itself and, for a ``.gltf``, the buffers and
    images it names by relative URI (``data:`` URIs are inside it)."""
    path = Path(path)
    files = [path]
    if path.suffix.lower() == ".gltf":
        from urllib.parse import unquote

        try:
            document = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return files  # the bake says what is wrong with it
        for kind in ("buffers", "images"):
            for item in document.get(kind, []) if isinstance(document, dict) else []:
                uri = item.get("uri") if isinstance(item, dict) else None
                if isinstance(uri, str) and not uri.startswith("data:") and "://" not in uri:
                    files.append(path.parent / unquote(uri))
    return files


def input_digests(path: str | Path) -> dict[str, str]:
    """``{file: sha256 of its contents}`` of :func:`input_files` ('missing' for a file
    that is not there)."""
    digests = {}
    for file in input_files(path):
        try:
            digests[str(file)] = file_sha256(file)
        except OSError:
            digests[str(file)] = "missing"
    return digests


def settings_digest(config: BakeConfig) -> str:
    """Hash of a job's effective settings and of the baker version that bakes them."""
    text = json.dumps({"baker": __version__, "settings": config.to_dict()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def read_manifest(path: str | Path) -> dict:
    """The manifest at ``path`` (an empty one when there is none).

    Raises :class:`BakerError` when the file there is not a manifest baker wrote.
    """
    path = Path(path)
    if not path.exists():
        return {"format": MANIFEST_FORMAT, "jobs": {}}
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise BakerError(f"{path}: cannot read it as a batch manifest ({exc}); move it away "
                         "or name another manifest") from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise BakerError(f"{path}: exists and is not a manifest baker wrote; move it away or "
                         "name another manifest")
    manifest.setdefault("jobs", {})
    return manifest


def write_manifest(path: str | Path, manifest: dict) -> None:
    """Replace the manifest at ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(path, (json.dumps(manifest, indent=2) + "\n").encode())


def output_problem(job: BatchJob) -> str | None:
    """Why the job's bake would be refused before any work, as ``baker bake`` refuses
    it (an output folder that cannot be made or written, a file baker did not write
    under an output's name, an output that is the scene itself); None if it would not."""
    from .export import output_patterns
    from .pipeline import check_output_folder, refuse_own_input
    from .publish import refuse_foreign_outputs

    stem = job.input.stem
    try:
        check_output_folder(job.output)
        refuse_own_input(job.input, job.output / f"{stem}.glb")
        refuse_foreign_outputs(job.output, stem, output_patterns(stem))
    except BakerError as exc:
        return str(exc)
    return None


def plan(jobs: Sequence[BatchJob], manifest: dict, force: bool = False) -> list[PlannedJob]:
    """What to do with each job: bake it, or skip it because its inputs, settings and
    outputs are as its last successful bake left them (``force`` bakes every job), or
    refuse it because its output cannot be written (:func:`output_problem`)."""
    planned = []
    for job in jobs:
        inputs, settings = input_digests(job.input), settings_digest(job.config)
        before = manifest["jobs"].get(job.name)
        if force:
            action, reason = "bake", "--force"
        elif before is None:
            action, reason = "bake", "not baked before"
        elif before.get("status") != "done":
            action, reason = "bake", f"last run {before.get('status', 'unknown')}"
        elif before.get("inputs") != inputs:
            changed = sorted(set(inputs) ^ set(before.get("inputs", {})) | {
                f for f in inputs if before.get("inputs", {}).get(f) != inputs[f]})
            action, reason = "bake", f"input changed: {', '.join(Path(f).name for f in changed)}"
        elif before.get("settings") != settings:
            action, reason = "bake", "settings changed"
        elif not all((job.output / name).is_file() for name in before.get("outputs", [])):
            action, reason = "bake", "outputs missing"
        else:
            action, reason = "skip", f"unchanged since {before.get('finished', 'its last bake')}"
        problem = output_problem(job) if action == "bake" else None
        if problem:
            action, reason = "refuse", problem
        planned.append(PlannedJob(job, action, reason, inputs, settings))
    return planned


def check_distinct(jobs: Sequence[BatchJob]) -> list[str]:
    """Problems of a batch that no job alone has: two jobs of one name, or two writing
    the same result (one scene stem into one output folder)."""
    problems, names, results = [], {}, {}
    for job in jobs:
        if job.name in names:
            problems.append(f"jobs '{names[job.name]}' and '{job.name}': the same name twice "
                            "(two scenes of one stem?); give one of the jobs its own 'name:'")
        names.setdefault(job.name, job.name)
        key = (str(Path(os.path.abspath(job.output))), job.input.stem)
        if key in results:
            problems.append(f"jobs '{results[key]}' and '{job.name}' both write "
                            f"{job.input.stem}.* into {job.output}; give them different "
                            "output folders")
        results.setdefault(key, job.name)
    return problems


def default_workers(jobs: Sequence[BatchJob]) -> int:
    """Jobs to run at once: one per core, no more than the memory bounds of the bakes
    (``atlas.max_memory_mb + horizon.max_buffer_mb`` each) let fit in the memory
    available, and at least one."""
    cores = os.cpu_count() or 1
    if not jobs:
        return 1
    need = max(j.config.atlas.max_memory_mb + j.config.horizon.max_buffer_mb for j in jobs)
    available = _available_memory_mb()
    fit = cores if available is None else int(available // need)
    return max(1, min(cores, fit, len(jobs)))


def run_job(job: BatchJob, threads: int | None = None, cache_dir: str | Path | None = None,
            report: Callable[[dict], None] | None = None) -> dict:
    """Bake one job (:func:`baker.pipeline.bake_file`) and return its manifest entry:
    ``status`` ('done' or 'failed'), ``seconds``, ``peak_memory_mb`` (what the bake
    added at its peak, :mod:`baker.memory`), ``outputs`` (the file names written) or ``error``.

    What the user can fix (a bad file, a full disk) is recorded as the message
    ``baker bake`` prints; anything else as its type and message.  Nothing is
    raised, so one job's failure never stops a batch.  ``report``, if given,
    gets the bake's stage events as dicts (the fields of
    :class:`baker.pipeline.StageEvent`), 'progress' at most every
    :data:`STAGE_REPORT_INTERVAL` seconds.
    """
    from .pipeline import bake_file

    start, before = time.perf_counter(), reset_peak()
    record = {"input": str(job.input), "output": str(job.output)}
    last = [0.0]

    def progress(event):
        now = time.perf_counter()
        if event.kind == "progress" and now - last[0] < STAGE_REPORT_INTERVAL:
            return
        last[0] = now
        report(dataclasses.asdict(event))

    try:
        result = bake_file(job.input, job.config, out_dir=job.output, cache_dir=cache_dir,
                           threads=threads, progress=None if report is None else progress)
        files = result.report["files"]
        record.update(status="done", outputs=[*files["exr"], files["glb"], files["report"],
                                              *files.get("preview", [])])
    except BakerError as exc:
        record.update(status="failed", error=str(exc))
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        record.update(status="failed", error=f"{where}{exc.strerror or exc}")
    except Exception as exc:  # noqa: BLE001 - a batch records every failure and goes on
        record.update(status="failed", error=f"internal error: {type(exc).__name__}: {exc}")
    record["seconds"] = time.perf_counter() - start
    record["peak_memory_mb"] = added_peak_mb(before)
    return record


def run_batch(jobs: Sequence[BatchJob], manifest_path: str | Path, workers: int | None = None,
              force: bool = False, executor: str | None = None,
              cache_dir: str | Path | None = None,
              progress: Callable[[BatchEvent], None] | None = None) -> dict:
    """Bake every job :func:`plan` does not skip, and record them all in the manifest.

    Parameters
    ----------
    jobs : sequence of BatchJob
    manifest_path : path-like
        ``manifest.json``: read for the plan, replaced after every job.
    workers : int, optional
        Jobs at once; default :func:`default_workers`.  The cores are shared
        between them (numba and Embree threads per job).
    force : bool
        Bake every job.
    executor : str, optional
        None (or 'local') for a pool of worker processes on this machine, or
        ``dask://HOST:PORT`` (or ``tcp://``) for the Dask scheduler there; its
        workers must see the inputs and outputs at the same paths.
    cache_dir : path-like, optional
        The unwrap cache every job shares.
    progress : callable(BatchEvent), optional

    Returns
    -------
    dict: ``jobs`` (name -> manifest entry, with ``action`` and ``reason``),
    ``counts`` (done, failed, skipped), ``seconds``, ``ok`` (no job failed).
    Ctrl-C stops the batch: jobs not yet ended are recorded 'interrupted' and
    the KeyboardInterrupt goes on up.
    """
    problems = check_distinct(jobs)
    if problems:
        raise BakerError("; ".join(problems))
    start = time.perf_counter()
    manifest = read_manifest(manifest_path)
    planned = plan(jobs, manifest, force)
    workers = workers or default_workers([p.job for p in planned if p.action == "bake"])
    threads = max(1, (os.cpu_count() or 1) // workers)
    counts = {"done": 0, "failed": 0, "skipped": 0}
    results = {}
    total = len(planned)
    ended_seconds = []
    pending = {}
    # stage events come from another thread (the queue's or Dask's): one event at a time
    lock = threading.Lock()

    def emit(kind, name, record, stage=None):
        if progress is None:
            return
        with lock:
            left = None
            if ended_seconds:  # every job is handed to the pool at once: pending = to end
                left = sum(ended_seconds) / len(ended_seconds) * len(pending) / workers
            progress(BatchEvent(kind, name, record, counts["done"], counts["failed"],
                                counts["skipped"], len(pending), total, left, stage))

    def stage_event(name, message):
        from .pipeline import StageEvent

        emit("stage", name, {}, StageEvent(**message))

    def record(entry: PlannedJob, outcome: dict):
        outcome = dict(outcome, inputs=entry.inputs, settings=entry.settings,
                       finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        manifest["jobs"][entry.job.name] = outcome
        write_manifest(manifest_path, manifest)
        results[entry.job.name] = dict(outcome, action=entry.action, reason=entry.reason)

    for entry in planned:
        if entry.action == "skip":
            counts["skipped"] += 1
            results[entry.job.name] = dict(manifest["jobs"][entry.job.name], action="skip",
                                           reason=entry.reason)
            emit("skipped", entry.job.name, results[entry.job.name])
        elif entry.action == "refuse":  # failed before any work, as `baker bake` fails it
            counts["failed"] += 1
            record(entry, {"status": "failed", "input": str(entry.job.input),
                           "output": str(entry.job.output), "error": entry.reason,
                           "seconds": 0.0})
            emit("failed", entry.job.name, results[entry.job.name])
    # the largest scenes first: the longest job starts at once instead of last
    to_bake = sorted((p for p in planned if p.action == "bake"),
                     key=lambda p: -sum(_size(f) for f in p.inputs))
    pool = _executor(executor, workers) if to_bake else None
    try:
        if pool is not None and progress is not None:
            pool.listen(stage_event)
        for entry in to_bake:
            report = pool.reporter(entry.job.name) if progress is not None else None
            pending[pool.submit(run_job, entry.job, threads, cache_dir, report)] = entry
            emit("started", entry.job.name, {})
        for future in pool.as_completed(list(pending)) if pending else ():
            try:
                outcome = future.result()
            except SystemExit:  # a worker stopped by Ctrl-C before this process saw it
                raise KeyboardInterrupt from None
            with lock:
                entry = pending.pop(future)
                counts[outcome["status"]] += 1
                ended_seconds.append(outcome["seconds"])
            record(entry, outcome)
            emit(outcome["status"], entry.job.name, results[entry.job.name])
    except KeyboardInterrupt:
        for entry in pending.values():
            manifest["jobs"][entry.job.name] = {
                "status": "interrupted", "input": str(entry.job.input),
                "output": str(entry.job.output), "inputs": entry.inputs,
                "settings": entry.settings}
        write_manifest(manifest_path, manifest)
        raise
    finally:
        if pool is not None:
            pool.shutdown()
    return {"jobs": results, "counts": counts, "seconds": time.perf_counter() - start,
            "workers": workers, "threads_per_job": threads, "ok": counts["failed"] == 0}


class _QueueReport:
    """A job's stage events into a queue that the batch's process drains."""

    def __init__(self, queue, name: str):
        self.queue, self.name = queue, name

    def __call__(self, message: dict) -> None:
        try:
            self.queue.put((self.name, message))
        except (OSError, EOFError):
            pass  # the batch is gone (Ctrl-C stops its queue too): the bake goes on


class _TopicReport:
    """A job's stage events as Dask events of ``topic``, from the worker baking it."""

    def __init__(self, topic: str, name: str):
        self.topic, self.name = topic, name

    def __call__(self, message: dict) -> None:
        from distributed import get_worker

        get_worker().log_event(self.topic, [self.name, message])


def _exit_on_interrupt() -> None:
    """In a worker process: Ctrl-C (which reaches every process of the group) ends it
    quietly, not with a traceback of where it waited; the batch records the rest."""
    signal.signal(signal.SIGINT, lambda signum, frame: sys.exit(130))


class _LocalPool:
    """Worker processes on this machine (spawned: numba's threads do not survive a fork)."""

    def __init__(self, workers: int):
        context = multiprocessing.get_context("spawn")
        self.pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=_exit_on_interrupt)
        self.context, self.manager, self.queue, self.drain = context, None, None, None

    def submit(self, fn, *args):
        return self.pool.submit(fn, *args)

    def as_completed(self, futures):
        return concurrent.futures.as_completed(futures)

    def listen(self, handler) -> None:
        """Call ``handler(name, message)`` for the stage events of the reporters."""
        self.manager = self.context.Manager()
        self.queue = self.manager.Queue()

        def drain():
            try:
                while (item := self.queue.get()) is not None:
                    handler(*item)
            except (OSError, EOFError):
                pass  # the queue's process died with a Ctrl-C

        self.drain = threading.Thread(target=drain, daemon=True)
        self.drain.start()

    def reporter(self, name: str) -> _QueueReport:
        return _QueueReport(self.queue, name)

    def shutdown(self):
        self.pool.shutdown(wait=True, cancel_futures=True)
        if self.manager is not None:
            try:
                self.queue.put(None)
            except (OSError, EOFError):
                pass
            self.drain.join(timeout=5)
            self.manager.shutdown()


class _DaskPool:
    """The jobs on a Dask distributed scheduler (``pip install 'baker[dask]'``)."""

    def __init__(self, address: str):
        try:
            from distributed import Client
        except ImportError:
            raise BakerError("--executor dask://...: Dask is not installed; "
                             "pip install 'baker[dask]'") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise BakerError(f"--executor {address}: cannot reach the Dask scheduler "
                             f"({exc}); start one or check the address") from None

        self.topic = f"baker-batch-{uuid.uuid4().hex}"
        self.listening = False

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def as_completed(self, futures):
        from distributed import as_completed

        return as_completed(futures)

    def listen(self, handler) -> None:
        """Call ``handler(name, message)`` for the stage events of the reporters."""
        self.client.subscribe_topic(self.topic, lambda event: handler(*event[1]))
        self.listening = True

    def reporter(self, name: str) -> _TopicReport:
        return _TopicReport(self.topic, name)

    def shutdown(self):
        if self.listening:
            self.client.unsubscribe_topic(self.topic)
        self.client.close()


def _executor(executor: str | None, workers: int):
    if executor in (None, "local"):
        return _LocalPool(workers)
    if executor.startswith(("dask://", "tcp://")):
        return _DaskPool("tcp://" + executor.split("://", 1)[1])
    raise BakerError(f"--executor {executor}: expected 'local' or dask://HOST:PORT")


def _size(path: str) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


def _available_memory_mb() -> float | None:
    """Memory available for new work, MiB (Linux ``MemAvailable``); None elsewhere."""
    try:
        with open("/proc/meminfo") as info:
            for line in info:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None
