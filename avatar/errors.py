"""The command line's errors, and how any error is said to the person at the terminal.

`UsageError` (exit status 2) is a command given wrongly: a bad value, an output that is
also an input. `OutputError` (exit status 1) is an output file that cannot be written,
`InputError` (exit status 1) input files that cannot be used (avatar/clips.py).
`describe(exc)` turns the project's typed errors (engine.errors.AvatarError), OS errors
and memory errors into one line of plain words; avatar/cli.py prints it.
"""

from __future__ import annotations

import errno
import os

from engine.errors import AvatarError
from engine.text import printable


class UsageError(AvatarError, ValueError):
    """The command was given wrongly (exit status 2)."""


class InputError(AvatarError):
    """Input files that cannot be used (exit status 1): the message names them."""


class OutputError(AvatarError):
    """An output file could not be written; names the file as typed, never a temporary name."""

    def __init__(self, path, why: str):
        self.path = str(path)
        self.why = why
        super().__init__(f"cannot write {self.path}: {why}")


_WORDS = {
    errno.ENOENT: "no such file or folder",
    errno.EACCES: "permission denied",
    errno.EPERM: "not permitted",
    errno.EISDIR: "it is a folder, not a file",
    errno.ENOTDIR: "a part of the path is not a folder",
    errno.ENOSPC: "no space left on the disk",
    errno.EROFS: "the file system is read-only",
    errno.ENAMETOOLONG: "the name is too long",
    errno.ELOOP: "too many symbolic links",
    errno.EEXIST: "it already exists",
    errno.EDQUOT: "over the disk quota",
    errno.EFBIG: "the file would be too large",
    errno.EMFILE: "too many open files",
}

_HINTS = {
    errno.ENOENT: "check the name",
    errno.EACCES: "check the file's permissions",
    errno.ENOSPC: "free some space, or write somewhere else",
    errno.EROFS: "write somewhere else",
}


def os_error_words(exc: OSError) -> str:
    """An OSError's reason in plain words (no Python class, no errno number)."""
    words = (_WORDS.get(exc.errno) if exc.errno is not None else None) or (
        exc.strerror or str(exc) or type(exc).__name__
    ).lower()
    return words


def describe(exc: BaseException) -> str:
    """One line for the person: what was wrong, with which file, and what to do."""
    if isinstance(exc, AvatarError):
        text = str(exc)
    elif isinstance(exc, MemoryError):
        text = "not enough memory for this input; try a smaller one (fewer frames, a smaller size)"
    elif isinstance(exc, OSError):
        name = exc.filename if exc.filename is not None else ""
        words = os_error_words(exc)
        hint = _HINTS.get(exc.errno) if exc.errno is not None else None
        text = f"{os.fsdecode(name)}: {words}" if name != "" else words
        if hint:
            text += f" ({hint})"
    else:
        text = str(exc) or type(exc).__name__
    return printable(" ".join(text.split("\n")))
