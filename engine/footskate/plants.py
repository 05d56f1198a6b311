"""Footplants: the frames each heel and toe is planted in, where it is pinned, and the
displacement that takes it there, on one track of points at a time (heel = the ankle joint,
toe = the toe-base joint; engine.footskate.cleanup runs every heel and toe end to end).

Contacts (`refine`). The database's contacts (engine.graph.contacts, found on each source clip)
are the prior: what the source frames shown were doing. On the output motion a point stays
planted only while it is near its ground level; frames just around a contact where the point is
also low and slow are added (the toe rolling off); gaps of a frame or two are closed and
contacts shorter than `min_frames` dropped (`tidy`). Speed is not asked of the prior's frames:
a foot sliding at a cut is the case to fix.

Pins (`pins`, `one_floor`). Each contact pins its point to one position: across the ground, the
point's mean over the contact or its first position, whichever is nearer where the point is at
the first cut (transition) inside the contact (the mean when no cut falls inside it); its
height, the lowest the point gets over the contact. Contacts within a tolerance of a low
percentile of the pins' heights stand on that one floor.

Displacement (`displacement`). Frames of a contact move the point by pin - point; around
contacts the displacement fades out and in over `blend` frames along the quintic smoothstep.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d


def runs(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and stops of the runs of True in a (F,) bool array."""
    d = np.diff(np.concatenate(([0], c.astype(np.int8), [0])))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def mask(starts: np.ndarray, stops: np.ndarray, F: int) -> np.ndarray:
    """(F,) bool, True over the runs [starts, stops)."""
    m = np.bincount(starts, minlength=F + 1)[: F + 1] - np.bincount(stops, minlength=F + 1)[: F + 1]
    return np.cumsum(m[:F]) > 0


def tidy(c: np.ndarray, close: int, min_frames: int) -> np.ndarray:
    """Contacts with gaps of at most `close` frames filled and runs shorter than `min_frames` dropped."""
    starts, stops = runs(c)
    if len(starts) == 0:
        return np.zeros(len(c), bool)
    cut = starts[1:] - stops[:-1] > close
    starts, stops = starts[np.r_[True, cut]], stops[np.r_[cut, True]]
    long = stops - starts >= min_frames
    return mask(starts[long], stops[long], len(c))


def grounded(y: np.ndarray, percentile: float = 5.0) -> np.ndarray:
    """Heights (F, ...) above their own ground level (per column, a low percentile)."""
    return y - np.percentile(y, percentile, axis=0)


def refine(
    prior: np.ndarray,
    point: np.ndarray,
    low: np.ndarray,
    speed: float,
    frame_time: float,
    extend: int = 0,
    close: int = 2,
    min_frames: int = 3,
) -> np.ndarray:
    """(F,) contacts of a point (heel or toe; point (F, 3) world, `low` (F,) bool where the
    output's point is near its ground level): the prior where the point is low, and up to
    `extend` frames either side of it where the point is also slower than `speed`; tidied."""
    c = np.asarray(prior, bool)
    if extend > 0:
        v = np.zeros(len(point))
        v[1:] = np.sqrt((np.diff(point, axis=0) ** 2).sum(axis=1)) / frame_time
        slow = np.maximum(v, np.concatenate((v[1:], [0.0]))) < speed
        near = maximum_filter1d(c.astype(np.int8), size=2 * extend + 1, mode="constant").astype(bool)
        c = c | (near & slow)
    return tidy(c & low, close, min_frames)


def pins(point: np.ndarray, starts: np.ndarray, stops: np.ndarray, cuts: np.ndarray) -> np.ndarray:
    """(n, 3) one position per contact [starts, stops): across the ground, its mean, or its
    first position when that is nearer where the point is at the first cut inside the contact;
    its height, the lowest the point gets over the contact (where it stands on the floor)."""
    if len(starts) == 0:
        return np.zeros((0, 3))
    cs = np.concatenate((np.zeros((1, 3)), np.cumsum(point, axis=0)))
    mean = (cs[stops] - cs[starts]) / (stops - starts)[:, None]
    first = point[starts]
    out = mean.copy()
    if len(cuts):
        k = np.searchsorted(cuts, starts, side="right")  # first cut after each start
        c = cuts[np.minimum(k, len(cuts) - 1)]
        has = (k < len(cuts)) & (c < stops)
        at = point[c]
        near_first = has & (np.linalg.norm(first - at, axis=-1) < np.linalg.norm(mean - at, axis=-1))
        out[near_first] = first[near_first]
    edges = np.column_stack((starts, stops)).ravel()
    edges = edges[:-1] if edges[-1] >= len(point) else edges
    out[:, 1] = np.minimum.reduceat(point[:, 1], edges)[::2]
    return out


def one_floor(pinned: np.ndarray, percentile: float, tolerance: float) -> np.ndarray:
    """Pins (n, 3) with the heights within `tolerance` of their `percentile` set to it: contacts
    on one floor stand on one level (a step or a stair, farther off, keeps its own)."""
    out = np.array(pinned, dtype=float)
    if len(out):
        level = float(np.percentile(out[:, 1], percentile))
        out[np.abs(out[:, 1] - level) < tolerance, 1] = level
    return out


def _smooth(u: np.ndarray) -> np.ndarray:
    """The quintic smoothstep on [0, 1] (zero first and second derivatives at both ends)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def displacement(
    point: np.ndarray, starts: np.ndarray, stops: np.ndarray, pinned: np.ndarray, blend: int
) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3) how far to move the foot, and (F,) its weight (1 in a contact, fading outside).

    In a contact: pin - point. Outside, each contact's last displacement fades out over the
    `blend` frames after it and the next contact's first fades in over the `blend` frames
    before it (along the quintic smoothstep, so the foot's path keeps its acceleration finite);
    where the two overlap, they add."""
    F = len(point)
    d = np.zeros((F, 3))
    w = np.zeros(F)
    if len(starts) == 0:
        return d, w
    t = np.arange(F)
    n = max(int(blend), 1) + 1
    k = np.searchsorted(starts, t, side="right") - 1  # the contact at or before each frame
    on = (k >= 0) & (t < stops[np.maximum(k, 0)])
    d[on] = pinned[k[on]] - point[on]
    w[on] = 1.0
    off = ~on
    after = off & (k >= 0)  # frames after a contact's end
    kp = k[after]
    f_out = 1.0 - _smooth((t[after] - (stops[kp] - 1)) / n)
    d[after] += f_out[:, None] * (pinned[kp] - point[stops[kp] - 1])
    w[after] = f_out
    kn = k + 1
    before = off & (kn < len(starts))
    kn = kn[before]
    f_in = 1.0 - _smooth((starts[kn] - t[before]) / n)
    d[before] += f_in[:, None] * (pinned[kn] - point[starts[kn]])
    w[before] = np.maximum(w[before], f_in)
    return d, w
