"""The MOTION section of a BVH file: the Frames and Frame Time lines, the rows of numbers,
and the Motion built from them and the hierarchy's joints.

The rows go through one C-level call (``np.loadtxt``, correctly rounded like ``float``)
and checks that cost nothing when the file is well formed; the slow line-by-line scan
runs only to say where a broken file is broken.
"""

from __future__ import annotations

import math
import re

import numpy as np

from engine import limits, quat
from engine.motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion

from .errors import MAX_COORDINATE, BvhError, _number

_FRAMES = re.compile(r"\s*Frames\s*:?\s*(\S*)\s*", re.IGNORECASE)
_FRAME_TIME = re.compile(r"\s*Frame\s*Time\s*:?\s*(\S*)\s*", re.IGNORECASE)
_NON_SPACE = re.compile(r"\S")
_HALF_DEGREE = math.pi / 360.0  # degrees -> half-angle radians (bit-for-bit deg2rad / 2)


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
        declared: float = int(ftok)
    else:
        declared = _number(ftok, path, fl, "Frames")
        if declared != int(declared):
            raise BvhError(path, fl, f"Frames: expected a whole number, found {ftok[:30]!r}")
    ttok, tl = found["Frame Time"]
    frame_time = _number(ttok, path, tl, "Frame Time")
    if not frame_time > 0:
        raise BvhError(path, tl, f"Frame Time must be positive, found {ttok[:30]!r}")
    if not limits.MIN_FRAME_TIME <= frame_time <= limits.MAX_FRAME_TIME:
        raise BvhError(
            path,
            tl,
            f"Frame Time {ttok[:30]} s is outside {limits.MIN_FRAME_TIME:g} .. {limits.MAX_FRAME_TIME:g} s "
            f"(from one frame an hour to {1.0 / limits.MIN_FRAME_TIME:g} frames a second)",
        )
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
            raise BvhError(
                path, first_line + r, f"motion row is {what}: {len(toks)} values, but the hierarchy has {C} channels"
            )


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
        pcols = [c for pc in pos_cols.values() for c, _ in pc]
        big = np.abs(values[:, pcols]).max(axis=1) > MAX_COORDINATE
        if big.any():
            raise BvhError(
                path,
                body_line + int(np.argmax(big)),
                f"a position channel is absurdly large (limit {MAX_COORDINATE:g})",
            )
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
    return Motion(
        names=tuple(j.name for j in joints),
        parents=parents,
        offsets=offsets,
        channels=tuple(channels),
        rotations=rotations,
        root=root,
        frame_time=frame_time,
        end_parents=np.array([e[0] for e in ends], dtype=np.int64),
        end_offsets=np.array([e[1] for e in ends], dtype=float).reshape(-1, 3),
        translations=translations,
        warnings=tuple(notes),
    )


#: the root's frame 0 within this share of its OFFSET's length of OFFSET or zero, along it: no doubt
ROOT_SURE = 0.25


def _decide_absolute(pos_cols, values, offsets, notes) -> bool:
    """Do position channels hold absolute local offsets, or amounts added to OFFSET?

    Decided once per file from frame 0, over every joint with position channels
    (the root included): a joint whose frame-0 values equal its non-zero OFFSET
    votes absolute, one whose values are zero votes additive; a joint with a zero
    OFFSET says nothing (both readings agree). The majority wins, ties go to
    absolute, and a split gets a warning. With no vote, each joint goes to the reading
    its frame 0 is nearer to, with a warning; the root is measured along its OFFSET only
    (the hips' rest position: how far the root has travelled sideways says nothing), and
    when it alone decides and lies plainly at that height or at zero, without a warning.
    """
    if not pos_cols:
        return False
    tol = 1e-4 * max(1e-9, float(np.abs(offsets).max()))
    votes_abs = votes_add = closer_abs = closer_add = 0
    root_sure = False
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
        else:
            if j == 0:  # a place in the world: only how far along its rest OFFSET (the hips' height) tells
                length = float(np.linalg.norm(off))
                along = float(p0 @ off) / length
                d_abs, d_add = abs(along - length), abs(along)
                root_sure = min(d_abs, d_add) <= ROOT_SURE * length
            if d_abs < d_add:
                closer_abs += 1
            else:
                closer_add += 1
    if votes_abs or votes_add:
        choice = votes_abs >= votes_add
        if votes_abs and votes_add:
            notes.append(
                f"position channels: at frame 0, {votes_abs} joint(s) equal their OFFSET (absolute) and {votes_add} "
                "are zero "
                f"(added to OFFSET); reading all as {'absolute' if choice else 'added to OFFSET'}"
            )
        return choice
    if closer_abs or closer_add:
        choice = closer_abs >= closer_add
        if root_sure and closer_abs + closer_add == 1:
            return choice  # the root alone, plainly at its rest height (absolute) or at zero (added)
        notes.append(
            "position channels: at frame 0 they match neither OFFSET nor zero; reading them as "
            + ("absolute (closer to OFFSET)" if choice else "amounts added to OFFSET (closer to zero)")
        )
        return choice
    return False
