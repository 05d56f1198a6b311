"""Labels on frames: what each frame of a clip is (walk, run, jump...).

Every frame of a clip carries its category: the name of the folder its file is in
(`archive/run/run_09_01.bvh` -> `run`). A sidecar file beside the clip, `NAME.labels.csv`
for `NAME.bvh` (or `NAME.amc`), adds labels of its own to frame ranges:

    start,end,label
    0,45,walk
    40,90,jump

Frames are numbered in the clip's own numbering (its file's frames, from 0), `end` is
exclusive, ranges may overlap, and one frame may carry several labels. Labels are names
(letters, digits, `_`, `-`, `.`, at most MAX_LABEL characters), compared case-folded.
"""

from __future__ import annotations

import csv
import io
import os
import re
from dataclasses import dataclass
from pathlib import Path, PurePath

from engine import limits
from engine.errors import AvatarError

SUFFIX = ".labels.csv"
HEADER = ("start", "end", "label")
MAX_LABEL = 64
MAX_SIDECAR_BYTES = 1 << 20
_NAME = re.compile(r"[a-z0-9][a-z0-9_.\-]*")


class LabelError(AvatarError, ValueError):
    """A sidecar that cannot be read: the file, its line and what to write instead."""


@dataclass(frozen=True)
class LabelRange:
    """Frames start .. end - 1 of a clip (its own numbering) carry `label`."""

    start: int
    end: int
    label: str


def category(name: str | os.PathLike[str]) -> str:
    """A clip's category: the folder its file sits in (segments `name#k` count as the file);
    '' when the name has no folder."""
    parent = PurePath(str(name).split("#")[0]).parent.name
    return normalize(parent) if parent and _NAME.fullmatch(normalize(parent)) else ""


def normalize(label: str) -> str:
    return label.strip().casefold()


def check_label(label: str, where: str = "") -> str:
    """The label in its stored form; LabelError naming `where` when it is not a usable name."""
    n = normalize(label)
    if not _NAME.fullmatch(n) or len(n) > MAX_LABEL:
        shown = label[:40].encode("unicode_escape").decode("ascii")
        raise LabelError(
            f"{where}label {shown!r} is not a name: use letters, digits, '_', '-' or '.' "
            f"(at most {MAX_LABEL} characters), e.g. jump"
        )
    return n


def sidecar_path(clip: str | os.PathLike[str]) -> Path:
    """Where the sidecar of a clip file is: NAME.labels.csv beside NAME.bvh."""
    p = Path(clip)
    return p.with_name(p.stem + SUFFIX)


def is_sidecar(path: str | os.PathLike[str]) -> bool:
    return str(path).endswith(SUFFIX)


def parse_sidecar(text: str, path: str | os.PathLike[str] = "labels.csv") -> tuple[LabelRange, ...]:
    """The ranges of a sidecar's text; LabelError with file:line for anything else."""
    where = os.fspath(path)
    rows = list(csv.reader(io.StringIO(text.lstrip("\ufeff"))))
    rows = [(n, r) for n, r in enumerate(rows, 1) if any(c.strip() for c in r)]
    if not rows or tuple(c.strip().casefold() for c in rows[0][1]) != HEADER:
        raise LabelError(f"{where}:1: the first line must be the header start,end,label")
    out = []
    for n, r in rows[1:]:
        if len(r) != 3:
            raise LabelError(f"{where}:{n}: write three values, start,end,label (e.g. 0,45,walk)")
        try:
            a, b = int(r[0]), int(r[1])
        except ValueError:
            raise LabelError(f"{where}:{n}: start and end are whole frame numbers (e.g. 0,45,walk)") from None
        if not 0 <= a < b:
            raise LabelError(f"{where}:{n}: a range needs 0 <= start < end (end is exclusive), not {a},{b}")
        out.append(LabelRange(a, b, check_label(r[2], f"{where}:{n}: ")))
    return tuple(out)


def read_sidecar(path: str | os.PathLike[str]) -> tuple[LabelRange, ...]:
    """A sidecar file's ranges (LabelError for a bad one; OSError when unreadable)."""
    with limits.open_regular(path, "labels file") as fh:
        data = fh.read(MAX_SIDECAR_BYTES + 1)
    if len(data) > MAX_SIDECAR_BYTES:
        raise LabelError(f"{os.fspath(path)}: a labels file may be at most {MAX_SIDECAR_BYTES:,} bytes")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise LabelError(f"{os.fspath(path)}: not UTF-8 text (a labels file is CSV: start,end,label)") from None
    return parse_sidecar(text, path)


def clip_ranges(clip: str | os.PathLike[str]) -> tuple[LabelRange, ...]:
    """The sidecar ranges of a clip file (none when it has no sidecar)."""
    p = sidecar_path(clip)
    return read_sidecar(p) if p.is_file() else ()
