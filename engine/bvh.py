"""BVH text <-> Motion.

The reader is strict about structure and tolerant of what real files do
(docs/bvh.md lists both). Every problem in the input becomes a ``BvhError``
naming the file and line; nothing else escapes from ``load_bvh``/``parse_bvh``.
The motion rows go through one C-level call (``np.loadtxt``, correctly rounded
like ``float``) and checks that cost nothing when the file is well formed; the
slow line-by-line scan runs only to say where a broken file is broken.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass

import numpy as np

from . import quat
from .motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion

MAX_JOINTS = 4096
MAX_DEPTH = 256
MAX_NAME = 256  # characters in a joint name
MAX_CHANNELS_PER_JOINT = 6
MAX_BYTES = 1 << 30  # 1 GiB of text
MAX_COORDINATE = 1e12  # |OFFSET| and |position channel| beyond this is not a skeleton
VALID_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS
_CANON_CHANNEL = {c.lower(): c for c in VALID_CHANNELS}
# What a number in a BVH file may look like (float() alone would also take '1_0', 'infinity', '١٢').
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NOT_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_MOTION_LINE = re.compile(r"^[ \t\f\v]*MOTION\b[^\n]*", re.IGNORECASE | re.MULTILINE)
_FRAMES = re.compile(r"\s*Frames\s*:?\s*(\S*)\s*", re.IGNORECASE)
_FRAME_TIME = re.compile(r"\s*Frame\s*Time\s*:?\s*(\S*)\s*", re.IGNORECASE)
_UNWRITABLE = re.compile(r"[{}\x00-\x08\x0a-\x1f\x7f\x85\u2028\u2029]")
_NON_SPACE = re.compile(r"\S")
_HALF_DEGREE = math.pi / 360.0  # degrees -> half-angle radians (bit-for-bit deg2rad / 2)


class BvhError(ValueError):
    """A BVH file that cannot be read, with the file and (1-based) line."""

    def __init__(self, path: str | os.PathLike | None, line: int | None, message: str):
        self.path = None if path is None else os.fspath(path)
        self.line = line
        self.message = message
        where = self.path or "<bvh>"
        if line is not None:
            where += f":{line}"
        super().__init__(f"{where}: {message}")


@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    offset: tuple[float, float, float] | None = None
    channels: tuple[str, ...] | None = None


# --------------------------------------------------------------------------- reading


def load_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file. Raises BvhError (file and line) for anything unreadable."""
    try:
        size = os.path.getsize(path)
        if size > MAX_BYTES:
            raise BvhError(path, None, f"file is {size} bytes; the limit is {MAX_BYTES}")
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise BvhError(path, None, f"cannot read file: {exc.strerror or exc}") from None
    return parse_bvh(data, path=path)


def parse_bvh(data: bytes | str, path: str | os.PathLike | None = None) -> Motion:
    """Parse BVH text (bytes or str). `path` is used in messages only."""
    try:
        return _parse(data, path)
    except BvhError:
        raise
    except (RecursionError, IndexError, KeyError, ValueError, TypeError, OverflowError, AssertionError) as exc:
        # A safety net: an internal assumption failed on strange input (tests keep it unused).
        raise BvhError(path, None, f"could not read this file ({type(exc).__name__}: {exc})") from exc


def _decode(data: bytes | str, path) -> tuple[str, list[str]]:
    notes: list[str] = []
    if isinstance(data, str):
        text = data[1:] if data.startswith("\ufeff") else data
    else:
        if len(data) > MAX_BYTES:
            raise BvhError(path, None, f"file is {len(data)} bytes; the limit is {MAX_BYTES}")
        if data.startswith(b"\xef\xbb\xbf"):
            data = data[3:]
        elif data.startswith((b"\xff\xfe", b"\xfe\xff")):  # UTF-16 with its byte-order mark
            try:
                data = data.decode("utf-16").encode("utf-8")
            except UnicodeDecodeError:
                raise BvhError(path, None, "the file starts like UTF-16 text but is not") from None
            notes.append("the file is UTF-16 text")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = data.count(b"\n", 0, exc.start) + 1
            notes.append(f"line {line}: the file is not UTF-8; read it as Latin-1")
            text = data.decode("latin-1")  # every byte is a character: names stay distinct
    if len(text) > MAX_BYTES:
        raise BvhError(path, None, f"text is {len(text)} characters; the limit is {MAX_BYTES}")
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    if "\x00" in text:
        raise BvhError(path, text.count("\n", 0, text.index("\x00")) + 1, "NUL byte: this is a binary file, not BVH text")
    return text, notes


def _number(tok: str, path, line: int, what: str) -> float:
    if not _NUMBER.fullmatch(tok):
        if _NOT_FINITE.fullmatch(tok):
            raise BvhError(path, line, f"{what}: {tok!r} is not a finite number")
        raise BvhError(path, line, f"{what}: expected a number, found {tok[:40]!r}")
    v = float(tok)
    if not math.isfinite(v):
        raise BvhError(path, line, f"{what}: {tok[:40]!r} is too large to be a number")
    return v


class _Hierarchy:
    """The HIERARCHY section, read line by line into joints and End Sites."""

    def __init__(self, path):
        self.path = path
        self.joints: list[_Joint] = []
        self.ends: list[tuple[int, tuple[float, float, float]]] = []
        self.names: dict[str, int] = {}
        self.stack: list[list] = []  # open blocks: ["joint", index] or ["end", parent, offset, line]
        self.pending: list | None = None  # a ROOT/JOINT/End Site waiting for its "{"
        self.seen_hierarchy = False

    def error(self, line, message):
        return BvhError(self.path, line, message)

    def open_block(self, block, line):
        if len(self.stack) >= MAX_DEPTH:
            raise self.error(line, f"the hierarchy is nested deeper than {MAX_DEPTH} levels")
        self.stack.append(block)

    def feed(self, lineno: int, s: str) -> None:
        parts = s.split(None, 1)
        head, rest = parts[0], (parts[1].strip() if len(parts) > 1 else "")
        hu = head.upper()
        if not self.seen_hierarchy:
            if hu != "HIERARCHY":
                raise self.error(lineno, "not a BVH file: it must start with the word HIERARCHY")
            if rest:
                raise self.error(lineno, f"unexpected text after HIERARCHY: {rest[:40]!r}")
            self.seen_hierarchy = True
        elif hu in ("ROOT", "JOINT"):
            self.start_joint(lineno, head, hu, rest)
        elif hu == "END":
            self.start_end_site(lineno, s, rest)
        else:
            self.tokens(lineno, s.split())

    def start_joint(self, lineno, head, hu, name):
        if self.pending is not None:
            raise self.error(lineno, f"expected '{{' before {head}")
        opens = name.endswith("{")
        if opens:
            name = name[:-1].rstrip()
        if not name:
            raise self.error(lineno, f"{head} without a name")
        if len(name) > MAX_NAME:
            raise self.error(lineno, f"joint name is {len(name)} characters long; the limit is {MAX_NAME}")
        if any(c in name for c in "{}"):
            raise self.error(lineno, f"joint name {name[:40]!r} contains a brace")
        if hu == "ROOT":
            if self.joints:
                raise self.error(lineno, "a second ROOT: only one skeleton per file is supported")
            parent = -1
        else:
            if not self.joints:
                raise self.error(lineno, "JOINT before the ROOT")
            if not self.stack or self.stack[-1][0] != "joint":
                raise self.error(lineno, "JOINT outside of a parent joint's braces")
            parent = self.stack[-1][1]
        if name in self.names:
            raise self.error(lineno, f"duplicate joint name {name!r} (first at line {self.joints[self.names[name]].line})")
        if len(self.joints) >= MAX_JOINTS:
            raise self.error(lineno, f"more than {MAX_JOINTS} joints")
        self.names[name] = len(self.joints)
        self.joints.append(_Joint(name, parent, lineno))
        self.pending = ["joint", len(self.joints) - 1]
        if opens:
            self.open_block(self.pending, lineno)
            self.pending = None

    def start_end_site(self, lineno, s, rest):
        words = rest.split()
        if not words or words[0].upper() not in ("SITE", "SITE{"):
            raise self.error(lineno, f"expected 'End Site', found {s[:40]!r}")
        if self.pending is not None:
            raise self.error(lineno, "expected '{' before End Site")
        if not self.stack or self.stack[-1][0] != "joint":
            raise self.error(lineno, "End Site outside of a joint")
        self.pending = ["end", self.stack[-1][1], None, lineno]
        more = (["{"] if words[0].upper() == "SITE{" else []) + words[1:]
        if more:
            self.tokens(lineno, more)  # "End Site { OFFSET 0 1 0 }" on one line

    def tokens(self, lineno: int, toks: list[str]) -> None:
        """Braces, OFFSET and CHANNELS; a line may hold several."""
        k = 0
        while k < len(toks):
            t = toks[k]
            tu = t.upper()
            if self.pending is not None and t != "{":
                raise self.error(lineno, f"expected '{{' after the line above, found {t[:40]!r}")
            if t == "{":
                if self.pending is None:
                    raise self.error(lineno, "unbalanced braces: '{' that opens nothing")
                self.open_block(self.pending, lineno)
                self.pending = None
                k += 1
            elif t == "}":
                self.close_block(lineno)
                k += 1
            elif tu == "OFFSET":
                k = self.offset(lineno, toks, k)
            elif tu == "CHANNELS":
                k = self.channels(lineno, toks, k)
            elif not self.joints:
                raise self.error(lineno, f"expected ROOT, found {t[:40]!r}")
            elif not self.stack:
                hint = " (is the MOTION line missing?)" if _NUMBER.fullmatch(t) or t.upper().startswith("FRAME") else ""
                raise self.error(lineno, f"expected MOTION after the hierarchy, found {t[:40]!r}{hint}")
            else:
                raise self.error(lineno, f"unexpected {t[:40]!r} in the hierarchy")

    def close_block(self, lineno):
        if self.pending is not None:
            raise self.error(lineno, "'}' before the '{' of the joint above")
        if not self.stack:
            raise self.error(lineno, "unbalanced braces: '}' without a matching '{'")
        top = self.stack.pop()
        if top[0] == "end":
            if top[2] is None:
                raise self.error(lineno, "End Site without an OFFSET")
            self.ends.append((top[1], top[2]))
            return
        jt = self.joints[top[1]]
        if jt.offset is None:
            raise self.error(jt.line, f"joint {jt.name!r} has no OFFSET")
        if jt.channels is None:
            jt.channels = ()

    def offset(self, lineno, toks, k):
        if not self.stack:
            raise self.error(lineno, "OFFSET outside of a joint")
        vals = toks[k + 1 : k + 4]
        if len(vals) < 3:
            raise self.error(lineno, f"OFFSET needs 3 numbers, found {len(vals)}")
        off = tuple(_number(v, self.path, lineno, "OFFSET") for v in vals)
        if max(abs(v) for v in off) > MAX_COORDINATE:
            raise self.error(lineno, f"OFFSET {vals} is absurdly large (limit {MAX_COORDINATE:g})")
        if k + 4 < len(toks) and _NUMBER.fullmatch(toks[k + 4]):
            raise self.error(lineno, "OFFSET has more than 3 numbers")
        top = self.stack[-1]
        if top[0] == "end":
            if top[2] is not None:
                raise self.error(lineno, "second OFFSET in an End Site")
            top[2] = off
        else:
            jt = self.joints[top[1]]
            if jt.offset is not None:
                raise self.error(lineno, f"second OFFSET for joint {jt.name!r}")
            jt.offset = off
        return k + 4

    def channels(self, lineno, toks, k):
        if not self.stack or self.stack[-1][0] != "joint":
            raise self.error(lineno, "CHANNELS outside of a joint")
        jt = self.joints[self.stack[-1][1]]
        if jt.channels is not None:
            raise self.error(lineno, f"second CHANNELS line for joint {jt.name!r}")
        if k + 1 >= len(toks):
            raise self.error(lineno, "CHANNELS needs a count")
        if not toks[k + 1].isdigit() or not toks[k + 1].isascii():
            raise self.error(lineno, f"CHANNELS count must be a whole number, found {toks[k + 1][:20]!r}")
        count = int(toks[k + 1])
        names = []
        k += 2
        while k < len(toks) and toks[k] not in ("{", "}") and toks[k].upper() not in ("OFFSET", "CHANNELS"):
            names.append(toks[k])
            k += 1
        if len(names) != count:
            raise self.error(lineno, f"CHANNELS says {count} but lists {len(names)} channel names")
        if count > MAX_CHANNELS_PER_JOINT:
            raise self.error(lineno, f"CHANNELS count {count} is more than {MAX_CHANNELS_PER_JOINT}")
        chans: list[str] = []
        for c in names:
            cc = _CANON_CHANNEL.get(c.lower())
            if cc is None:
                raise self.error(lineno, f"unknown channel {c[:30]!r} (expected Xposition ... Zrotation)")
            if cc in chans:
                raise self.error(lineno, f"channel {cc} listed twice")
            chans.append(cc)
        nrot = sum(c in ROTATION_CHANNELS for c in chans)
        if nrot not in (0, 3):
            raise self.error(lineno, f"joint {jt.name!r} has {nrot} rotation channel(s); a joint needs all 3 or none")
        jt.channels = tuple(chans)
        return k

    def finish(self, lineno: int, at_motion: bool) -> None:
        if not self.seen_hierarchy:
            raise self.error(lineno, "not a BVH file: no HIERARCHY")
        if self.pending is not None or self.stack:
            n = len(self.stack) + (self.pending is not None)
            where = "MOTION reached" if at_motion else "the file ends"
            raise self.error(lineno, f"unbalanced braces: {where} with {n} joint(s) still open (missing '}}')")
        if not self.joints:
            raise self.error(lineno, "the hierarchy has no ROOT joint")
        if not at_motion:
            raise self.error(lineno, "no MOTION section after the hierarchy")


def _header_line(rest: str, pos: int, lineno: int) -> tuple[str | None, int, int, int]:
    """The next non-blank line of `rest` from `pos`: (line, its number, next pos, next number)."""
    while pos < len(rest):
        nxt = rest.find("\n", pos)
        end = len(rest) if nxt < 0 else nxt
        line = rest[pos:end]
        here = lineno
        pos, lineno = end + 1, lineno + 1
        if line.strip():
            return line, here, pos, lineno
    return None, lineno, pos, lineno


def _motion_header(rest: str, lineno: int, path) -> tuple[int, int, float, int, int]:
    """Frames and Frame Time. Returns (declared frames, its line, frame time, body pos, body line)."""
    found: dict[str, tuple[str, int]] = {}
    pos = 0
    for _ in range(2):
        line, at, pos, lineno = _header_line(rest, pos, lineno)
        if line is None:
            missing = "Frames:" if "Frames" not in found else "Frame Time:"
            raise BvhError(path, at, f"the MOTION section has no '{missing}' line")
        for key, rx in (("Frame Time", _FRAME_TIME), ("Frames", _FRAMES)):
            m = rx.fullmatch(line)
            if m and key not in found:
                if not m.group(1):
                    raise BvhError(path, at, f"'{key}:' has no value")
                found[key] = (m.group(1), at)
                break
        else:
            want = "Frames:" if "Frames" not in found else "Frame Time:"
            raise BvhError(path, at, f"expected '{want}' after MOTION, found {line.strip()[:40]!r}")
    ftok, fl = found["Frames"]
    if ftok.isascii() and ftok.lstrip("+-").isdigit() and len(ftok) < 40:
        declared = int(ftok)
    else:
        declared = _number(ftok, path, fl, "Frames")
        if declared != int(declared):
            raise BvhError(path, fl, f"Frames: expected a whole number, found {ftok[:30]!r}")
    ttok, tl = found["Frame Time"]
    frame_time = _number(ttok, path, tl, "Frame Time")
    if not frame_time > 0:
        raise BvhError(path, tl, f"Frame Time must be positive, found {ttok[:30]!r}")
    return int(declared), fl, frame_time, pos, lineno


def _parse_numbers(body: str, C: int, path, first_line: int) -> np.ndarray:
    """The motion rows as an (F, C) float array; strict about shape and values."""
    if not _NON_SPACE.search(body):  # (and loadtxt never warns "input contained no data")
        raise BvhError(path, first_line, "no frames of motion data")
    try:
        vals = np.loadtxt(body.split("\n"), dtype=float, comments=None, ndmin=2, quotechar=None)
    except ValueError:
        vals = None
    if vals is None or vals.shape[1] != C or not np.isfinite(vals).all():
        _diagnose_rows(body, C, path, first_line)
        raise BvhError(path, first_line, "motion data could not be read as numbers")  # pragma: no cover
    return vals


def _diagnose_rows(body: str, C: int, path, first_line: int) -> None:
    """Raise the BvhError that says where the motion rows are broken."""
    for r, line in enumerate(body.split("\n")):
        toks = line.split()
        if not toks:
            continue
        for tok in toks:
            _number(tok, path, first_line + r, "motion data")
        if len(toks) != C:
            what = "truncated" if len(toks) < C else "too long"
            raise BvhError(path, first_line + r, f"motion row is {what}: {len(toks)} values, but the hierarchy has {C} channels")


def _parse(data: bytes | str, path) -> Motion:
    text, notes = _decode(data, path)
    if not text.strip():
        raise BvhError(path, 1, "empty file")
    m = _MOTION_LINE.search(text)
    head = text[: len(text) if m is None else m.start()]
    h = _Hierarchy(path)
    last = 1
    for lineno, raw in enumerate(head.split("\n"), 1):
        s = raw.strip()
        if s:
            h.feed(lineno, s)
            last = lineno
    if m is None:
        h.finish(last, at_motion=False)
    mline = head.count("\n") + 1
    h.finish(mline, at_motion=True)
    if m.group().strip().upper() != "MOTION":
        raise BvhError(path, mline, f"unexpected text after MOTION: {m.group().strip()[6:46]!r}")
    rest = text[m.end() + 1 :]
    declared, fl, frame_time, pos, body_line = _motion_header(rest, mline + 1, path)
    joints = h.joints
    chan_start = np.cumsum([0] + [len(j.channels) for j in joints])
    C = int(chan_start[-1])
    if C == 0:
        raise BvhError(path, joints[0].line, "the hierarchy declares no channels")
    values = _parse_numbers(rest[pos:], C, path, body_line)
    F = values.shape[0]
    if declared != F:
        notes.append(f"line {fl}: Frames says {declared} but the file has {F} rows; using {F}")
    return _build_motion(joints, h.ends, values, chan_start, frame_time, notes, path, body_line)


def _build_motion(joints, ends, values, chan_start, frame_time, notes, path, body_line) -> Motion:
    J = len(joints)
    F = values.shape[0]
    parents = np.array([j.parent for j in joints], dtype=np.int64)
    offsets = np.array([j.offset for j in joints], dtype=float)
    channels = [j.channels for j in joints]

    # rotations: one closed-form call per Euler order, written in place when one order covers all
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    for j, ch in enumerate(channels):
        rc = [k for k, c in enumerate(ch) if c in ROTATION_CHANNELS]
        if rc:
            js, cols = by_order.setdefault("".join(ch[k][0] for k in rc), ([], []))
            js.append(j)
            cols.append([chan_start[j] + k for k in rc])
    rotations = np.empty((F, J, 4))
    if len(by_order) == 1 and len(next(iter(by_order.values()))[0]) == J:
        order, (js, cols) = next(iter(by_order.items()))
        half = values[:, np.array(cols)]
        half *= _HALF_DEGREE
        quat.from_half_euler(half, order, out=rotations)
    else:
        rotations[...] = (1.0, 0.0, 0.0, 0.0)
        for order, (js, cols) in by_order.items():
            half = values[:, np.array(cols)]
            half *= _HALF_DEGREE
            rotations[:, js] = quat.from_half_euler(half, order)

    # position channels: per joint, (column, axis) pairs
    pos_cols: dict[int, list[tuple[int, int]]] = {}
    for j, ch in enumerate(channels):
        pc = [(int(chan_start[j]) + k, "XYZ".index(c[0])) for k, c in enumerate(ch) if c in POSITION_CHANNELS]
        if pc:
            pos_cols[j] = pc
    if pos_cols:
        cols = [c for pc in pos_cols.values() for c, _ in pc]
        big = np.abs(values[:, cols]).max(axis=1) > MAX_COORDINATE
        if big.any():
            raise BvhError(path, body_line + int(np.argmax(big)), f"a position channel is absurdly large (limit {MAX_COORDINATE:g})")
    absolute = _decide_absolute(pos_cols, values, offsets, notes)
    root = np.empty((F, 3))
    root[:] = offsets[0]
    local: dict[int, np.ndarray] = {}
    for j, pc in pos_cols.items():
        t = root if j == 0 else np.broadcast_to(offsets[j], (F, 3)).copy()
        for col, axis in pc:
            t[:, axis] = values[:, col]
            if not absolute:
                t[:, axis] += offsets[j, axis]
        local[j] = t
    translations = None
    moving = [j for j, t in local.items() if j != 0 and np.ptp(t, axis=0).max() > 0.0]
    if moving:
        translations = np.broadcast_to(offsets, (F, J, 3)).copy()
        for j, t in local.items():
            translations[:, j] = t
    else:
        for j, t in local.items():
            if j != 0:
                offsets[j] = t[0]
    if 0 in pos_cols and absolute:
        offsets[0] = root[0]
    return Motion(
        names=[j.name for j in joints],
        parents=parents,
        offsets=offsets,
        channels=channels,
        rotations=rotations,
        root=root,
        frame_time=frame_time,
        end_parents=np.array([e[0] for e in ends], dtype=np.int64),
        end_offsets=np.array([e[1] for e in ends], dtype=float).reshape(-1, 3),
        translations=translations,
        warnings=tuple(notes),
    )


def _decide_absolute(pos_cols, values, offsets, notes) -> bool:
    """Do position channels hold absolute local offsets, or amounts added to OFFSET?

    Decided once per file from frame 0, over every joint with position channels
    (the root included): a joint whose frame-0 values equal its non-zero OFFSET
    votes absolute, one whose values are zero votes additive; a joint with a zero
    OFFSET says nothing (both readings agree). The majority wins, ties go to
    absolute, and a split or a file where no joint matches either gets a warning.
    """
    if not pos_cols:
        return False
    tol = 1e-4 * max(1e-9, float(np.abs(offsets).max()))
    votes_abs = votes_add = closer_abs = closer_add = 0
    for j, pc in pos_cols.items():
        off = offsets[j, [axis for _, axis in pc]]
        p0 = values[0, [col for col, _ in pc]]
        if np.abs(off).max() <= tol:
            continue
        d_abs = np.abs(p0 - off).max()
        d_add = np.abs(p0).max()
        if d_abs <= tol:
            votes_abs += 1
        elif d_add <= tol:
            votes_add += 1
        elif d_abs < d_add:
            closer_abs += 1
        else:
            closer_add += 1
    if votes_abs or votes_add:
        choice = votes_abs >= votes_add
        if votes_abs and votes_add:
            notes.append(
                f"position channels: at frame 0, {votes_abs} joint(s) equal their OFFSET (absolute) and {votes_add} are zero "
                f"(added to OFFSET); reading all as {'absolute' if choice else 'added to OFFSET'}"
            )
        return choice
    if closer_abs or closer_add:
        choice = closer_abs >= closer_add
        notes.append(
            "position channels: at frame 0 they match neither OFFSET nor zero; reading them as "
            + ("absolute (closer to OFFSET)" if choice else "amounts added to OFFSET (closer to zero)")
        )
        return choice
    return False


# --------------------------------------------------------------------------- writing


def writable_names(names) -> list[str]:
    """Joint names as the writer emits them: what our reader reads back unchanged.

    Braces and control characters other than tab (line breaks included) become '_',
    surrounding whitespace goes, an empty name becomes 'joint', and a repeat gets
    '_2', '_3', ... Spaces inside a name stay (Blender's importer joins them with '_').
    """
    out: list[str] = []
    seen: set[str] = set()
    for n in names:
        base = _UNWRITABLE.sub("_", str(n)).strip()[: MAX_NAME - 8] or "joint"
        name, k = base, 1
        while name in seen:
            k += 1
            name = f"{base}_{k}"
        seen.add(name)
        out.append(name)
    return out


def motion_channel_layout(motion: Motion, default_order: str = "ZXY") -> list[tuple[str, ...]]:
    """The channels the writer emits for each joint: 6 on the root, 3 rotations (the
    joint's own order) elsewhere, plus positions on joints whose translation moves."""
    moving: set[int] = set()
    if motion.translations is not None and motion.num_frames:
        d = np.ptp(motion.translations, axis=0).max(axis=-1)
        moving = {j for j in range(1, motion.num_joints) if d[j] > 0}
    out = []
    for j, order in enumerate(motion.rotation_orders):
        rot = tuple(f"{a}rotation" for a in (order or default_order))
        out.append(POSITION_CHANNELS + rot if (j == 0 or j in moving) else rot)
    return out


def format_bvh(motion: Motion, orders: list[str] | None = None) -> str:
    """BVH text for a Motion.

    Root OFFSET zero and absolute root positions; every other joint's OFFSET is its
    frame-0 local translation, and the joints whose translation moves carry absolute
    position channels too (frame 0 equals OFFSET, which tells our reader, and Blender
    reads them the same way). `orders` overrides each joint's Euler order.
    """
    if motion.num_frames == 0:
        raise ValueError("a motion with no frames cannot be written as BVH")
    names = writable_names(motion.names)
    layout = motion_channel_layout(motion)
    if orders is not None:
        layout = [tuple(c for c in ch if c in POSITION_CHANNELS) + tuple(f"{a}rotation" for a in quat._check_order(o)) for ch, o in zip(layout, orders)]
    kids = motion.children
    ends_of: dict[int, list[np.ndarray]] = {}
    for p, off in zip(motion.end_parents.tolist(), motion.end_offsets):
        ends_of.setdefault(p, []).append(off)
    trans0 = motion.local_translations()[0]
    out = ["HIERARCHY"]
    f = lambda v: " ".join("%.10g" % x for x in v)  # noqa: E731

    # iterative depth-first walk; End Sites after a joint's children
    stack: list = [("open", 0, 0)]
    file_order: list[int] = []  # joints as written, which may differ from the motion's order
    while stack:
        kind, x, d = stack.pop()
        ind = "\t" * d
        if kind == "close":
            out.append(ind + "}")
        elif kind == "end":
            out.extend([ind + "End Site", ind + "{", ind + "\tOFFSET " + f(x), ind + "}"])
        else:
            j = x
            file_order.append(j)
            out.append(ind + ("ROOT " if motion.parents[j] < 0 else "JOINT ") + names[j])
            out.append(ind + "{")
            out.append(ind + "\tOFFSET " + f(np.zeros(3) if motion.parents[j] < 0 else trans0[j]))
            out.append(ind + f"\tCHANNELS {len(layout[j])} " + " ".join(layout[j]))
            stack.append(("close", j, d))
            for e in reversed(ends_of.get(j, [])):
                stack.append(("end", e, d + 1))
            for c in reversed(kids[j]):
                stack.append(("open", c, d + 1))
    out.append("MOTION")
    out.append(f"Frames: {motion.num_frames}")
    out.append("Frame Time: %.10g" % motion.frame_time)
    values = motion_channel_values(motion, layout)
    start = np.cumsum([0] + [len(ch) for ch in layout])
    values = values[:, [c for j in file_order for c in range(start[j], start[j + 1])]]
    fmt = " ".join(["%.10g"] * values.shape[1])
    return "\n".join(out) + "\n" + "\n".join(fmt % tuple(r) for r in values.tolist()) + "\n"


def motion_channel_values(motion: Motion, layout: list[tuple[str, ...]]) -> np.ndarray:
    """(F, C) channel values for `layout`, joints in motion order: degrees for rotations
    (each joint's order, unwrapped over time), absolute file units for positions."""
    F, J = motion.num_frames, motion.num_joints
    trans = motion.local_translations()
    rotations = quat.normalize(motion.rotations)
    by_order: dict[str, list[int]] = {}
    for j, ch in enumerate(layout):
        by_order.setdefault("".join(c[0] for c in ch if c in ROTATION_CHANNELS), []).append(j)
    eul = np.zeros((F, J, 3))
    for order, js in by_order.items():
        e = quat.to_euler(rotations[:, js], order)
        # continuity: the first and last angles may wrap by 2 pi between frames
        e[..., 0] = np.unwrap(e[..., 0], axis=0)
        e[..., 2] = np.unwrap(e[..., 2], axis=0)
        eul[:, js] = e
    eul = np.rad2deg(eul)
    cols = []
    for j, ch in enumerate(layout):
        r = 0
        for c in ch:
            if c in POSITION_CHANNELS:
                cols.append(trans[:, j, "XYZ".index(c[0])])
            else:
                cols.append(eul[:, j, r])
                r += 1
    values = np.stack(cols, axis=1)
    if not np.all(np.isfinite(values)):
        raise ValueError("motion has non-finite values; refusing to write BVH")
    return values


def save_bvh(motion: Motion, path: str | os.PathLike, orders: list[str] | None = None) -> None:
    """Write `motion` as BVH (atomically: a temporary file, then rename)."""
    text = format_bvh(motion, orders)
    path = os.fspath(path)
    tmp = f"{path}.{os.getpid()}.part"
    try:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
