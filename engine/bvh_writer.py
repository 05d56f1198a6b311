"""Motion -> BVH text: names the reader reads back unchanged, the channel layout, the rows."""

from __future__ import annotations

import os
import re

import numpy as np

from . import quat
from .bvh_error import MAX_NAME
from .motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion

_UNWRITABLE = re.compile(r"[{}\x00-\x08\x0a-\x1f\x7f\x85\u2028\u2029]")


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
