"""The clips a command is given: `db create`, `db add` and `experiment` build from the readable ones.

A file that cannot be read (truncated, not motion capture, unreadable) or converted is left out
with its reason, one line each naming the file and, where there is one, the line; the command
then says "built from 11 of 12 files" and exits 0. With --strict the first such file stops the
command (exit 1) before anything is built or written; so does having no readable file at all.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from engine.motion import Motion

#: (file as typed, why in plain words, with the line where known)
LeftOut = tuple[str, str]


def add_strict_option(p) -> None:
    p.add_argument(
        "--strict",
        action="store_true",
        help="refuse to build when any file cannot be read or converted (default: leave it out, say why, "
        "and build from the rest)",
    )


@dataclass(frozen=True)
class Clips:
    """What was read of the files given: clips [(name as typed, Motion)], and each file left out."""

    given: int
    clips: list[tuple[str, Motion]]
    left_out: list[LeftOut]


def why_unreadable(name: str, exc: BaseException) -> str:
    """Why a file could not be read, in plain words, without its name; with the line where known."""
    from avatar.errors import describe
    from engine.bvh.errors import BvhError

    if isinstance(exc, BvhError) and exc.path == name:
        return f"line {exc.line}: {exc.message}" if exc.line is not None else exc.message
    text = describe(exc)
    return text.removeprefix(f"{name}: ")


def left_out_line(prog: str, item: LeftOut) -> str:
    from engine.text import printable

    name, why = item
    return printable(f"{prog}: left out {name}: {why}")


def tell_left_out(prog: str, left_out) -> None:
    """Each file left out, one line on stderr."""
    for item in left_out:
        print(left_out_line(prog, item), file=sys.stderr)


def read_clips(prog: str, files, strict: bool) -> Clips:
    """Read every file. One that cannot be read is left out, and named on stderr with its reason;
    strict: it stops the command instead (InputError). No file readable: InputError."""
    import engine
    from avatar.errors import InputError, describe
    from engine.errors import AvatarError

    files = [str(f) for f in files]
    clips: list[tuple[str, Motion]] = []
    left: list[LeftOut] = []
    last: BaseException | None = None
    for f in files:
        try:
            clips.append((f, engine.load_bvh(f)))
        except (AvatarError, OSError, MemoryError) as exc:
            if strict:
                more = " (--strict: nothing was built)" if len(files) > 1 else ""
                raise InputError(describe(exc) + more) from exc
            left.append((f, why_unreadable(f, exc)))
            last = exc
    if not clips:
        assert last is not None
        if len(files) == 1:
            raise InputError(describe(last)) from last
        tell_left_out(prog, left)
        raise InputError(f"none of the {len(files)} files could be read (each is named above); nothing was built")
    tell_left_out(prog, left)
    return Clips(len(files), clips, left)


T = TypeVar("T")


def build_from(prog: str, read: Clips, strict: bool, build: Callable[[list | None], T]) -> tuple[T, list]:
    """Run build(left_out) on the clips read: an engine build that lists the clips it cannot
    convert in left_out (None when strict: the first one stops it). Returns its result and
    the clips it took; names each clip left out on stderr. When it took none, InputError
    (one file given: that file's reason; more: each named, then the build's own error)."""
    from avatar.errors import InputError
    from engine.graph.database import DatabaseError

    left: list | None = None if strict else []
    try:
        result = build(left)
    except DatabaseError as exc:
        if left and read.given == 1:
            raise InputError(f"{left[0][0]}: {left[0][1]}") from exc
        tell_left_out(prog, left or ())
        raise
    gone = {name for name, _ in left or ()}
    clips = [c for c in read.clips if c[0] not in gone]
    if not clips and left and read.given == 1:
        raise InputError(f"{left[0][0]}: {left[0][1]}")
    tell_left_out(prog, left or ())
    if not clips:
        raise InputError(f"none of the {read.given} files could be used (each is named above); nothing was built")
    return result, clips


def built_from(used: int, given: int) -> str:
    return f"built from {used} of {given} {'file' if given == 1 else 'files'}"
