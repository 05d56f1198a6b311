"""The footskate cleanup pass (after Kovar, Schreiner & Gleicher 2002): pin, lower, solve.

1. Contacts: the source frames' contacts, refined on the output (engine.footskate.plants).
2. Pins: each contact pins its foot's planted point to one position; around contacts the
   displacement blends in and out over `blend_time`.
3. Root: where a displaced ankle is farther from its hip than the straightest knee of the
   source clips allows, the root is lowered just enough (never raised, never moved sideways),
   and the lowering is smoothed so that it never falls short of what a frame needs.
4. Legs: the analytic two-bone IK (engine.footskate.legs) puts each ankle on its target with
   the knee's bend kept within the source clips' range, the knee's swivel plane carried along
   and the foot's world orientation kept.

Only the hips' height and the local rotations of the upper legs, knees and ankles change:
offsets (bone lengths) are the input's, and every other joint's local rotation is the input's
bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from engine.graph.contacts import foot_joints, leg_length
from engine.motion import Motion

from . import legs as legs_mod
from . import plants

if TYPE_CHECKING:
    from engine.graph.database import Database


@dataclass(frozen=True)
class FootskateSettings:
    """Thresholds (lengths as fractions of the leg length, hip to ankle; times in seconds).

    blend_time: a pin fades in and out over this around each contact; heel_height, toe_height:
    how near its ground level (a low percentile of its height over the motion) the ankle or toe
    must be to stay planted; one_floor, floor_percentile, floor_tolerance: contacts whose pinned
    heights lie within the tolerance of that percentile of all pins' heights stand on it (one
    floor; a step farther off keeps its own); extend_time, extend_speed: frames this close to a
    contact join it while the point is low and slower than this (leg lengths per second);
    max_lowering: the most the root goes down."""

    blend_time: float = 0.15
    heel_height: float = 0.03
    toe_height: float = 0.03
    one_floor: bool = True
    floor_percentile: float = 5.0
    floor_tolerance: float = 0.06
    extend_time: float = 0.1
    extend_speed: float = 0.7
    max_lowering: float = 0.15


@dataclass(frozen=True)
class FootskateReport:
    """What a cleanup did: contacts pinned, frames a foot was planted in, frames the root was
    lowered in and by how much at most (file units), and frames where a planted ankle stayed
    more than 1 mm-equivalent (0.1% of the leg) from its pin."""

    contacts: int = 0
    planted_frames: int = 0
    lowered_frames: int = 0
    max_lowering: float = 0.0
    unreached_frames: int = 0
    note: str = ""

    def phrase(self) -> str:
        """A few words for a command's summary line."""
        if self.note:
            return self.note
        s = f"feet pinned in {self.contacts} contacts"
        if self.lowered_frames:
            s += f" (hips lowered in {self.lowered_frames} frames, at most {self.max_lowering:.2g})"
        return s

    def summary(self) -> str:
        if self.note:
            return self.note
        s = f"footskate cleanup: {self.contacts} contacts pinned over {self.planted_frames} foot-frames"
        if self.lowered_frames:
            s += f", root lowered in {self.lowered_frames} frames (at most {self.max_lowering:.3g})"
        if self.unreached_frames:
            s += f", {self.unreached_frames} foot-frames out of reach"
        return s


def knee_range(motion_or_rotations, names=None, parents=None, offsets=None) -> np.ndarray:
    """(legs, 2) [least, most] knee bend (radians) per leg of a Motion, or of local rotations
    (F, J, 4) on the skeleton names/parents/offsets: the range the cleanup keeps knees in."""
    if isinstance(motion_or_rotations, Motion):
        m = motion_or_rotations
        rotations, names, parents, offsets = m.rotations, m.names, m.parents, m.offsets
    else:
        rotations = motion_or_rotations
    legs = legs_mod.legs_of(names, parents)
    if not legs or len(rotations) == 0:
        return np.tile([0.0, np.pi], (len(legs), 1))
    a = legs_mod.knee_angles(legs, rotations, np.asarray(offsets, float))
    return np.stack((a.min(axis=0), a.max(axis=0)), axis=1)


def _lowering(targets, hips, reach, weights, cap) -> np.ndarray:
    """(F,) how far to lower the root so every weighted target (F, legs, 3) is within `reach`
    (legs,) of its hip (F, legs, 3)."""
    v = targets - hips
    h2 = v[..., 0] ** 2 + v[..., 2] ** 2
    r2 = reach * reach
    ok = h2 < r2
    n = np.where(ok, -v[..., 1] - np.sqrt(np.where(ok, r2 - h2, 0.0)), cap)
    return np.where(weights > 0, np.clip(n, 0.0, cap), 0.0).max(axis=1)


def _smooth_cover(need: np.ndarray, n: int) -> np.ndarray:
    """A smooth track at least `need` everywhere: a running max over 2m frames, then two box
    filters of m frames (their support stays inside the max's window, so no frame falls short)."""
    if not need.any():
        return need
    m = 2 * max(n // 2, 1) + 1
    out = maximum_filter1d(need, size=2 * (m - 1) + 1, mode="nearest")
    out = uniform_filter1d(out, size=m, mode="nearest")
    return uniform_filter1d(out, size=m, mode="nearest")


def _skeleton(motion: Motion) -> tuple[tuple[legs_mod.Leg, ...], list[int], float]:
    """The legs, each leg's column in the contacts (foot_joints order; -1: none) and the leg
    length, kept per skeleton."""
    key = (motion.names, motion.parents.tobytes(), motion.offsets.tobytes())
    hit = _SKELETONS.get(key)
    if hit is None:
        legs = legs_mod.legs_of(motion.names, motion.parents)
        ankles = [a for a, _ in foot_joints(motion.names)]
        cols = [ankles.index(leg.ankle) if leg.ankle in ankles else -1 for leg in legs]
        hit = (legs, cols, leg_length(motion.names, motion.parents, motion.offsets))
        if len(_SKELETONS) > 16:
            _SKELETONS.clear()
        _SKELETONS[key] = hit
    return hit


_SKELETONS: dict[tuple, tuple[tuple[legs_mod.Leg, ...], list[int], float]] = {}


def _plant(s: FootskateSettings, poses: legs_mod.LegPose, prior, cuts, frame_time: float, L: float):
    """Contacts, pins and displacements of every heel and toe at once: the tracks (heel and
    toe of each leg) run end to end, apart by enough padding that nothing crosses between them.
    Returns the ankle targets (F, legs, 3), the weights (F, legs), the contacts and the frames
    each toe is fully pinned in (F, legs)."""
    F, nl = poses.ankle.shape[:2]
    T = 2 * nl
    n_blend = max(1, int(round(s.blend_time / frame_time)))
    n_extend = int(round(s.extend_time / frame_time))
    P = n_blend + n_extend + 3
    pts = np.stack((poses.ankle, poses.toe), axis=2).reshape(F, T, 3)
    heights = plants.grounded(pts[..., 1])  # (F, T)
    low = heights < (np.tile([s.heel_height, s.toe_height], nl) * L)
    pts = pts.transpose(1, 0, 2)
    point = np.concatenate((pts, np.repeat(pts[:, -1:], P, axis=1)), axis=1).reshape(-1, 3)
    pad = np.zeros((T, P), bool)
    low = np.concatenate((low.T, pad), axis=1).ravel()
    pri = np.concatenate((np.repeat(np.asarray(prior, bool).T, 2, axis=0), pad), axis=1).ravel()
    c = plants.refine(pri, point, low, s.extend_speed * L, frame_time, n_extend)
    starts, stops = plants.runs(c)
    offsets = np.arange(T) * (F + P)
    pinned = plants.pins(point, starts, stops, (np.asarray(cuts)[None, :] + offsets[:, None]).ravel())
    if s.one_floor:
        track = starts // (F + P)
        for t in range(T):
            sel = track == t
            pinned[sel] = plants.one_floor(pinned[sel], s.floor_percentile, s.floor_tolerance * L)
    d, w = plants.displacement(point, starts, stops, pinned, n_blend)
    d = d.reshape(T, F + P, 3)[:, :F].transpose(1, 0, 2).reshape(F, nl, 2, 3)
    w = w.reshape(T, F + P)[:, :F].T.reshape(F, nl, 2)
    dh, dt = d[:, :, 0], d[:, :, 1]
    wh, wt = w[:, :, 0], w[:, :, 1]
    targets = poses.ankle + dt + (1.0 - wt)[..., None] * dh
    return targets, np.maximum(wh, wt), c.reshape(T, F + P)[:, :F], wt >= 1.0


def clean(
    motion: Motion,
    contacts: np.ndarray,
    frames: np.ndarray | None = None,
    bend_range: np.ndarray | None = None,
    settings: FootskateSettings | None = None,
) -> tuple[Motion, FootskateReport]:
    """Footskate cleanup of `motion` (on a skeleton with legs, +Y up).

    contacts (F, feet) bool: the prior, per output frame, in engine.graph.contacts.foot_joints
    order (a database's `contacts[path]`); frames (F,) the source frame shown at each output
    frame, whose jumps are the cuts (None: no cuts known); bend_range (legs, 2) the knee bends
    allowed (knee_range of the source clips; None: the motion's own)."""
    s = settings or FootskateSettings()
    F = motion.num_frames
    legs, cols, L = _skeleton(motion)
    if not legs:
        return motion, FootskateReport(note="footskate cleanup: no legs found (UpLeg, Leg, Foot, ToeBase), left as is")
    if motion.translations is not None:
        return motion, FootskateReport(note="footskate cleanup: joints with moving offsets, left as is")
    if F < 3:
        return motion, FootskateReport(note="footskate cleanup: too few frames, left as is")
    offsets, rot = motion.offsets, motion.rotations
    poses = legs_mod.leg_pose(legs, rot, motion.root, offsets)
    given = np.asarray(contacts, bool).reshape(F, -1)
    prior = np.zeros((F, len(legs)), bool)
    for k, col in enumerate(cols):
        if 0 <= col < given.shape[1]:
            prior[:, k] = given[:, col]
    cuts = np.zeros(0, np.int64)
    if frames is not None:
        fr = np.asarray(frames, np.int64)
        cuts = np.flatnonzero(fr[1:] != fr[:-1] + 1) + 1
    bends = knee_range(motion) if bend_range is None else np.asarray(bend_range, float).reshape(len(legs), 2)
    targets, weights, contact, toe_pinned = _plant(s, poses, prior, cuts, motion.frame_time, L)
    n_blend = max(1, int(round(s.blend_time / motion.frame_time)))
    reach = legs_mod.reach(legs, offsets, bends[:, 0])
    drop = _smooth_cover(_lowering(targets, poses.hip, reach, weights, s.max_lowering * L), n_blend)
    hip, knee, ankle, reached = legs_mod.two_bone_ik(legs, poses.lowered(drop), offsets, targets, bends)
    ids = [j for part in ("hip", "knee", "ankle") for j in (getattr(leg, part) for leg in legs)]
    new = np.concatenate((hip, knee, ankle), axis=1)  # (F, 3 legs, 4), in the order of ids
    new = np.where((np.sum(new * rot[:, ids], axis=-1) < 0.0)[..., None], -new, new)  # the input's hemisphere
    out_rot = np.array(rot, dtype=float)
    out_rot[:, ids] = new
    miss = np.sqrt(((reached - targets) ** 2).sum(axis=-1))
    out_root = np.array(motion.root, dtype=float)
    out_root[:, 1] -= drop
    starts, _ = plants.runs(contact.ravel())
    report = FootskateReport(
        len(starts),
        int(contact.sum()),
        int(np.count_nonzero(drop > 1e-9 * L)),
        float(drop.max(initial=0.0)),
        int(np.count_nonzero((miss > 1e-3 * L) & toe_pinned)),
    )
    return motion.replace(rotations=out_rot, root=out_root), report


def database_knee_range(db: Database) -> np.ndarray:
    """knee_range of a motion database's clips (kept on the database object once computed)."""
    kr = db.__dict__.get("_knee_range")
    if kr is None:
        kr = knee_range(db.rotations, db.names, db.parents, db.offsets)
        db.__dict__["_knee_range"] = kr
    return kr


def clean_path(
    db: Database, path: np.ndarray, motion: Motion, settings: FootskateSettings | None = None
) -> tuple[Motion, FootskateReport]:
    """Footskate cleanup of the motion synthesized along `path` (database frames, one per
    output frame: engine.synthesis.walk.render_path's input), with the database's contacts as
    the prior and its clips' knee bends as the range."""
    path = np.asarray(path, dtype=np.int64)
    return clean(motion, db.contacts[path], path, database_knee_range(db), settings)
