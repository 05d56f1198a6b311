"""Acclaim AMC, the motion half of the CMU Graphics Lab database's native format, on its ASF
skeleton (asf.py) -> Motion; and `load_motion`, which reads either kind of file.

Per frame the AMC lists the root's channels (in the ASF's ``:root order``) and each bone's dof
values. With the axis frame ``C`` (world, from ``axis``) and ``M`` the dof rotation (each axis
applied in the order listed, about fixed axes), a bone's local rotation is ``C M C^-1``.
Every problem in the input is an ``AcclaimError`` (a ``BvhError``) naming the file and line.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from engine import limits, quat
from engine.motion import Motion

from .asf import (
    _NUMBER_CHARS,
    _VALUES,
    DEFAULT_FPS,
    AcclaimError,
    AcclaimLimitError,
    AsfSkeleton,
    _decode,
    _num,
    _read_text,
    load_asf,
)
from .errors import MAX_COORDINATE
from .reader import load_bvh

# ---------------------------------------------------------------------------- AMC


def _fixed_axes(angles: np.ndarray, axes: str) -> np.ndarray:
    """Rotations about fixed axes applied in the order listed (radians, (..., len(axes)))."""
    if angles.ndim == 1:
        return _fixed_axes(angles[None], axes)[0]
    if len(axes) == 3:
        return quat.from_euler(angles[..., ::-1], axes[::-1])
    q = quat.identity(angles.shape[:-1])
    for k, a in enumerate(axes):
        v = np.zeros(3)
        v["XYZ".index(a)] = 1.0
        q = quat.mul(quat.from_axis_angle(v, angles[..., k]), q)
    return q


def load_amc(path: str | os.PathLike, skeleton: AsfSkeleton, fps: float = DEFAULT_FPS) -> Motion:
    """Read an AMC motion file for `skeleton`. Raises AcclaimError (file and line)."""
    return parse_amc(_read_text(path, "motion (AMC)"), skeleton, fps=fps, path=path)


def load_asf_amc(asf: str | os.PathLike, amc: str | os.PathLike, fps: float = DEFAULT_FPS) -> Motion:
    """The motion of an AMC file on its ASF skeleton (frame rate `fps`, CMU's 120 by default)."""
    return load_amc(amc, load_asf(asf), fps=fps)


def _table(lines, col_of, C, required, degrees, text_len, sk, p):
    """(F, C) values, frames leaving bones out, degrees: line by line, every problem an
    AcclaimError with its line."""
    budget = text_len // 2 + C
    toks_all: list[str] = []  # every value token, in file order
    where: list[int] = []  # per value token, its flat index frame * C + column
    line_of: list[tuple[int, int]] = []  # (line, number of value tokens) per bone line
    seen: set[str] = set()
    F = 0
    frame_no = None
    frame_line = 0
    missing_frames = 0
    header = True
    for lineno, raw in enumerate(lines, 1):
        s = raw.strip()
        if not s or s[0] == "#":
            continue
        if s[0] == ":":
            if not header:
                raise AcclaimError(p, lineno, f"{s.split()[0][:40]!r} after the first frame: keywords belong before it")
            k = s.split()[0].upper()
            if k == ":DEGREES":
                degrees = True
            elif k == ":RADIANS":
                degrees = False
            continue
        toks = s.split()
        nm = toks[0]
        if len(toks) == 1 and nm.isdigit() and nm.isascii():
            n = int(nm)
            if frame_no is not None:
                missing_frames += len(seen) < len(required)
                if n != frame_no + 1:
                    raise AcclaimError(
                        p, lineno, f"frame {n} follows frame {frame_no}; frames must be numbered one after another"
                    )
            _check_frames(F + 1, len(col_of), p, lineno)
            if budget < (F + 1) * C:  # every value takes two characters or more when written
                raise AcclaimError(
                    p,
                    lineno,
                    f"{F + 1} frames of {C} values cannot fit in a file this size: frames leave most bones out",
                )
            header = False
            frame_no, frame_line = n, lineno
            F += 1
            seen = set()
            continue
        if frame_no is None:
            raise AcclaimError(p, lineno, f"expected a frame number before {nm[:40]!r}")
        col = col_of.get(nm)
        if col is None:
            asf = f" {os.path.basename(sk.path)}" if sk.path else ""
            raise AcclaimError(p, lineno, f"unknown bone {nm[:40]!r}: the skeleton{asf} has no bone of that name")
        if nm in seen:
            raise AcclaimError(p, lineno, f"bone {nm[:40]!r} given twice in frame {frame_no} (line {frame_line})")
        seen.add(nm)
        start, count = col
        if len(toks) - 1 != count:
            raise AcclaimError(p, lineno, f"bone {nm[:40]!r} has {count} value(s) in the ASF, found {len(toks) - 1}")
        if count:
            base = (F - 1) * C + start
            toks_all.extend(toks[1:])
            where.extend(range(base, base + count))
            line_of.append((lineno, count))
    if frame_no is not None:
        missing_frames += len(seen) < len(required)
    if F == 0:
        raise AcclaimError(
            p, len("\n".join(lines).rstrip("\n").split("\n")), "no frames: not an AMC file, or an empty one"
        )
    flat = np.zeros(F * C)
    if toks_all:
        if not _VALUES.fullmatch(" ".join(toks_all)):  # say which token, on which line
            k = 0
            for ln, cnt in line_of:
                for t in toks_all[k : k + cnt]:
                    _num(t, p, ln, "value")
                k += cnt
        vals = np.array(toks_all, dtype=float)
        bad = ~(np.abs(vals) <= MAX_COORDINATE)
        if bad.any():
            i = int(np.argmax(bad))
            ln = np.repeat([ln for ln, _ in line_of], [c for _, c in line_of])[i]
            raise AcclaimError(p, int(ln), f"value {toks_all[i][:40]!r} is absurdly large")
        flat[np.array(where)] = vals
    values = flat.reshape(F, C)
    return values, missing_frames, degrees


def _check_frames(frames: int, joints: int, path, line) -> None:
    """Refuse more joints x frames than engine.limits allows, before the table is made."""
    if frames * joints > limits.MAX_JOINT_FRAMES:
        raise AcclaimLimitError(
            path,
            line,
            f"{joints} joints x {frames} frames is more than the limit of {limits.MAX_JOINT_FRAMES:,} joint-frames "
            "(raise it with AVATAR_MAX_JOINT_FRAMES=N)",
        )


def _fast_table(lines, col_of, C, required, degrees, text_len):
    """The same as ``_table`` for the common file, every frame listing the same bones in the
    same order, a column at a time (no Python loop over lines); None for anything else,
    which ``_table`` then reads (and names the line of any problem)."""
    first = None
    for i, raw in enumerate(lines):
        s = raw.strip()
        if not s or s[0] == "#":
            continue
        if s[0] == ":":
            k = s.split()[0].upper()
            degrees = True if k == ":DEGREES" else False if k == ":RADIANS" else degrees
            continue
        if s.isdigit() and s.isascii():
            first = i
        break
    if first is None:
        return None
    rest = list(filter(None, map(str.strip, lines[first : first + 512])))  # the first frame's layout
    block = 1
    while block < len(rest) and not (rest[block].isdigit() and rest[block].isascii()):
        block += 1
    heads = [x.split(None, 1)[0] for x in rest[1:block]]
    if len(set(heads)) != len(heads) or any(n not in col_of for n in heads):
        return None
    # the whole body as one token table: a row per frame, the frame number, then each bone's
    # name and values; names and numbers are checked column by column
    width = 1 + sum(1 + col_of[n][1] for n in heads)
    toks = " ".join(lines[first:]).split()
    F = len(toks) // width
    if F == 0 or len(toks) != F * width or text_len // 2 + C < F * C or F * len(col_of) > limits.MAX_JOINT_FRAMES:
        return None
    table = np.array(toks, dtype=object).reshape(F, width)
    start = int(table[0, 0])
    if table[:, 0].tolist() != [str(k) for k in range(start, start + F)]:
        return None
    values = np.zeros((F, C))
    col = 1
    for name in heads:
        c0, count = col_of[name]
        if not (table[:, col] == name).all():
            return None
        if count:
            cells = table[:, col + 1 : col + 1 + count]
            if " ".join(cells.ravel().tolist()).translate(_NUMBER_CHARS):  # only digits, signs, points, exponents
                return None
            try:
                v = cells.astype(float)
            except ValueError:  # "1e", "1.2.3", "--1": _table says where
                return None
            if not (np.abs(v) <= MAX_COORDINATE).all():
                return None
            values[:, c0 : c0 + count] = v
        col += 1 + count
    names = heads
    missing = F if required - set(names) else 0
    return values, missing, degrees


def parse_amc(
    data: bytes | str, skeleton: AsfSkeleton, fps: float = DEFAULT_FPS, path: str | os.PathLike | None = None
) -> Motion:
    """Parse AMC text for `skeleton`. `path` is used in messages only."""
    p = None if path is None else os.fspath(path)
    fps = float(fps)
    if not (math.isfinite(fps) and limits.MIN_FRAME_TIME <= 1.0 / max(fps, 1e-300) <= limits.MAX_FRAME_TIME):
        raise AcclaimError(
            p,
            None,
            f"frame rate {fps:g} is outside {1 / limits.MAX_FRAME_TIME:g} .. {1 / limits.MIN_FRAME_TIME:g} per second",
        )
    text = _decode(data, path)
    sk = skeleton
    B = len(sk.bones)
    # columns: root channels first, then each bone's dofs
    col_of: dict[str, tuple[int, int]] = {"root": (0, len(sk.root_order))}
    c = len(sk.root_order)
    for b in sk.bones:
        col_of[b.name] = (c, len(b.dof))
        c += len(b.dof)
    C = c
    required = {n for n, (_, k) in col_of.items() if k}
    degrees = sk.angle_unit == "deg"
    lines = text.split("\n")
    fast = _fast_table(lines, col_of, C, required, degrees, len(text))
    if fast is not None:
        values, missing_frames, degrees = fast
        F = values.shape[0]
    else:
        values, missing_frames, degrees = _table(lines, col_of, C, required, degrees, len(text), sk, p)
        F = values.shape[0]
    F = values.shape[0]
    notes: list[str] = []
    if missing_frames:
        notes.append(f"{missing_frames} frame(s) leave some bones out; those bones are at rest there")
    ang = math.pi / 180.0 if degrees else 1.0
    unit = 1.0 / sk.length_unit
    J = B + 1
    names = ["root"] + [b.name for b in sk.bones]
    parents = np.array([-1] + [pb + 1 for pb in sk.parents], dtype=np.int64)
    vec = np.array([np.array(b.direction) * b.length * unit for b in sk.bones]).reshape(-1, 3)
    offsets = np.zeros((J, 3))
    offsets[0] = np.array(sk.root_position) * unit
    for i, pb in enumerate(sk.parents):
        if pb >= 0:
            offsets[i + 1] = vec[pb]
    has_child = np.zeros(B, dtype=bool)
    for pb in sk.parents:
        if pb >= 0:
            has_child[pb] = True
    end_parents = np.array([i + 1 for i in range(B) if not has_child[i]], dtype=np.int64)
    end_offsets = vec[~has_child]

    rotations = np.empty((F, J, 4))
    # root: translation channels, and a rotation about fixed axes in `order`, in the orientation's frame
    ro = sk.root_order
    root = np.broadcast_to(offsets[0], (F, 3)).copy()
    for k, ch in enumerate(ro):
        if ch[0] == "T":
            root[:, "XYZ".index(ch[1])] = values[:, k] * unit
    rcols = [k for k, ch in enumerate(ro) if ch[0] == "R"]
    Croot = _fixed_axes(np.array(sk.root_orientation), sk.root_axis)
    Mroot = _fixed_axes(values[:, rcols] * ang, "".join(ro[k][1] for k in rcols)) if rcols else quat.identity((F,))
    rotations[:, 0] = quat.mul(quat.mul(Croot, Mroot), quat.conj(Croot))
    for i, b in enumerate(sk.bones):
        Cb = _fixed_axes(np.array(b.axis), b.axis_order)
        start, count = col_of[b.name]
        if count:
            Mb = _fixed_axes(values[:, start : start + count] * ang, "".join(d[1].upper() for d in b.dof))
            rotations[:, i + 1] = quat.mul(quat.mul(Cb, Mb), quat.conj(Cb))
        else:
            rotations[:, i + 1] = (1.0, 0.0, 0.0, 0.0)
    rot = ("Zrotation", "Yrotation", "Xrotation")
    channels = [("Xposition", "Yposition", "Zposition") + rot] + [rot] * B
    if sk.length_unit != 1.0:
        notes.append(f"ASF units: length {sk.length_unit:g} (lengths divided by it)")
    return Motion(
        names=tuple(names),
        parents=parents,
        offsets=offsets,
        channels=tuple(channels),
        rotations=rotations,
        root=root,
        frame_time=1.0 / fps,
        end_parents=end_parents,
        end_offsets=end_offsets,
        warnings=tuple(notes),
    )


def asf_for_amc(amc: str | os.PathLike) -> Path:
    """The ASF that CMU's naming puts next to an AMC: ``01_01.amc`` -> ``01.asf``.

    A stem without an underscore (``walk.amc``) looks for ``walk.asf``."""
    a = Path(amc)
    stem = a.stem.split("_", 1)[0] if "_" in a.stem else a.stem
    for ext in (".asf", ".ASF"):
        cand = a.with_name(stem + ext)
        if cand.exists():
            return cand
    return a.with_name(stem + ".asf")


def load_motion(path: str | os.PathLike, asf: str | os.PathLike | None = None, fps: float | None = None) -> Motion:
    """A motion file by its suffix: BVH, or an AMC with its ASF (`asf`, else found by
    ``asf_for_amc``) at `fps` (default 120; a BVH states its own frame rate).
    Raises BvhError/AcclaimError (file and line)."""
    if Path(path).suffix.lower() == ".asf":  # a skeleton only: the motion is in its .amc files
        raise AcclaimError(
            path,
            None,
            "an ASF file is a skeleton and holds no motion: give the motion's .amc file instead "
            f"(with --asf {Path(path).name} when this skeleton is not beside it)",
        )
    if Path(path).suffix.lower() != ".amc":
        if asf is not None:
            raise AcclaimError(path, None, "an ASF skeleton goes with an AMC file, not with this one")
        return load_bvh(path)  # a BVH states its own frame rate
    skeleton = asf if asf is not None else asf_for_amc(path)
    if asf is None and not Path(skeleton).is_file():
        raise AcclaimError(
            path,
            None,
            f"no skeleton for this AMC: looked for {Path(skeleton).name} beside it; put it there or give it (--asf)",
        )
    return load_amc(path, load_asf(skeleton), fps=DEFAULT_FPS if fps is None else fps)
