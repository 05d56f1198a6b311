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
    """blend_time: seconds over which a pin fades in and out around a contact; contact_height:
    how near its ground the output's foot must be to stay planted, a fraction of the leg length;
    roll_band: the ankle-toe height difference over which the planted point rolls from heel to
    toe, a fraction of the leg length; max_lowering: the most the root is lowered, a fraction of
    the leg length."""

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
    out = []
    for leg in legs_mod.legs_of(names, parents):
        a = legs_mod.knee_angles(leg, rotations, np.asarray(offsets, float))
        out.append((float(a.min()), float(a.max())) if len(a) else (0.0, np.pi))
    return np.array(out, dtype=float).reshape(-1, 2)


def _lowering(targets, hips, reach, weights, cap) -> np.ndarray:
    """(F,) how far to lower the root so every weighted target is within reach of its hip."""
    need = np.zeros(len(hips[0]))
    for t, h, r, w in zip(targets, hips, reach, weights, strict=True):
        v = t - h
        h2 = v[:, 0] ** 2 + v[:, 2] ** 2
        r2 = r * r
        ok = h2 < r2
        n = np.where(ok, -v[:, 1] - np.sqrt(np.where(ok, r2 - h2, 0.0)), cap)
        need = np.maximum(need, np.where(w > 0, np.clip(n, 0.0, cap), 0.0))
    return need


def _smooth_cover(need: np.ndarray, n: int) -> np.ndarray:
    """A smooth track at least `need` everywhere: a running max over 2m frames, then two box
    filters of m frames (their support stays inside the max's window, so no frame falls short)."""
    if not need.any():
        return need
    m = 2 * max(n // 2, 1) + 1
    out = maximum_filter1d(need, size=2 * (m - 1) + 1, mode="nearest")
    out = uniform_filter1d(out, size=m, mode="nearest")
    return uniform_filter1d(out, size=m, mode="nearest")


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
    legs = legs_mod.legs_of(motion.names, motion.parents)
    F = motion.num_frames
    if not legs:
        return motion, FootskateReport(note="footskate cleanup: no legs found (UpLeg, Leg, Foot, ToeBase), left as is")
    if motion.translations is not None:
        return motion, FootskateReport(note="footskate cleanup: joints with moving offsets, left as is")
    if F < 3:
        return motion, FootskateReport(note="footskate cleanup: too few frames, left as is")
    offsets = motion.offsets
    rot = motion.rotations
    root = motion.root
    poses = [legs_mod.leg_pose(leg, rot, root, offsets) for leg in legs]
    ankles = [a for a, _ in foot_joints(motion.names)]
    prior = np.asarray(contacts, bool)
    cols = [ankles.index(leg.ankle) if leg.ankle in ankles else -1 for leg in legs]
    prior = np.stack([prior[:, c] if 0 <= c < prior.shape[1] else np.zeros(F, bool) for c in cols], axis=1)
    L = leg_length(motion.names, motion.parents, offsets)
    cuts = np.zeros(0, np.int64)
    if frames is not None:
        fr = np.asarray(frames, np.int64)
        cuts = np.flatnonzero(fr[1:] != fr[:-1] + 1) + 1
    n_blend = max(1, int(round(s.blend_time / motion.frame_time)))
    n_extend = int(round(s.extend_time / motion.frame_time))
    bends = knee_range(motion) if bend_range is None else np.asarray(bend_range, float).reshape(-1, 2)
    targets, weights, count, planted, toe_planted = [], [], 0, 0, []
    for k, p in enumerate(poses):
        moves = []
        for point, height in ((p.ankle, s.heel_height), (p.toe, s.toe_height)):
            c = plants.refine(prior[:, k], point, height * L, s.extend_speed * L, motion.frame_time, n_extend)
            starts, stops = plants.runs(c)
            pinned = plants.pins(point, starts, stops, cuts)
            if s.one_floor:
                pinned = plants.one_floor(pinned, s.floor_percentile, s.floor_tolerance * L)
            moves.append(plants.displacement(point, starts, stops, pinned, n_blend))
            count += len(starts)
            planted += int(c.sum())
        (dh, wh), (dt, wt) = moves
        toe_planted.append(wt >= 1.0)
        targets.append(p.ankle + dt + (1.0 - wt)[:, None] * dh)
        weights.append(np.maximum(wh, wt))
    reach = [float(legs_mod.reach(leg, offsets, np.array(bends[k][0]))) for k, leg in enumerate(legs)]
    need = _lowering(targets, [p.hip for p in poses], reach, weights, s.max_lowering * L)
    drop = _smooth_cover(need, n_blend)
    down = np.zeros((F, 3))
    down[:, 1] = -drop
    out_rot = np.array(rot, dtype=float)
    unreached = 0
    for k, (leg, p) in enumerate(zip(legs, poses, strict=True)):
        low = legs_mod.LegPose(
            p.parent_rot, p.hip_rot, p.knee_rot, p.ankle_rot, p.hip + down, p.knee + down, p.ankle + down, p.toe + down
        )
        hip, knee, ankle, reached = legs_mod.two_bone_ik(leg, low, offsets, targets[k], (bends[k][0], bends[k][1]))
        for j, q in ((leg.hip, hip), (leg.knee, knee), (leg.ankle, ankle)):
            flip = np.sum(q * rot[:, j], axis=-1) < 0.0
            q[flip] *= -1.0
            out_rot[:, j] = q
        miss = np.linalg.norm(reached - targets[k], axis=-1)
        unreached += int(np.count_nonzero((miss > 1e-3 * L) & toe_planted[k]))
    out_root = np.array(root, dtype=float)
    out_root[:, 1] -= drop
    report = FootskateReport(
        count, planted, int(np.count_nonzero(drop > 1e-9 * L)), float(drop.max(initial=0.0)), unreached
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
