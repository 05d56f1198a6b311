"""Motion -> BVH text: names the reader reads back unchanged, the channel layout, the rows."""

from __future__ import annotations

import os
import re
from collections.abc import Iterable

import numpy as np

from engine import limits, quat
from engine.motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion

from .errors import MAX_COORDINATE, MAX_NAME, BvhError

_UNWRITABLE = re.compile(r"[{}\x00-\x08\x0a-\x1f\x7f\x85\u2028\u2029]")

# format_rows: each value gets an 18-byte slot of ASCII padded with NUL bytes
_SLOT = 18  # bytes per value: sign, up to 16 characters ("-0.00001234567891"), separator
_DIGITS4 = np.frombuffer(b"".join(b"%04d" % i for i in range(10000)), dtype="<u4").astype("<u8")
_DIGITS2 = np.frombuffer(b"".join(b"%02d" % i for i in range(100)), dtype="<u2").astype("<u8")
_ZEROS4 = np.array(
    [4] + [len(t) - len(t.rstrip("0")) for t in (f"{i:04d}" for i in range(1, 10000))], np.int64
)  # trailing zeros
_POW10 = 10.0 ** np.arange(15)  # exact
_SLOW = 15  # sort key of the values "%.10g" writes; the others have e + 5, e in [-5, 9]


def writable_names(names: Iterable[str]) -> list[str]:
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


def motion_channel_layout(motion: Motion, default_order: str = "ZXY", keep: bool = False) -> list[tuple[str, ...]]:
    """The channels the writer emits for each joint: 6 on the root, 3 rotations (the
    joint's own order) elsewhere, plus positions on joints whose translation moves.
    `keep`: each joint's own channels as they are (a rig's layout, position channels on every
    joint included), with only what the motion needs added (root positions, moving joints'
    positions, rotations where a joint without them turns)."""
    moving: set[int] = set()
    if motion.translations is not None and motion.num_frames:
        d = np.ptp(motion.translations, axis=0).max(axis=-1)
        moving = {j for j in range(1, motion.num_joints) if d[j] > 0}
    out = []
    for j, order in enumerate(motion.rotation_orders):
        rot = tuple(f"{a}rotation" for a in (order or default_order))
        want = POSITION_CHANNELS + rot if (j == 0 or j in moving) else rot
        if keep:
            own = motion.channels[j]
            if not order and np.abs(np.abs(motion.rotations[:, j, 0]) - 1.0).max(initial=0.0) > 1e-12:
                own = own + rot
            if (j == 0 or j in moving) and not any(c in POSITION_CHANNELS for c in own):
                own = POSITION_CHANNELS + own
            want = own
        out.append(want)
    return out


def format_bvh(motion: Motion, orders: list[str] | None = None, keep_channels: bool = False) -> str:
    """BVH text for a Motion.

    Root OFFSET zero and absolute root positions; every other joint's OFFSET is its
    frame-0 local translation, and the joints whose translation moves carry absolute
    position channels too (frame 0 equals OFFSET, which tells our reader, and Blender
    reads them the same way). `orders` overrides each joint's Euler order; `keep_channels`
    writes the motion as its own file had it, for a user's rig: each joint's own channels
    (``motion_channel_layout(keep=True)``) and the root's own OFFSET (`offsets[0]`, which
    Blender takes as the hips' rest position), the root positions still absolute.
    """
    if motion.num_frames == 0:
        raise ValueError("a motion with no frames cannot be written as BVH")
    names = writable_names(motion.names)
    layout = motion_channel_layout(motion, keep=keep_channels)
    if orders is not None:
        if len(orders) != motion.num_joints:
            raise ValueError(f"orders: {len(orders)} Euler orders for {motion.num_joints} joints; give one per joint")
        layout = [
            tuple(c for c in ch if c in POSITION_CHANNELS) + tuple(f"{a}rotation" for a in quat._check_order(o))
            for ch, o in zip(layout, orders, strict=True)
        ]
    kids = motion.children
    ends_of: dict[int, list[np.ndarray]] = {}
    for p, off in zip(motion.end_parents.tolist(), motion.end_offsets, strict=True):
        ends_of.setdefault(p, []).append(off)
    trans0 = motion.local_translations()[0]
    root_offset = motion.offsets[0] if keep_channels else np.zeros(3)
    out = ["HIERARCHY"]
    f = lambda v: " ".join(f"{x:.10g}" for x in v)  # noqa: E731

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
            out.append(ind + "\tOFFSET " + f(root_offset if motion.parents[j] < 0 else trans0[j]))
            out.append(ind + f"\tCHANNELS {len(layout[j])} " + " ".join(layout[j]))
            stack.append(("close", j, d))
            for e in reversed(ends_of.get(j, [])):
                stack.append(("end", e, d + 1))
            for c in reversed(kids[j]):
                stack.append(("open", c, d + 1))
    out.append("MOTION")
    out.append(f"Frames: {motion.num_frames}")
    out.append(f"Frame Time: {motion.frame_time:.10g}")
    values = motion_channel_values(motion, layout)
    start = np.cumsum([0] + [len(ch) for ch in layout])
    values = values[:, [c for j in file_order for c in range(start[j], start[j + 1])]]
    return "\n".join(out) + "\n" + format_rows(values)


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


def _ten_digits(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For n in [1e9, 1e10): its 10 ASCII digits (len(n), 10) and its trailing zeros."""
    hi = n // 10**8
    r = (n - hi * 10**8).astype(np.intp)
    c1 = r // 10000
    c0 = r - c1 * 10000
    words = np.empty((n.size, 2), "<u8")  # bytes 6..15: the digits, little-endian
    words[:, 0] = _DIGITS2[hi] << np.uint64(48)
    words[:, 1] = _DIGITS4[c1] | (_DIGITS4[c0] << np.uint64(32))
    z = _ZEROS4[c0]
    z[c0 == 0] += _ZEROS4[c1[c0 == 0]] + (c1[c0 == 0] == 0) * (hi[c0 == 0] % 10 == 0)  # hi > 0
    return words.view(np.uint8)[:, 6:], z


def format_rows(values: np.ndarray) -> str:
    """The MOTION rows: one line per row of finite `values` (F, C), separated by a space.

    What "%.10g" would write, vectorised: 10 significant digits, fixed-point, no trailing
    zeros, "-0" for -0.0. Each value is rounded once from its binary value (a multiply by
    an exact power of ten, then to the nearest integer): the nearest 10-digit decimal, or
    within 1e-6 of a tie possibly its neighbour (at most 0.500001 units of the 10th digit
    away). Values below 1e-5 or of 1e10 and more (and the rare values whose rounding
    carries to an 11th digit) are written by "%.10g" itself. 2.7x faster than "%" per row.
    """
    F, C = values.shape
    x = np.ascontiguousarray(values, dtype=np.float64).ravel()
    out: np.ndarray = np.zeros((x.size, _SLOT), np.uint8)  # each value's text, padded with NUL bytes
    out[:, 0] = np.signbit(x).view(np.uint8) * ord("-")
    where = np.flatnonzero(x)
    out[:, 1] = ord("0")  # zeros: "0" or "-0"
    xn = x[where]
    a = np.abs(xn)
    e = np.floor(np.log10(a)).astype(np.int64)
    fast = (e >= -5) & (e <= 9)
    n = np.rint(np.where(fast, a, 0.0) * _POW10[np.where(fast, 9 - e, 0)]).astype(np.int64)
    fast &= (n >= 10**9) & (n < 10**10)  # 10 digits (not when rounding carried to 11)
    key = np.where(fast, e + 5, _SLOW).astype(np.int8)
    order = np.argsort(key, kind="stable")
    bounds = np.cumsum(np.bincount(key, minlength=_SLOW + 1)).tolist()
    where = where[order]  # the nonzero values, sorted by exponent
    g = np.zeros((where.size, _SLOT), np.uint8)
    g[:, 0] = np.signbit(xn[order]).view(np.uint8) * ord("-")
    g[:, 1] = ord("0")
    digits, zeros = _ten_digits(n[order[: bounds[_SLOW - 1]]])
    col = np.arange(10)
    lo = 0
    for k in range(-5, 10):
        hi = bounds[k + 5]
        if hi == lo:
            continue
        d, z, s = digits[lo:hi], zeros[lo:hi, None], g[lo:hi]
        if k >= 0:  # k + 1 integer digits, the point, up to 9 - k fraction digits
            s[:, 1 : k + 2] = d[:, : k + 1]
            s[:, k + 2] = (z[:, 0] < 9 - k) * np.uint8(ord("."))
            s[:, k + 3 : 12] = d[:, k + 1 :] * (col[k + 1 :] < 10 - z)
        else:  # "0.", -k - 1 zeros, then the 10 digits
            s[:, 2] = ord(".")
            s[:, 3 : 2 - k] = ord("0")
            s[:, 2 - k : 12 - k] = d * (col < 10 - z)
        lo = hi
    slow = xn[order[lo:]].tolist()
    if slow:
        text = np.array([f"{v:.10g}" for v in slow], dtype=f"S{_SLOT - 1}")
        g[lo:, : _SLOT - 1] = text.view(np.uint8).reshape(-1, _SLOT - 1)
    out.view(f"V{_SLOT}").ravel()[where] = g.view(f"V{_SLOT}").ravel()
    out = out.reshape(F, C, _SLOT)
    out[:, :, _SLOT - 1] = ord(" ")
    out[:, C - 1, _SLOT - 1] = ord("\n")
    return out.tobytes().translate(None, b"\0").decode("ascii")


def unwritable(motion: Motion) -> str | None:
    """Why the reader could not read `motion` back once written (None when it could)."""
    if not limits.MIN_FRAME_TIME <= motion.frame_time <= limits.MAX_FRAME_TIME:
        return f"frame time {motion.frame_time:g} s is out of range"
    arrays = (("rotation", motion.rotations), ("OFFSET", motion.offsets), ("root position", motion.root))
    for what, a in (*arrays, ("joint position", motion.translations)):
        if a is not None and not np.isfinite(a).all():
            return f"a {what} is non-finite"
        if a is not None and what != "rotation" and not (np.abs(a) <= MAX_COORDINATE).all():
            return f"a {what} is beyond {MAX_COORDINATE:g}, more than the reader accepts"
    return None


def save_bvh(
    motion: Motion, path: str | os.PathLike, orders: list[str] | None = None, keep_channels: bool = False
) -> None:
    """Write `motion` as BVH (atomically: a temporary file, then rename; see ``format_bvh``).
    A motion the reader would refuse (numbers not finite or absurdly large, a frame time out of
    range) is refused here with a BvhError instead of being written."""
    problem = unwritable(motion)
    if problem:
        raise BvhError(path, None, f"refusing to write: {problem}")
    text = format_bvh(motion, orders, keep_channels)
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
