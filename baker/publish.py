"""All-or-nothing output in regular files: a result appears whole or not at all.

A result is

* one **switch**, a file under a stable name that names the others (a bake's
  ``<stem>.glb``, a comparison's ``<stem>.compare.json``);
* its **parts**, under names that carry a digest of their content
  (``<stem>.lightmap.0.<digest>.exr``), so a new part never replaces an old one;
* **followers**, stable names replaced right after the switch (a bake's
  ``<stem>.bake.json``).

Every file is first written into a fresh hidden *generation* folder,
``OUT/.baker/<key>/<generation>/``.  :meth:`Publication.commit` then

1. links each part into ``OUT`` under its digest name: nothing visible
   changes, because that name is new (or holds the same bytes already: the
   same bake writes the same bytes);
2. links the switch beside its name and renames it over the old one: one
   atomic step, the moment the new result becomes visible;
3. does the same for each follower;
4. removes the parts the new result no longer names, the generation it
   replaced and generations whose writer is gone (killed bakes: each writer
   holds a lock on its generation for its life, which the kernel drops at a
   kill; commits of one key hold another, so they never interleave).

Whenever the process is killed, ``OUT`` therefore holds the old switch with
all its parts or the new switch with all of its parts, never a partial file;
only a follower can be one result behind, between steps 2 and 3.  The visible
files are regular files: hard links to the generation's (copies on a file
system without hard links), so pipelines can copy, zip and commit them.  A
visible name is baker's when it is the same file as (or, for copies, has the
same bytes as) that name in one of the key's generations; anything else
under an output's name is refused (:func:`refuse_foreign_outputs`).
Leftovers of a killed bake are removed by the next commit of the same key.
"""

from __future__ import annotations

import filecmp
import hashlib
import os
import re
import shutil
import time
import uuid
from pathlib import Path
from typing import Callable

from .errors import BakerError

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
#: hex digits of a part's content digest in its name
DIGEST_DIGITS = 12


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
        take: names of its parts that match them and are no longer used are
        removed at the commit.
    """

    def __init__(self, out_dir: str | Path, key: str, patterns: list[str]):
        check_key(key)
        self.out = Path(out_dir)
        self.key = key
        self.patterns = patterns
        self.store = self.out / STORE / key
        self.folder = self.store / f"g-{uuid.uuid4().hex[:12]}"
        self.parts: list[str] = []
        self.stable: list[str] = []  # the switch first, then the followers

    def __enter__(self) -> "Publication":
        self.folder.mkdir(parents=True)
        self._writing = _lock(self.folder / WRITER_LOCK)
        return self

    def __exit__(self, kind, value, traceback) -> None:
        if kind is not None:  # failed or interrupted: the previous result stays as it was
            shutil.rmtree(self.folder, ignore_errors=True)
        os.close(self._writing)

    def part(self, name: str, write: Callable[[Path], None]) -> str:
        """Write a part with ``write(path)``; returns its visible, content-named name."""
        path = self.folder / name
        write(path)
        digest = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
        named = content_name(name, digest.hexdigest()[:DIGEST_DIGITS])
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
        refuse_foreign_outputs(self.out, self.key, [re.escape(n) for n in names])
        # parts first: a part's name is new, or already holds the same bytes (an
        # unchanged page), so nothing visible changes until the switch
        for name in names:
            temporary = self.out / f".{name}.{uuid.uuid4().hex[:8]}.tmp"
            _link_or_copy(self.folder / name, temporary)
            os.replace(temporary, self.out / name)
        current = self.store / "current"
        previous = os.readlink(current) if current.is_symlink() else None
        link = self.store / f".current.{uuid.uuid4().hex[:8]}"
        os.symlink(self.folder.name, link)
        os.replace(link, current)  # the hidden record of the last result
        self._clean(previous, set(names))

    def _clean(self, previous: str | None, names: set[str]) -> None:
        # generations to remove: the one replaced, and those whose writer is gone (a
        # killed bake's); one whose writer lives is another bake of this key, exporting
        done = [g for g in self.store.iterdir() if g.is_dir() and not g.is_symlink()
                and g != self.folder and (g.name == previous or not _writer_alive(g))]
        match = re.compile("|".join(f"(?:{p})" for p in self.patterns))
        legacy = os.path.join(STORE, self.key, "current", "")
        for visible in self.out.iterdir():
            if visible.name in names or not match.fullmatch(visible.name):
                continue
            if visible.is_symlink():  # earlier versions of baker linked their outputs
                if os.readlink(visible).startswith(legacy):
                    visible.unlink()
            elif any(_same(visible, g / visible.name) for g in done):
                visible.unlink()
        for generation in done:
            shutil.rmtree(generation, ignore_errors=True)
        # temporaries of killed commits (.<name>.<8 hex>.tmp): commits of this key do
        # not interleave, so any there now is a leftover
        for temporary in self.out.glob(".*.tmp"):
            name = temporary.name[1:-13]
            if match.fullmatch(name) or name in names:
                temporary.unlink()


def _lock(path: Path, wait: bool = False) -> int | None:
    """Open ``path`` and lock it exclusively; the descriptor (the lock lives while it is
    open), or None when another process holds it and ``wait`` is False."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    if fcntl is None:
        return fd
    try:
        fcntl.flock(fd, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return fd


def _writer_alive(generation: Path) -> bool:
    """Whether the process that writes ``generation`` still runs (it holds its lock)."""
    if fcntl is None:
        return time.time() - generation.stat().st_mtime <= STALE_SECONDS
    try:
        fd = _lock(generation / WRITER_LOCK)
    except OSError:  # removed meanwhile, or unreadable: leave it
        return True
    if fd is None:
        return True
    os.close(fd)
    return False


def check_key(key: str, source: str | Path | None = None) -> None:
    """Refuse a result key that is not a plain visible name: its files would be hidden,
    and its store (``.baker/<key>``) would be the store of every key (a scene file
    named ``..glb`` has the stem ``.``).  The error names ``source`` (the scene file)
    when given."""
    if not key or key.startswith(".") or "/" in key or "\\" in key:
        raise BakerError(f"{source or repr(key)}: outputs named after it would be hidden "
                         f"files ('{key}.glb'); rename the scene file so that its name does "
                         "not start with '.'")


def refuse_foreign_outputs(out_dir: str | Path, key: str, patterns: list[str]) -> None:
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
        :func:`check_key` refuses.
    """
    check_key(key)
    out = Path(out_dir)
    if not out.is_dir():
        return
    match = re.compile("|".join(f"(?:{p})" for p in patterns))
    for path in sorted(out.iterdir()):
        if match.fullmatch(path.name) and not _owned(path, out / STORE / key):
            what = "a folder" if path.is_dir() and not path.is_symlink() else "a file"
            raise BakerError(f"{path}: {what} baker did not write has the name of an output; "
                             "bake into another folder with -o (baker never replaces files "
                             "it did not write)")


def _owned(path: Path, store: Path) -> bool:
    """Whether ``path`` is a result file of the key whose generations are in ``store``."""
    if path.is_symlink():  # as earlier versions of baker published
        return os.readlink(path) == os.path.join(STORE, store.name, "current", path.name)
    if not os.path.lexists(path):
        return True
    if not path.is_file() or not store.is_dir():
        return False
    return any(_same(path, g / path.name) for g in store.iterdir()
               if g.is_dir() and not g.is_symlink())


def _same(visible: Path, stored: Path) -> bool:
    """Whether ``visible`` is ``stored`` (a hard link) or, for a copy, has its bytes."""
    try:
        if os.path.samefile(visible, stored):
            return True
        return (visible.stat().st_size == stored.stat().st_size
                and filecmp.cmp(visible, stored, shallow=False))
    except OSError:
        return False


def _link_or_copy(source: Path, target: Path) -> None:
    """Hard-link ``source`` as the new name ``target``, or copy it where the file
    system has no hard links."""
    try:
        os.link(source, target)
    except OSError:
        if os.path.lexists(target):
            raise
        shutil.copyfile(source, target)
