"""All-or-nothing output: a bake's files appear together or not at all.

A bake writes its files into a fresh *generation* folder,
``OUT/.baker/<key>/<generation>/``, that nobody reads.  The names a user sees,
``OUT/<name>``, are symbolic links through ``OUT/.baker/<key>/current``, itself
a link to the generation in use.  Publishing a new generation is one atomic
rename of that ``current`` link, so whenever the process is killed, the folder
holds either the previous complete result or the new complete result, never a
mix and never a partial file.  The replaced generation and links to files the
new result no longer has are removed after the switch; an unfinished
generation left by a killed bake is removed by a later one.
"""

from __future__ import annotations

import os
import re
import shutil
import time
import uuid
from pathlib import Path

from .errors import BakerError

STORE = ".baker"
#: an unpublished generation older than this was left by a killed bake (exports take seconds)
STALE_SECONDS = 600


class Publication:
    """One result being written: files go to :attr:`folder`, then :meth:`commit`.

    Parameters
    ----------
    out_dir : path-like
        The folder the user named.
    key : str
        Which result in that folder (the scene's stem; a comparison's own key).
    """

    def __init__(self, out_dir: str | Path, key: str):
        self.out = Path(out_dir)
        self.key = key
        self.store = self.out / STORE / key
        self.folder = self.store / f"g-{uuid.uuid4().hex[:12]}"
        self.names: list[str] = []

    def __enter__(self) -> "Publication":
        self.folder.mkdir(parents=True)
        return self

    def __exit__(self, kind, value, traceback) -> None:
        if kind is not None:  # failed or interrupted: the previous result stays as it was
            shutil.rmtree(self.folder, ignore_errors=True)

    def path(self, name: str) -> Path:
        """Where to write file ``name`` of this result."""
        self.names.append(name)
        return self.folder / name

    def commit(self) -> None:
        """Make this generation the visible result, atomically."""
        # checked before the bake started (refuse_foreign_outputs); checked again here
        # because a file may have appeared under an output's name since
        refuse_foreign_outputs(self.out, self.key, [re.escape(n) for n in self.names])
        for name in self.names:
            # links are stable (they go through `current`); make any that are missing
            target = os.path.join(STORE, self.key, "current", name)
            link = self.out / name
            if not (link.is_symlink() and os.readlink(link) == target):
                _replace_with_link(link, target)
        current = self.store / "current"
        previous = os.readlink(current) if current.is_symlink() else None
        _replace_with_link(current, self.folder.name)  # the switch
        self._clean(previous)

    def _clean(self, previous: str | None) -> None:
        # the replaced generation, and leftovers of killed bakes; a generation younger
        # than STALE_SECONDS may be another bake of the same scene still exporting
        now = time.time()
        for old in self.store.iterdir():
            if not old.is_dir() or old.is_symlink() or old == self.folder:
                continue
            if old.name == previous or now - old.stat().st_mtime > STALE_SECONDS:
                shutil.rmtree(old, ignore_errors=True)
        prefix = os.path.join(STORE, self.key, "current", "")
        for link in self.out.iterdir():
            if link.is_symlink() and os.readlink(link).startswith(prefix) and not link.exists():
                link.unlink()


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
        (page counts are not known before the unwrap).

    Raises
    ------
    BakerError
        Naming the first such file: a regular file, a folder, or a link
        that is not baker's, under one of those names.  Above all this
        keeps a bake from replacing its own input scene.
    """
    out = Path(out_dir)
    if not out.is_dir():
        return
    match = re.compile("|".join(f"(?:{p})" for p in patterns))
    for path in sorted(out.iterdir()):
        if match.fullmatch(path.name) and not _owned(path, key):
            what = "a folder" if path.is_dir() and not path.is_symlink() else "a file"
            raise BakerError(f"{path}: {what} baker did not write has the name of an output; "
                             "bake into another folder with -o (baker never replaces files "
                             "it did not write)")


def _owned(path: Path, key: str) -> bool:
    if not path.is_symlink():
        return not os.path.lexists(path)
    return os.readlink(path) == os.path.join(STORE, key, "current", path.name)


def _replace_with_link(path: Path, target: str) -> None:
    """Point ``path`` at ``target`` with one rename (never a moment without ``path``)."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.link")
    os.symlink(target, tmp)
    os.replace(tmp, path)
