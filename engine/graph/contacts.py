"""Foot contacts from foot height and speed.

A foot is in contact when its lowest point (the lower of ankle and toe, each measured above
its own ground level: a low percentile of its height over the clip) is near the ground and
moving slowly. Thresholds scale with the leg length (hip to ankle in the rest pose), so the
same defaults work in metres, centimetres or CMU's units.
"""

from __future__ import annotations

import numpy as np

from .features import canonical_joint_name

FEET = (("LeftFoot", "LeftToeBase"), ("RightFoot", "RightToeBase"))


def foot_joints(names) -> list[tuple[int, int]]:
    """[(ankle, toe)] joint indices for the left and right foot (toe = ankle if absent)."""
    canon = [canonical_joint_name(n) for n in names]
    out = []
    for ankle, toe in FEET:
        if ankle not in canon:
            continue
        a = canon.index(ankle)
        out.append((a, canon.index(toe) if toe in canon else a))
    return out


def leg_length(names, parents, offsets) -> float:
    """Rest distance from the hip (upper leg) to the ankle, summed over bones; 1.0 if unknown."""
    canon = [canonical_joint_name(n) for n in names]
    if "LeftFoot" not in canon or "LeftUpLeg" not in canon:
        return 1.0
    j, hip, total = canon.index("LeftFoot"), canon.index("LeftUpLeg"), 0.0
    while j > hip and j >= 0:
        total += float(np.linalg.norm(offsets[j]))
        j = int(parents[j])
    return total if total > 0 else 1.0


def foot_contacts(
    positions: np.ndarray,
    feet: list[tuple[int, int]],
    frame_time: float,
    leg: float,
    height: float = 0.12,
    speed: float = 0.7,
    ground_percentile: float = 5.0,
) -> np.ndarray:
    """(F, len(feet)) bool contacts for one clip of world positions (F, J, 3), +Y up.

    height: metres-equivalent fraction of the leg length above ground level;
    speed: fraction of leg lengths per second (horizontal + vertical speed).
    """
    F = len(positions)
    out = np.zeros((F, len(feet)), dtype=bool)
    if F == 0:
        return out
    for n, (a, t) in enumerate(feet):
        pa, pt = positions[:, a], positions[:, t]
        ha = pa[:, 1] - np.percentile(pa[:, 1], ground_percentile)
        ht = pt[:, 1] - np.percentile(pt[:, 1], ground_percentile)
        h = np.minimum(ha, ht)
        if F > 1:
            v = np.linalg.norm(np.gradient(np.stack((pa, pt)), frame_time, axis=1), axis=-1).min(axis=0)
        else:
            v = np.zeros(F)
        out[:, n] = (h < height * leg) & (v < speed * leg)
    return out


def contact_state(contacts: np.ndarray) -> np.ndarray:
    """(F,) small int code of the contact pattern (bit n set when foot n touches)."""
    c = np.asarray(contacts, dtype=np.int64)
    return (c << np.arange(c.shape[1])).sum(axis=1) if c.ndim == 2 and c.shape[1] else np.zeros(len(c), np.int64)


def foot_skating(positions: np.ndarray, contacts: np.ndarray, feet: list[tuple[int, int]], frame_time: float) -> dict:
    """Horizontal foot speed while in contact (per foot, the lower of ankle and toe).

    Returns mean and 95th percentile speed (units per second) and the contact fraction."""
    speeds = []
    for n, (a, t) in enumerate(feet):
        if len(positions) < 2:
            break
        d = np.diff(positions[:, [a, t]][:, :, [0, 2]], axis=0)
        sp = np.linalg.norm(d, axis=-1).min(axis=1) / frame_time
        c = contacts[1:, n] & contacts[:-1, n]
        speeds.append(sp[c])
    s = np.concatenate(speeds) if speeds else np.zeros(0)
    return {
        "mean_speed": float(s.mean()) if len(s) else 0.0,
        "p95_speed": float(np.percentile(s, 95)) if len(s) else 0.0,
        "contact_fraction": float(contacts.mean()) if contacts.size else 0.0,
    }


def planted_toe_speeds(positions: np.ndarray, toes, frame_time: float, fraction: float = 0.2) -> np.ndarray:
    """Speeds (units per second) of each toe joint over the frames it is planted, a toe
    counting as planted while it is in its lowest `fraction` of heights over the motion (the
    step into a frame counts when the frame is planted). positions (F, J, 3) world, +Y up;
    toes: joint indices. The footskate measure of docs/footskate.md."""
    out = []
    for t in toes:
        p = np.asarray(positions)[:, t]
        if len(p) < 2:
            continue
        planted = p[:, 1] <= np.percentile(p[:, 1], 100.0 * fraction)
        v = np.sqrt((np.diff(p, axis=0) ** 2).sum(axis=1)) / frame_time
        out.append(v[planted[1:]])
    return np.concatenate(out) if out else np.zeros(0)
