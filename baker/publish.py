"""All-or-nothing output in regular files: a result appears whole or not at all.

A result is

* one **switch**, a file under a stable name that names the others (a bake's
  ``<stem>.glb``, a comparison's ``<stem>.compare.json``);
* its **parts**, under names that carry a digest of their content
  (``<stem>.lightmap.0.<digest>.exr``), so a new part never replaces an old one;
* **followers**, stable names replaced right after the switch (a bake's
  ``<stem>.bake.json``).

Every file is first written into a fresh hidden *generation* folder,
``OUT/.baker/<kind>/<key>/g-<12 hex digits>/`` (kind ``bake`` or ``compare``).  :meth:`Publication.commit` then

1. records every new name with its SHA-256 in the store's ``owned.json``,
   the list of files baker published under that key (so whatever a kill
   leaves visible is known to be baker's);
2. renames each part into ``OUT``: nothing visible changes, because its name
   is new (or holds the same bytes already: the same bake writes the same
   bytes);
3. renames the switch over its old file: one atomic step, the moment the new
   result becomes visible; then each follower;
4. removes the files of this key that the new result no longer names (plain
   output names only, and only where they still hold what baker wrote) and
   the generations of killed bakes, and records only the new result.

Whenever the process is killed or interrupted, ``OUT`` therefore holds the old
switch with all its parts or the new switch with all of its parts, never a
partial file; a follower can be one result behind (between the renames of
step 3), and parts of a result whose switch never came stay until the next
commit.  A visible name is baker's when ``owned.json`` lists it with the bytes
it holds; anything else under an output's name is refused
(:func:`refuse_foreign_outputs`).  Each writer holds a lock on its generation
for its life, which the kernel drops at any death, so the next commit tells a
killed bake's generation from one still being written; commits of one key
hold another lock and never interleave.  baker never follows a link in
``OUT/.baker``: a store that is not baker's own layout is refused.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import time
import uuid
from pathlib import Path
from typing import Callable

from .errors import ANOTHER_FOLDER, BakerError

try:
    import fcntl
except ImportError:  # Windows: no advisory locks, so leftovers go by age
    fcntl = None

STORE = ".baker"
#: without locks, an unpublished generation older than this was left by a killed bake
STALE_SECONDS = 600
#: held by the process writing a generation, for its life (the kernel drops it at a kill)
WRITER_LOCK = ".writing"
#: held by the commit of a key, so commits of one key never interleave
COMMIT_LOCK = ".commit"
#: the files baker published under a key: name -> [{digest, size, inode, mtime}] (two
#: while a commit replaces one)
OWNED = "owned.json"
#: hex digits of a part's content digest in its name
DIGEST_DIGITS = 12
#: longest key: its longest output name, <key>.lightmap.<page>.<digest>.exr, must stay
#: within the 255 bytes file systems allow a name
MAX_KEY_BYTES = 255 - len(".lightmap.9999.") - DIGEST_DIGITS - len(".exr")

_GENERATION = re.compile(r"g-[0-9a-f]{12}")
#: the stores' folders under OUT/.baker
KINDS = ("bake", "compare")


def content_name(name: str, digest: str) -> str:
    """``a.lightmap.0.exr`` -> ``a.lightmap.0.<digest>.exr``."""
    stem, dot, suffix = name.rpartition(".")
    return f"{stem}.{digest}.{suffix}" if dot else f"{name}.{digest}"


def content_pattern(name_pattern: str) -> str:
    """The regular expression of :func:`content_name` over names matching ``name_pattern``
    (which must end in an escaped suffix such as ``\\.exr``)."""
    head, sep, suffix = name_pattern.rpartition(r"\.")
    return rf"{head}\.[0-9a-f]{{{DIGEST_DIGITS}}}{sep}{suffix}"


class Publication:
    """One result being written into a hidden generation, then :meth:`commit`.

    Parameters
    ----------
    out_dir : path-like
        The folder the user named.
    key : str
        Which result in that folder (the scene's stem; a comparison's own key).
    patterns : list of str
        Regular expressions of every visible name a result of this key can
        take, the names of earlier versions of baker included: links of
        earlier versions under them are removed at the commit.
    """

    def __init__(self, out_dir: str | Path, key: str, patterns: list[str], kind: str = "bake"):
        check_key(key)
        self.out = Path(out_dir)
        self.key = key
        self.kind = kind
        self.match = _matcher(patterns)
        self.store = store_path(self.out, key, kind)
        self.folder = self.store / f"g-{uuid.uuid4().hex[:12]}"
        self.parts: list[str] = []
        self.stable: list[str] = []  # the switch first, then the followers

    def __enter__(self) -> "Publication":
        _check_store(self.out, self.key, self.kind)
        self.folder.mkdir(parents=True)
        # the lock is taken under another name and renamed into place, so no clean-up
        # ever finds this generation without its writer's lock held
        taking = self.folder / f".{uuid.uuid4().hex[:8]}"
        self._writing = _lock(taking, wait=True)
        os.replace(taking, self.folder / WRITER_LOCK)
        return self

    def __exit__(self, kind, value, traceback) -> None:
        # what is still here was never made visible (a failure, or an interruption,
        # before its rename): the previous result stays as it was
        shutil.rmtree(self.folder, ignore_errors=True)
        os.close(self._writing)

    def part(self, name: str, write: Callable[[Path], None]) -> str:
        """Write a part with ``write(path)``; returns its visible, content-named name."""
        path = self.folder / name
        write(path)
        named = content_name(name, file_sha256(path)[:DIGEST_DIGITS])
        os.replace(path, self.folder / named)
        self.parts.append(named)
        return named

    def path(self, name: str) -> Path:
        """Where to write the stable file ``name``: the switch (the first one asked
        for), or a follower (any later one)."""
        self.stable.append(name)
        return self.folder / name

    def commit(self) -> None:
        """Make this generation the visible result (the switch's rename is the moment)."""
        commit = _lock(self.store / COMMIT_LOCK, wait=True)
        try:
            self._commit()
        finally:
            os.close(commit)

    def _commit(self) -> None:
        names = [*self.parts, *self.stable]
        # checked before the bake started (refuse_foreign_outputs); checked again here
        # because a file may have appeared under an output's name since
        _refuse_foreign(self.out, self.key, self.kind, [re.escape(n) for n in names],
                        locked=True)
        owned = _read_owned(self.store)
        new = {name: [_entry(self.folder / name)] for name in names}
        # before anything becomes visible: a name may then hold the old bytes or the new
        _write_owned(self.store, {**owned, **{n: owned.get(n, []) + e for n, e in new.items()}})
        for name in names:  # parts, the switch, followers
            os.replace(self.folder / name, self.out / name)
        # only plain names of this key's outputs: the record is a file in OUT, and a
        # forged one must not reach any other file
        kept = {}  # what could not be removed stays baker's, for the next commit
        for name, entries in owned.items():
            path = self.out / name
            if (name not in new and self.match.fullmatch(name) and _plain(name)
                    and path.is_file()
                    and not path.is_symlink() and _matches(path, entries)
                    and not _remove(path)):
                kept[name] = entries
        self._clean_leftovers()
        _write_owned(self.store, {**kept, **new})

    def _clean_leftovers(self) -> None:
        # links published by earlier versions of baker (into .baker/<key>/current/)
        legacy = os.path.join(STORE, _legacy_key(self.key, self.kind), "current", "")
        for visible in self.out.iterdir():
            if visible.is_symlink() and self.match.fullmatch(visible.name) \
                    and os.readlink(visible).startswith(legacy):
                _remove(visible)
        old = self.out / STORE / _legacy_key(self.key, self.kind)
        if old.name not in KINDS and old.is_dir() and not old.is_symlink() \
                and (old / "current").is_symlink():
            shutil.rmtree(old, ignore_errors=True)  # removes links inside, never follows them
        for leftover in self.store.iterdir():
            if leftover.is_symlink() or not leftover.is_dir():
                # the record's temporaries of killed commits (commits do not interleave)
                if leftover.name.startswith(f".{OWNED}."):
                    _remove(leftover)
            elif (_GENERATION.fullmatch(leftover.name) and leftover != self.folder
                  and not _writer_alive(leftover)):
                # a killed bake's; one whose writer lives is another bake of this key
                shutil.rmtree(leftover, ignore_errors=True)


def check_key(key: str, source: str | Path | None = None) -> None:
    """Refuse a result key that is not a plain visible name: its files would be hidden,
    and its store (``.baker/<key>``) would be the store of every key (a scene file
    named ``..glb`` has the stem ``.``).  The error names ``source`` (the scene file)
    when given."""
    if not key or key.startswith(".") or "/" in key or "\\" in key:
        raise BakerError(f"{source or repr(key)}: outputs named after it would be hidden "
                         f"files ('{key}.glb'); rename the scene file so that its name does "
                         "not start with '.'")
    if len(key.encode()) > MAX_KEY_BYTES:
        raise BakerError(f"{source or repr(key[:40] + '...')}: the name is too long for its "
                         f"outputs' names (over {MAX_KEY_BYTES} bytes before "
                         "'.lightmap.<page>.<digest>.exr'; file systems allow 255); rename "
                         "the scene file")


def store_path(out: Path, key: str, kind: str = "bake") -> Path:
    """``OUT/.baker/<kind>/<key>``: a bake's and a comparison's results of one stem
    (a scene named ``demo.compare`` and the comparison of ``demo``) never share one."""
    return Path(out) / STORE / kind / key


def _legacy_key(key: str, kind: str) -> str:
    """The store name earlier versions of baker used (``.baker/<key>``)."""
    return key if kind == "bake" else f"{key}.{kind}"


def _matcher(patterns: list[str]) -> re.Pattern:
    """One expression matching any of ``patterns`` (use ``fullmatch``)."""
    return re.compile("|".join(f"(?:{p})" for p in patterns))


def _plain(name: str) -> bool:
    """A name of a file directly in OUT, visible (not ``..``, not a path)."""
    return bool(name) and not name.startswith(".") and "/" not in name and "\\" not in name


def _remove(path: Path) -> bool:
    """Remove a leftover; one that cannot go (in use, immutable) waits for the next
    commit.  Returns whether it went."""
    try:
        path.unlink()
    except OSError:
        return False
    return True


def refuse_foreign_outputs(out_dir: str | Path, key: str, patterns: list[str],
                           kind: str = "bake") -> None:
    """Refuse to publish over a file baker did not write.

    Parameters
    ----------
    out_dir : path-like
        The output folder (it may not exist yet).
    key : str
        The result's key, as given to :class:`Publication`.
    patterns : list of str
        Regular expressions matching the whole names the result may take
        (page counts and digests are not known before the bake).

    Raises
    ------
    BakerError
        Naming the first such file: a regular file, a folder, or a link
        that is not baker's, under one of those names.  Above all this
        keeps a bake from replacing its own input scene.  Also for a key
        :func:`check_key` refuses, and for a store that is not baker's
        layout (:func:`_check_store`).
    """
    _refuse_foreign(out_dir, key, kind, patterns, locked=False)


def _refuse_foreign(out_dir, key: str, kind: str, patterns: list[str], locked: bool) -> None:
    check_key(key)
    out = Path(out_dir)
    if not out.is_dir():
        return
    _check_store(out, key, kind)
    store = store_path(out, key, kind)
    owned = _read_owned(store)
    match = _matcher(patterns)
    for path in sorted(out.iterdir()):
        if not match.fullmatch(path.name) or _owned(path, key, kind, owned):
            continue
        if not locked and (store / COMMIT_LOCK).is_file():
            # another bake of this key may have committed since the record was read:
            # look again under the commit lock
            lock = _lock(store / COMMIT_LOCK, wait=True)
            try:
                return _refuse_foreign(out, key, kind, patterns, locked=True)
            finally:
                os.close(lock)
        what = "a folder" if path.is_dir() and not path.is_symlink() else "a file"
        # a content-named page without a record: most likely a result copied without .baker
        copied = "" if store.is_dir() or not re.search(rf"\.[0-9a-f]{{{DIGEST_DIGITS}}}\.",
                                                       path.name) else (
            "; a result copied without its .baker folder is no longer known as baker's")
        raise BakerError(f"{path}: {what} baker did not write has the name of an output; "
                         f"bake into another folder {ANOTHER_FOLDER}; baker never replaces "
                         f"files it did not write{copied}")


def _check_store(out: Path, key: str, kind: str) -> None:
    """Refuse a store, or a file baker keeps in it, that is a link or not what baker
    makes: baker removes folders in its store and must never follow a link out of
    ``OUT``, nor wait on a pipe."""
    store = store_path(out, key, kind)
    for path in (out / STORE, store.parent, store):
        if path.is_symlink() or (os.path.lexists(path) and not path.is_dir()):
            raise BakerError(f"{path}: baker's store is a link or a file, not the folder "
                             f"baker made; remove it, or bake into another folder "
                             f"{ANOTHER_FOLDER}")
    for path in (store / OWNED, store / COMMIT_LOCK):
        if path.is_symlink() or (os.path.lexists(path) and not path.is_file()):
            raise BakerError(f"{path}: baker's record is a link or not a file; remove it, "
                             f"or bake into another folder {ANOTHER_FOLDER}")


def _owned(path: Path, key: str, kind: str, owned: dict) -> bool:
    """Whether ``path`` is a file baker published under ``key`` (listed in ``owned``
    with the bytes it holds), or a link of an earlier version of baker."""
    if path.is_symlink():
        return os.readlink(path) == os.path.join(STORE, _legacy_key(key, kind), "current",
                                                 path.name)
    if not os.path.lexists(path):
        return True
    return path.is_file() and _matches(path, owned.get(path.name))


def _entry(path: Path) -> dict:
    """What :data:`OWNED` records of a file: its digest, and its size, inode and
    modification time (which let a later check skip the digest)."""
    stat = path.stat()
    return {"sha256": file_sha256(path), "size": stat.st_size, "inode": stat.st_ino,
            "mtime_ns": stat.st_mtime_ns}


def _matches(path: Path, entries) -> bool:
    """Whether ``path`` still holds the bytes one of ``entries`` records (a file
    copied, zipped and unpacked keeps its bytes, not its inode)."""
    if not isinstance(entries, list):
        return False
    try:
        stat = path.stat()
        sized = [e for e in entries if isinstance(e, dict) and e.get("size") == stat.st_size]
        if any((e.get("inode"), e.get("mtime_ns")) == (stat.st_ino, stat.st_mtime_ns)
               for e in sized):
            return True
        return bool(sized) and file_sha256(path) in {e.get("sha256") for e in sized}
    except OSError:
        return False


def _read_owned(store: Path) -> dict:
    """The :data:`OWNED` record of a store ({} when there is none or it is unreadable:
    then nothing there counts as baker's)."""
    try:
        record = json.loads((store / OWNED).read_text())
    except (OSError, ValueError):
        return {}
    files = record.get("files") if isinstance(record, dict) else None
    return files if isinstance(files, dict) else {}


def _write_owned(store: Path, files: dict) -> None:
    temporary = store / f".{OWNED}.{uuid.uuid4().hex[:8]}"
    temporary.write_text(json.dumps({"files": files}, indent=1) + "\n")
    os.replace(temporary, store / OWNED)


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's contents, hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _lock(path: Path, wait: bool = False, create: bool = True) -> int | None:
    """Open ``path`` and lock it exclusively; the descriptor (the lock lives while it is
    open), or None when another process holds it and ``wait`` is False."""
    flags = os.O_RDWR | (os.O_CREAT if create else 0) | getattr(os, "O_NOFOLLOW", 0)
    fd = os.open(path, flags, 0o644)
    if fcntl is None:
        return fd
    try:
        fcntl.flock(fd, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return fd


def _writer_alive(generation: Path) -> bool:
    """Whether the process that writes ``generation`` still runs (it holds its lock).

    A generation without its lock file is one being set up (or one of an earlier
    version of baker): alive while it is younger than :data:`STALE_SECONDS`."""
    try:
        if fcntl is None or not (generation / WRITER_LOCK).is_file():
            return time.time() - generation.stat().st_mtime <= STALE_SECONDS
        fd = _lock(generation / WRITER_LOCK, create=False)
    except OSError:  # removed meanwhile, or a link: leave it
        return True
    if fd is None:
        return True
    os.close(fd)
    return False
