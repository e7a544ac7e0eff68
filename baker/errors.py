"""Errors that a user can fix.

Every exception raised for bad input derives from :class:`BakerError`; the
command line prints its message on one line and exits non-zero.  Anything
else escaping the library is a bug and keeps its traceback.
"""


#: the end of a message refusing an output folder: how to name another, on the command
#: line and in a batch file
ANOTHER_FOLDER = "with -o (in a batch file, the job's output:)"


class BakerError(Exception):
    """A problem with the user's input or environment, with a one-line message."""


class ConfigError(BakerError):
    """A configuration file or override is invalid."""


class SceneError(BakerError):
    """A scene file cannot be read or holds nothing to bake."""


class UnwrapError(BakerError):
    """The lightmap unwrap (xatlas) failed."""


class BakeCancelled(Exception):
    """The caller's ``cancel`` check asked the bake to stop; nothing was written."""
