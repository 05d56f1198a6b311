"""BVH text <-> Motion.

The reader is strict about structure and tolerant of what real files do
(see docs/bvh.md). Every problem in the input becomes a ``BvhError`` that
names the file and line; nothing else escapes from ``load_bvh``/``parse_bvh``.
"""

from __future__ import annotations

import math
import os
import re
import warnings as _warnings
from dataclasses import dataclass

import numpy as np

from . import quat
from .motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion

MAX_JOINTS = 4096
MAX_DEPTH = 256
MAX_CHANNELS_PER_JOINT = 6
MAX_BYTES = 1 << 30  # 1 GiB of text
VALID_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS
_CANON_CHANNEL = {c.lower(): c for c in VALID_CHANNELS}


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


def _decode(data: bytes | str, path) -> tuple[str, list[str]]:
    notes: list[str] = []
    if isinstance(data, str):
        text = data
    else:
        if data.startswith(b"\xef\xbb\xbf"):
            data = data[3:]
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = data.count(b"\n", 0, exc.start) + 1
            notes.append(f"line {line}: bytes that are not UTF-8 were replaced")
            text = data.decode("utf-8", errors="replace")
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    if "\x00" in text:
        raise BvhError(path, text.count("\n", 0, text.index("\x00")) + 1, "NUL byte: this is a binary file, not BVH text")
    return text, notes


def _float(tok: str, path, line: int, what: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise BvhError(path, line, f"{what}: expected a number, found {tok[:40]!r}") from None
    if not math.isfinite(v):
        raise BvhError(path, line, f"{what}: {tok[:40]!r} is not a finite number")
    return v


def _parse_hierarchy(lines: list[str], path) -> tuple[list[_Joint], list[tuple[int, tuple[float, float, float]]], int]:
    """Parse HIERARCHY ... up to the MOTION line. Returns joints, end sites, index of MOTION line."""
    joints: list[_Joint] = []
    ends: list[tuple[int, tuple[float, float, float]]] = []
    # stack entries: ("joint", index) or ("end", parent_index, [offset])
    stack: list[list] = []
    pending: list | None = None  # a ROOT/JOINT/End Site waiting for its "{"
    seen_root = False
    seen_hierarchy = False
    names: dict[str, int] = {}
    i = 0
    n = len(lines)
    while i < n:
        raw = lines[i]
        lineno = i + 1
        s = raw.strip()
        i += 1
        if not s:
            continue
        head, _, rest = s.partition(" ") if " " in s or "\t" not in s else s.partition("\t")
        head_u = head.upper()
        if not seen_hierarchy:
            if head_u == "HIERARCHY":
                seen_hierarchy = True
                if rest.strip():
                    raise BvhError(path, lineno, f"unexpected text after HIERARCHY: {rest.strip()[:40]!r}")
                continue
            raise BvhError(path, lineno, "not a BVH file: it must start with HIERARCHY")
        if head_u == "MOTION":
            if pending is not None or stack:
                raise BvhError(path, lineno, "MOTION reached with unclosed braces in the hierarchy (missing '}')")
            if not seen_root:
                raise BvhError(path, lineno, "MOTION reached before any ROOT joint")
            return joints, ends, i - 1
        if head_u in ("ROOT", "JOINT"):
            if pending is not None:
                raise BvhError(path, lineno, f"expected '{{' before {head}")
            name = rest.strip()
            opens = False
            if name.endswith("{"):
                name, opens = name[:-1].rstrip(), True
            if not name:
                raise BvhError(path, lineno, f"{head} without a name")
            if head_u == "ROOT":
                if seen_root:
                    raise BvhError(path, lineno, "a second ROOT: only one skeleton per file is supported")
                if stack:
                    raise BvhError(path, lineno, "ROOT inside another joint")
                seen_root = True
                parent = -1
            else:
                if not stack or stack[-1][0] != "joint":
                    raise BvhError(path, lineno, "JOINT outside of a parent joint's braces")
                parent = stack[-1][1]
            if name in names:
                raise BvhError(path, lineno, f"duplicate joint name {name!r} (first at line {joints[names[name]].line})")
            if len(joints) >= MAX_JOINTS:
                raise BvhError(path, lineno, f"more than {MAX_JOINTS} joints")
            names[name] = len(joints)
            joints.append(_Joint(name, parent, lineno))
            pending = ["joint", len(joints) - 1]
            if opens:
                stack.append(pending)
                pending = None
            continue
        if head_u == "END":
            if rest.strip().upper().rstrip("{").strip() != "SITE":
                raise BvhError(path, lineno, f"expected 'End Site', found {s[:40]!r}")
            if pending is not None:
                raise BvhError(path, lineno, "expected '{' before End Site")
            if not stack or stack[-1][0] != "joint":
                raise BvhError(path, lineno, "End Site outside of a joint")
            pending = ["end", stack[-1][1], None, lineno]
            if rest.strip().endswith("{"):
                stack.append(pending)
                pending = None
            continue
        # Generic tokens: braces, OFFSET, CHANNELS (possibly several on a line).
        toks = s.split()
        k = 0
        while k < len(toks):
            t = toks[k]
            tu = t.upper()
            if t == "{":
                if pending is None:
                    raise BvhError(path, lineno, "unexpected '{'")
                if len(stack) >= MAX_DEPTH:
                    raise BvhError(path, lineno, f"hierarchy deeper than {MAX_DEPTH} levels")
                stack.append(pending)
                pending = None
                k += 1
            elif t == "}":
                if pending is not None:
                    raise BvhError(path, lineno, "'}' before the '{' of the joint above")
                if not stack:
                    raise BvhError(path, lineno, "unbalanced braces: '}' without a matching '{'")
                top = stack.pop()
                if top[0] == "end":
                    if top[2] is None:
                        raise BvhError(path, lineno, "End Site without an OFFSET")
                    ends.append((top[1], top[2]))
                else:
                    jt = joints[top[1]]
                    if jt.offset is None:
                        raise BvhError(path, jt.line, f"joint {jt.name!r} has no OFFSET")
                    if jt.channels is None:
                        jt.channels = ()
                k += 1
            elif tu == "OFFSET":
                if not stack:
                    raise BvhError(path, lineno, "OFFSET outside of a joint")
                vals = toks[k + 1 : k + 4]
                if len(vals) < 3:
                    raise BvhError(path, lineno, f"OFFSET needs 3 numbers, found {len(vals)}")
                off = tuple(_float(v, path, lineno, "OFFSET") for v in vals)
                top = stack[-1]
                if top[0] == "end":
                    top[2] = off
                else:
                    jt = joints[top[1]]
                    if jt.offset is not None:
                        raise BvhError(path, lineno, f"second OFFSET for joint {jt.name!r}")
                    jt.offset = off
                k += 4
            elif tu == "CHANNELS":
                if not stack or stack[-1][0] != "joint":
                    raise BvhError(path, lineno, "CHANNELS outside of a joint")
                jt = joints[stack[-1][1]]
                if jt.channels is not None:
                    raise BvhError(path, lineno, f"second CHANNELS line for joint {jt.name!r}")
                if k + 1 >= len(toks):
                    raise BvhError(path, lineno, "CHANNELS needs a count")
                try:
                    count = int(toks[k + 1])
                except ValueError:
                    raise BvhError(path, lineno, f"CHANNELS count must be a whole number, found {toks[k + 1][:20]!r}") from None
                names_ = toks[k + 2 :]
                if count < 0 or count > MAX_CHANNELS_PER_JOINT:
                    raise BvhError(path, lineno, f"CHANNELS count {count} is not between 0 and {MAX_CHANNELS_PER_JOINT}")
                if len(names_) != count:
                    raise BvhError(path, lineno, f"CHANNELS says {count} but lists {len(names_)} channel names")
                chans = []
                for c in names_:
                    cc = _CANON_CHANNEL.get(c.lower())
                    if cc is None:
                        raise BvhError(path, lineno, f"unknown channel {c[:30]!r} (expected X/Y/Z position or rotation)")
                    if cc in chans:
                        raise BvhError(path, lineno, f"channel {cc} listed twice")
                    chans.append(cc)
                nrot = sum(c in ROTATION_CHANNELS for c in chans)
                if nrot not in (0, 3):
                    raise BvhError(path, lineno, f"joint {jt.name!r} has {nrot} rotation channel(s); 0 or 3 are supported")
                jt.channels = tuple(chans)
                k = len(toks)
            else:
                raise BvhError(path, lineno, f"unexpected {t[:40]!r} in the hierarchy")
    if not seen_hierarchy:
        raise BvhError(path, None, "empty file: no HIERARCHY")
    if stack or pending is not None:
        raise BvhError(path, n, "unexpected end of file: unbalanced braces (missing '}')")
    raise BvhError(path, n, "no MOTION section")


def _header_value(line: str, key: str, path, lineno: int) -> str:
    m = re.match(r"\s*" + key + r"\s*:?\s*(\S*)\s*$", line, flags=re.IGNORECASE)
    if not m:
        raise BvhError(path, lineno, f"expected '{key}:', found {line.strip()[:40]!r}")
    if not m.group(1):
        raise BvhError(path, lineno, f"'{key}:' has no value")
    return m.group(1)


def _line_token_counts(body: str) -> tuple[np.ndarray, np.ndarray]:
    """Token count and line index of every line of body (split on '\\n')."""
    b = np.frombuffer(body.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    ws = b <= 32
    starts = ~ws
    starts[1:] &= ws[:-1]
    nl = np.flatnonzero(b == 10)
    csum = np.concatenate(([0], np.cumsum(starts)))
    bounds = np.concatenate(([0], nl + 1, [len(b)]))
    counts = csum[bounds[1:]] - csum[bounds[:-1]]
    return counts, np.arange(len(counts))


def _parse_numbers(body: str, C: int, path, first_line: int) -> np.ndarray:
    """The motion rows as an (F, C) float array; strict about shape and values."""
    with _warnings.catch_warnings():
        _warnings.simplefilter("error")
        try:
            vals = np.fromstring(body, dtype=float, sep=" ")
            ok = True
        except (DeprecationWarning, ValueError):
            ok = False
    counts, _ = _line_token_counts(body)
    nonblank = np.flatnonzero(counts)
    bad_rows = nonblank[counts[nonblank] != C]
    if len(bad_rows):
        r = int(bad_rows[0])
        have = int(counts[r])
        what = "truncated" if have < C else "too long"
        raise BvhError(path, first_line + r, f"motion row is {what}: {have} values, expected {C} (one per channel)")
    if not ok or vals.size != len(nonblank) * C:
        # find the offending token, with its line
        for r, line in enumerate(body.split("\n")):
            for tok in line.split():
                _float(tok, path, first_line + r, "motion data")
        raise BvhError(path, first_line, "motion data could not be read as numbers")  # pragma: no cover
    if not np.all(np.isfinite(vals)):
        flat = int(np.flatnonzero(~np.isfinite(vals))[0])
        r = int(nonblank[flat // C])
        raise BvhError(path, first_line + r, "motion data contains NaN or infinity")
    return vals.reshape(len(nonblank), C)


def parse_bvh(data: bytes | str, path: str | os.PathLike | None = None) -> Motion:
    """Parse BVH text (bytes or str). `path` is used in messages only."""
    try:
        return _parse(data, path)
    except BvhError:
        raise
    except (MemoryError, RecursionError, IndexError, KeyError, ValueError, TypeError, OverflowError) as exc:
        # An internal assumption failed on strange input: still the input's fault.
        raise BvhError(path, None, f"could not read this file ({type(exc).__name__}: {exc})") from exc


def _parse(data: bytes | str, path) -> Motion:
    text, notes = _decode(data, path)
    if not text.strip():
        raise BvhError(path, 1, "empty file")
    m = re.search(r"^[ \t]*MOTION\b[^\n]*$", text, flags=re.MULTILINE)
    head_end = len(text) if m is None else m.end()
    lines = text[:head_end].split("\n")
    joints, ends, mline = _parse_hierarchy(lines, path)
    if lines[mline].strip().upper() != "MOTION":
        raise BvhError(path, mline + 1, f"unexpected text after MOTION: {lines[mline].strip()[6:46]!r}")
    rest = text[head_end + 1 :]
    lineno = mline + 2
    hdr: list[tuple[int, str]] = []
    pos = 0
    while len(hdr) < 2:
        nxt = rest.find("\n", pos)
        line = rest[pos:] if nxt < 0 else rest[pos:nxt]
        if line.strip():
            hdr.append((lineno, line))
        if nxt < 0:
            pos = len(rest)
            break
        pos = nxt + 1
        lineno += 1
    if len(hdr) < 1:
        raise BvhError(path, lineno, "MOTION section has no 'Frames:' line")
    if len(hdr) < 2:
        raise BvhError(path, lineno, "MOTION section has no 'Frame Time:' line")
    (fl, fline), (tl, tline) = hdr
    ftok = _header_value(fline, "Frames", path, fl)
    try:
        declared = int(ftok)
    except ValueError:
        try:
            declared = int(float(ftok))
        except (ValueError, OverflowError):
            raise BvhError(path, fl, f"Frames: expected a whole number, found {ftok[:30]!r}") from None
    frame_time = _float(_header_value(tline, "Frame Time", path, tl), path, tl, "Frame Time")
    if frame_time <= 0:
        raise BvhError(path, tl, f"Frame Time must be positive, found {frame_time}")
    body_first_line = tl + 1
    body = rest[pos:]

    J = len(joints)
    chan_start = np.zeros(J + 1, dtype=int)
    for j, jt in enumerate(joints):
        chan_start[j + 1] = chan_start[j] + len(jt.channels or ())
    C = int(chan_start[-1])
    if C == 0:
        raise BvhError(path, joints[0].line, "the hierarchy declares no channels")
    values = _parse_numbers(body, C, path, body_first_line)
    F = values.shape[0]
    if F == 0:
        raise BvhError(path, body_first_line, "no frames of motion data")
    if declared != F:
        notes.append(f"line {fl}: Frames says {declared} but the file has {F} rows; using {F}")
    return _build_motion(joints, ends, values, chan_start, frame_time, notes, path)


def _build_motion(joints, ends, values, chan_start, frame_time, notes, path) -> Motion:
    J = len(joints)
    F = values.shape[0]
    names = [j.name for j in joints]
    parents = np.array([j.parent for j in joints], dtype=np.int64)
    offsets = np.array([j.offset for j in joints], dtype=float)
    channels = [j.channels or () for j in joints]

    # rotations, grouped by Euler order: one vectorized call per order
    rotations = np.zeros((F, J, 4))
    rotations[..., 0] = 1.0
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    for j, ch in enumerate(channels):
        rc = [k for k, c in enumerate(ch) if c in ROTATION_CHANNELS]
        if rc:
            order = "".join(ch[k][0] for k in rc)
            js, cols = by_order.setdefault(order, ([], []))
            js.append(j)
            cols.append([chan_start[j] + k for k in rc])
    for order, (js, cols) in by_order.items():
        ang = np.deg2rad(values[:, np.array(cols)])  # (F, Jo, 3)
        rotations[:, js] = quat.from_euler(ang, order)

    # position channels
    pos_cols: dict[int, list[tuple[int, int]]] = {}
    for j, ch in enumerate(channels):
        pc = [(k, "XYZ".index(c[0])) for k, c in enumerate(ch) if c in POSITION_CHANNELS]
        if pc:
            pos_cols[j] = [(chan_start[j] + k, axis) for k, axis in pc]

    absolute = _decide_absolute(pos_cols, values, offsets, parents, notes)
    trans = np.broadcast_to(offsets, (F, J, 3)).copy()
    for j, cols in pos_cols.items():
        base = np.zeros(3) if absolute else offsets[j]
        t = np.broadcast_to(offsets[j] if absolute else base, (F, 3)).copy()
        for col, axis in cols:
            t[:, axis] = values[:, col] + (0.0 if absolute else offsets[j][axis])
        trans[:, j] = t
    root = trans[:, 0].copy()
    translations = None
    moving = [j for j in pos_cols if j != 0 and np.ptp(trans[:, j], axis=0).max() > 1e-9 * max(1.0, np.abs(trans[:, j]).max())]
    if moving:
        translations = trans
    else:
        for j in pos_cols:
            if j != 0:
                offsets[j] = trans[0, j]
    if pos_cols and absolute:
        offsets[0] = root[0] if 0 in pos_cols else offsets[0]
    return Motion(
        names=names,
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


def _decide_absolute(pos_cols, values, offsets, parents, notes) -> bool:
    """Do position channels hold absolute local offsets, or amounts added to OFFSET?

    Decided once per file from frame 0: a channel triple equal to its joint's
    non-zero OFFSET says absolute; one equal to zero says additive.
    """
    if not pos_cols:
        return False
    scale = max(1e-9, float(np.abs(offsets).max()))
    tol = 1e-4 * scale
    votes_abs = votes_add = 0
    closer_abs = closer_add = 0
    for j, cols in pos_cols.items():
        off = np.array([offsets[j][axis] for _, axis in cols])
        p0 = np.array([values[0, col] for col, _ in cols])
        if np.abs(off).max() <= tol:
            continue  # no information: both readings agree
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
        if votes_abs and votes_add:
            notes.append(
                f"position channels: {votes_abs} joint(s) look absolute and {votes_add} additive at frame 0; "
                f"reading all as {'absolute' if votes_abs >= votes_add else 'additive'}"
            )
        return votes_abs >= votes_add
    if closer_abs or closer_add:
        choice = closer_abs > closer_add
        notes.append(
            "position channels: frame 0 matches neither OFFSET nor zero; reading them as "
            + ("absolute local offsets (closer to OFFSET)" if choice else "amounts added to OFFSET")
        )
        return choice
    return False


# --------------------------------------------------------------------------- writing


def _format_rows(values: np.ndarray) -> str:
    fmt = " ".join(["%.9g"] * values.shape[1])
    return "\n".join(fmt % tuple(r) for r in values.tolist()) + "\n"


def motion_channel_layout(motion: Motion, default_order: str = "ZXY") -> list[tuple[str, ...]]:
    """The channels the writer emits for each joint."""
    moving = set()
    if motion.translations is not None:
        d = np.abs(motion.translations - motion.offsets[None]).max(axis=0).max(axis=-1)
        moving = {j for j in range(1, motion.num_joints) if d[j] > 0}
    out = []
    for j, order in enumerate(motion.rotation_orders):
        order = order or default_order
        rot = tuple(f"{a}rotation" for a in order)
        out.append(POSITION_CHANNELS + rot if (j == 0 or j in moving) else rot)
    return out


def format_bvh(motion: Motion, orders: list[str] | None = None) -> str:
    """BVH text for a Motion: root OFFSET zero with absolute root positions."""
    names = motion.names
    if len(set(names)) != len(names):
        raise ValueError("joint names must be unique to write BVH")
    for n in names:
        if not n or any(c in n for c in "{}\n\r") or n != n.strip():
            raise ValueError(f"joint name {n!r} cannot be written to BVH")
    layout = motion_channel_layout(motion)
    if orders is not None:
        layout = [tuple(c for c in ch if c in POSITION_CHANNELS) + tuple(f"{a}rotation" for a in o) for ch, o in zip(layout, orders)]
    kids = motion.children
    ends_of: dict[int, list[np.ndarray]] = {}
    for p, off in zip(motion.end_parents.tolist(), motion.end_offsets):
        ends_of.setdefault(p, []).append(off)
    out = ["HIERARCHY"]
    f = lambda v: " ".join("%.9g" % x for x in v)  # noqa: E731

    # iterative depth-first walk in file order; End Sites after a joint's children
    stack: list = [("open", 0, 0)]
    file_order: list[int] = []  # joints as written (depth first), which may differ from motion order
    trans0 = motion.local_translations()[0] if motion.num_frames else motion.offsets
    while stack:
        kind, x, d = stack.pop()
        ind = "\t" * d
        if kind == "close":
            out.append(ind + "}")
        elif kind == "end":
            out.extend([ind + "End Site", ind + "{", ind + "\tOFFSET " + f(x), ind + "}"])
        else:
            j = x
            out.append(ind + ("ROOT " if motion.parents[j] < 0 else "JOINT ") + names[j])
            out.append(ind + "{")
            file_order.append(j)
            off = np.zeros(3) if motion.parents[j] < 0 else motion.offsets[j]
            if motion.parents[j] >= 0 and layout[j][0] in POSITION_CHANNELS:
                # position channels are absolute (what Blender reads); an OFFSET equal
                # to frame 0 tells our reader so
                off = trans0[j]
            out.append(ind + "\tOFFSET " + f(off))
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
    return "\n".join(out) + "\n" + _format_rows(values)


def motion_channel_values(motion: Motion, layout: list[tuple[str, ...]]) -> np.ndarray:
    """(F, C) channel values for `layout`: degrees for rotations, file units for positions."""
    F, J = motion.num_frames, motion.num_joints
    trans = motion.local_translations()
    cols = []
    by_order: dict[str, list[int]] = {}
    for j, ch in enumerate(layout):
        order = "".join(c[0] for c in ch if c in ROTATION_CHANNELS)
        by_order.setdefault(order, []).append(j)
    eul = np.zeros((F, J, 3))
    for order, js in by_order.items():
        e = quat.to_euler(motion.rotations[:, js], order)
        # continuity: the first and last angles may wrap by 2 pi between frames
        e[..., 0] = np.unwrap(e[..., 0], axis=0)
        e[..., 2] = np.unwrap(e[..., 2], axis=0)
        eul[:, js] = e
    eul = np.rad2deg(eul)
    for j, ch in enumerate(layout):
        r = 0
        for c in ch:
            if c in POSITION_CHANNELS:
                a = "XYZ".index(c[0])
                v = trans[:, j, a]  # absolute: root world position, other joints local translation
                cols.append(v)
            else:
                cols.append(eul[:, j, r])
                r += 1
    values = np.stack(cols, axis=1) if cols else np.zeros((F, 0))
    if not np.all(np.isfinite(values)):
        raise ValueError("motion has non-finite values; refusing to write BVH")
    return values


def save_bvh(motion: Motion, path: str | os.PathLike, orders: list[str] | None = None) -> None:
    """Write `motion` as BVH (atomically: a temporary file, then rename)."""
    text = format_bvh(motion, orders)
    path = os.fspath(path)
    tmp = f"{path}.{os.getpid()}.part"
    with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    os.replace(tmp, path)
