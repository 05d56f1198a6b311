"""Synthesis: seeded random walks on a database's graph, choices ahead, a frame-by-frame walker.

The walk is Lee et al.'s Markov process: from frame f, go to a successor with probability
proportional to its weight (engine.graph.motion_graph.Graph: 1 for the natural successor,
exp(-D / sigma) for a jump). Only frames of the graph (the largest SCC, or frames that can
reach a cycle in future_cost mode) are ever entered, so a walk never dead-ends; jumps never
land on the current frame or near it, so no frame is shown twice in a row. `min_dwell`
(default: the blend window + 1) makes the walk follow the clip for that many frames after a jump
before it may jump again (0 gives the pure process); a frame whose natural successor is not
in the graph jumps regardless.

Functions (whole walks, vectorised):
    random_walk(db, frames, seed, start=None, min_dwell=None) -> (frames,) int64 db frames
    render_path(db, path, position=None, facing=None) -> Motion (blended, root-aligned)
    synthesize(db, frames, seed, ...) -> Motion          (random_walk + render_path)
    choices(db, frame, k=5, horizon=2.0, ...) -> list[Choice]
Stateful (a live player): Walker(db, seed).step() / .choices() / .request(choice).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from engine import limits, quat
from engine.graph.database import Database, DatabaseError
from engine.motion import Motion

from . import blend


def _blend_frames(db: Database, blend_time: float | None = None) -> int:
    t = db.settings.blend_time if blend_time is None else blend_time
    return max(0, int(round(t * db.settings.fps)))


def bridge_frames(db: Database) -> int:
    """The blend window of a bridge (engine.synthesis.bridges), frames."""
    return max(0, int(round(db.settings.bridge_blend_time * db.settings.fps)))


def blend_window(db: Database, path: np.ndarray, cuts: np.ndarray | None = None) -> np.ndarray:
    """(n,) bool: output frames of a path inside a transition's blend window (the jump's
    target and the frames after it while the blend fades; a bridge's window is longer).
    cuts: the output frames transitions land on (default: where the path is not consecutive)."""
    path = np.asarray(path, dtype=np.int64)
    out = np.zeros(len(path), bool)
    n, nb, br = _blend_frames(db), bridge_frames(db), db.bridge_set
    at = np.flatnonzero(path[1:] != path[:-1] + 1) + 1 if cuts is None else np.asarray(cuts, np.int64)
    for t in at:
        out[t : t + max(1, nb if (int(path[t - 1]), int(path[t])) in br else n)] = True
    return out


def _default_dwell(db: Database, blend_time: float | None = None) -> int:
    """Frames a walk follows its clip after a jump: the blend window and one frame."""
    return _blend_frames(db, blend_time) + 1


class _Tables:
    """Python lists of the graph for a tight per-frame loop (cached per database)."""

    def __init__(self, db: Database):
        g = db.graph
        self.graph = g
        w = g.weights.astype(float)
        indptr = g.indptr
        row_sum = np.add.reduceat(w, indptr[:-1][np.diff(indptr) > 0]) if len(w) else np.zeros(0)
        sums = np.zeros(len(indptr) - 1)
        sums[np.diff(indptr) > 0] = row_sum
        rows = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
        cum = np.cumsum(w) - np.repeat(np.concatenate(([0.0], np.cumsum(w)))[indptr[:-1]], np.diff(indptr))
        self.cum = (cum / np.maximum(sums[rows], 1e-300)).tolist() if len(w) else []
        self.indptr = indptr.tolist()
        self.targets = g.targets.tolist()
        self.natural = g.natural.tolist()
        self.alive = np.flatnonzero(g.alive)


def _tables(db: Database) -> _Tables:
    t = db.__dict__.get("_synthesis_tables")
    if t is None:
        t = _Tables(db)
        db.__dict__["_synthesis_tables"] = t
    return t


def _next(T: _Tables, f: int, u: float, may_jump: bool) -> int:
    """The successor of alive frame f for uniform u; natural when jumps are not allowed."""
    a, b = T.indptr[f], T.indptr[f + 1]
    assert b > a, "walked off the graph"
    if b - a == 1 or (not may_jump and T.natural[a]):
        return T.targets[a]
    cum = T.cum  # (when jumps are not allowed but the natural successor is gone: any jump)
    e = a
    while e < b - 1 and cum[e] < u:
        e += 1
    return T.targets[e]


def _start(T: _Tables, rng: np.random.Generator, start: int | None) -> int:
    if start is None:
        if len(T.alive) == 0:
            raise DatabaseError(None, "the database's graph is empty: no frame can be walked")
        return int(T.alive[rng.integers(len(T.alive))])
    if not T.graph.alive[start]:
        raise ValueError(f"frame {start} is not in the database's graph")
    return int(start)


def check_output_frames(frames: int, joints: int) -> None:
    """LimitError before synthesizing more than limits.MAX_FRAMES frames, or frames x joints over
    limits.MAX_JOINT_FRAMES (what the output's arrays would hold)."""
    limits.check(frames, limits.MAX_FRAMES, "MAX_FRAMES", "the motion asked for")
    limits.check(frames * joints, limits.MAX_JOINT_FRAMES, "MAX_JOINT_FRAMES", f"{frames:,} frames x {joints} joints")


def random_walk(
    db: Database, frames: int, seed: int = 0, start: int | None = None, min_dwell: int | None = None
) -> np.ndarray:
    """(frames,) database frames of a seeded random walk (see the module docstring)."""
    check_output_frames(frames, db.rotations.shape[1])
    T = _tables(db)
    rng = np.random.default_rng(seed)
    dwell = _default_dwell(db) if min_dwell is None else int(min_dwell)
    f = _start(T, rng, start)
    us = rng.random(max(frames - 1, 0)).tolist()
    out = [f]
    since = dwell
    for u in us:
        g = _next(T, f, u, since >= dwell)
        since = since + 1 if g == f + 1 else 1
        f = g
        out.append(f)
    return np.asarray(out[:frames], dtype=np.int64)


def _track(db: Database) -> blend.RootTrack:
    t = db.__dict__.get("_root_track")
    if t is None:
        t = blend.root_track(db.rotations, db.root, db.starts)
        db.__dict__["_root_track"] = t
    return t


def _feet(db: Database) -> blend.Feet | None:
    """engine.synthesis.blend.Feet of the database (None when foot locking is off or there are no feet)."""
    if not db.settings.foot_lock:
        return None
    if "_feet" not in db.__dict__:
        from engine.graph.contacts import foot_joints

        db.__dict__["_feet"] = blend.feet_for(db.names, db.parents, db.offsets, db.contacts, foot_joints(db.names))
    return db.__dict__["_feet"]


def render_path(
    db: Database,
    path: npt.ArrayLike,
    position: npt.ArrayLike | None = None,
    facing: float | None = None,
    blend_time: float | None = None,
) -> Motion:
    """The Motion of a frame path (n,) of database frames: blended at jumps, root carried on,
    planted feet held while blends fade (engine.synthesis.blend). position (2,) ground x, z and
    facing (radians) of the output at path[0] (default: the database's)."""
    check_output_frames(len(path), db.rotations.shape[1])  # type: ignore[arg-type]
    rot, root = blend.render(
        db.rotations,
        _track(db),
        np.asarray(path),
        _blend_frames(db, blend_time),
        position,
        facing,
        _feet(db),
        db.bridge_set,
        bridge_frames(db),
    )
    return db.skeleton_motion(rot, root)


def synthesize(
    db: Database, frames: int, seed: int = 0, start: int | None = None, min_dwell: int | None = None
) -> Motion:
    """A Motion of `frames` frames from a seeded random walk."""
    return render_path(db, random_walk(db, frames, seed, start, min_dwell))


def export_bvh(motion: Motion, path: str | os.PathLike) -> None:
    from engine.bvh.writer import save_bvh

    save_bvh(motion, path)


# ---- choices -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Choice:
    """A jump reachable ahead: follow the clip for `frames_ahead` frames to `source`, jump to
    `target`. probability: its share at `source` (its weight over the row's); weight:
    exp(-D / sigma); reach_probability: that the pure Markov walk from now (no dwell) takes exactly
    this jump first. path: the db frames the output would show (now excluded), root_path (m, 3) world
    root ground positions (y = 0) and facing (m,) along it."""

    frames_ahead: int
    source: int
    target: int
    distance: float
    weight: float
    probability: float
    reach_probability: float
    path: np.ndarray
    root_path: np.ndarray
    facing: np.ndarray


def _natural_chain(T: _Tables, f: int, n: int) -> list[int]:
    """f and up to n natural successors while they stay in the graph."""
    out = [f]
    while len(out) <= n:
        a = T.indptr[f]
        if T.indptr[f + 1] == a or not T.natural[a]:
            break
        f = T.targets[a]
        out.append(f)
    return out


def choices(
    db: Database,
    frame: int,
    k: int = 5,
    horizon: float = 2.0,
    path_time: float = 2.0,
    position: npt.ArrayLike | None = None,
    facing: float | None = None,
    distinct: bool = False,
) -> list[Choice]:
    """The k best jumps (by weight) reachable within `horizon` seconds from `frame`, at most
    one per target clip and half second, each with the root path it would take over the
    following `path_time` seconds. position/facing: the output's now (default: the db's).
    distinct (Lee et al.'s higher layer): group the jumps by what they lead to (choice_group:
    the target's labels and where the root goes) and offer the best of each group first."""
    T = _tables(db)
    g = T.graph
    fps = db.settings.fps
    chain = _natural_chain(T, int(frame), int(round(horizon * fps)))
    cands = []
    stay = 1.0
    for n, a in enumerate(chain):
        lo, hi = T.indptr[a], T.indptr[a + 1]
        for e in range(lo, hi):
            p = T.cum[e] - (T.cum[e - 1] if e > lo else 0.0)
            if not T.natural[e]:
                cands.append((g.weights[e], n, a, T.targets[e], p, stay * p))
        nat_p = T.cum[lo] if hi > lo and T.natural[lo] else 0.0
        stay *= nat_p
    cands.sort(key=lambda c: (-c[0], c[1]))
    seen, picked = set(), []
    track = _track(db)
    clip = db.clip_of_frame
    bucket = max(1, int(round(fps / 2)))
    m = int(round(path_time * fps))
    for cand in cands:
        key = (int(clip[cand[3]]), int(cand[3]) // bucket)
        if key in seen:
            continue
        seen.add(key)
        tail = _natural_chain(T, cand[3], m)
        picked.append((cand, np.asarray(chain[: cand[1] + 1] + tail, dtype=np.int64)))
        if not distinct and len(picked) >= k:
            break
    if distinct:
        groups: dict[tuple, list] = {}
        for cand, path in picked:
            P, _ = blend.root_path(track, path, position, facing)
            groups.setdefault(choice_group(db, path, P, facing), []).append((cand, path))
        order = sorted(groups.values(), key=lambda grp: (-grp[0][0][0], grp[0][0][1]))
        firsts = [grp[0] for grp in order]
        rest = sorted((x for grp in order for x in grp[1:]), key=lambda x: (-x[0][0], x[0][1]))
        picked = firsts + rest
    out = []
    for (w, n, a, b, p, rp), path in picked[:k]:
        rot, root = blend.render(db.rotations, track, path, _blend_frames(db), position, facing, _feet(db))
        Y = quat.yaw(rot[:, 0])
        d = float(-db.sigma * np.log(max(w, 1e-300)))
        out.append(
            Choice(
                n,
                a,
                b,
                d,
                float(w),
                float(p),
                float(rp),
                path[1:],
                np.stack((root[1:, 0], np.zeros(len(root) - 1), root[1:, 2]), 1),
                Y[1:],
            )
        )
    return out


#: where a choice's root goes, by the end of its path: ahead, left, right, back (or staying)
DIRECTIONS = ("ahead", "left", "back", "right")
STAY_METRES = 0.3


def choice_group(db: Database, path: np.ndarray, ground: np.ndarray, facing: float | None) -> tuple[str, str]:
    """What a choice leads to: the labels of the frame it jumps to (';'-joined) and where the
    root goes over its path (DIRECTIONS, or 'stays' within STAY_METRES)."""
    labels = ";".join(db.frame_labels(int(path[-1])) if len(path) else ())
    d = np.asarray(ground[-1], float) - np.asarray(ground[0], float)
    if float(np.hypot(*d)) < STAY_METRES:
        return labels, "stays"
    yaw = float(_track(db).yaw[int(path[0])]) if facing is None else float(facing)
    # (x, z) into the facing frame: forward is (sin yaw, cos yaw)
    fwd = d[0] * np.sin(yaw) + d[1] * np.cos(yaw)
    left = d[0] * np.cos(yaw) - d[1] * np.sin(yaw)
    sector = int(np.round(np.arctan2(left, fwd) / (np.pi / 2))) % 4
    return labels, DIRECTIONS[sector]


# ---- a live walker ------------------------------------------------------------------------
@dataclass(frozen=True)
class Pose:
    """One output frame: the db frame shown, local rotations (J, 4), root position (3,)."""

    frame: int
    rotations: np.ndarray
    root: np.ndarray
    jumped: bool


class Walker:
    """A random walk produced one frame at a time, for a live player.

    walker = Walker(db, seed=1); pose = walker.pose(); pose = walker.step()
    walker.choices(k, horizon) lists jumps ahead; walker.request(choice) makes the walk
    follow the clip to choice.source and take that jump. Frames equal synthesize()'s for the
    same seed, start and min_dwell when no request is made."""

    def __init__(
        self,
        db: Database,
        seed: int = 0,
        start: int | None = None,
        min_dwell: int | None = None,
        blend_time: float | None = None,
        position: npt.ArrayLike | None = None,
        facing: float | None = None,
    ):
        self.db = db
        self._T = _tables(db)
        self._track = _track(db)
        self._rng = np.random.default_rng(seed)
        self._n = _blend_frames(db, blend_time)
        self._dwell = _default_dwell(db, blend_time) if min_dwell is None else int(min_dwell)
        self.frame = _start(self._T, self._rng, start)
        self.position = self._track.ground[self.frame].copy() if position is None else np.array(position, float)
        self.facing = float(self._track.yaw[self.frame]) if facing is None else float(facing)
        self._off, self._s = blend.Offset.none(db.rotations.shape[1]), 10**6
        self._since = self._dwell
        self._request: Choice | None = None
        self._request_at = 0
        self._plan: list[int] | None = None
        self._plan_at = 0
        self._hold: np.ndarray | None = None
        self._feet = _feet(db)
        self._last = self.pose()  # the frame shown, and its feet once computed (foot locking)
        self._last_points: np.ndarray | None = None
        self.frames_shown = 1

    def pose(self, jumped: bool = False) -> Pose:
        f = self.frame
        q = blend.local_pose(self.db.rotations, self._track, f)
        h = self._track.height[f]
        if self._s < self._n:
            q, h = blend.apply_offset(self._off, self._s, self._n, q, h)
        q[0] = quat.mul(quat.from_yaw(self.facing), q[0])
        return Pose(f, q, np.array([self.position[0], float(h), self.position[1]]), jumped)

    def step(self) -> Pose:
        """Advance one frame: the pending request, else a random successor."""
        f = self.frame
        u = float(self._rng.random())
        r = self._request
        if self._plan is not None:
            g = self._planned(f, u)
        elif r is not None:
            want = int(r.path[self._request_at]) if self._request_at < len(r.path) else -1
            a, b = self._T.indptr[f], self._T.indptr[f + 1]
            if self._request_at <= r.frames_ahead and want in self._T.targets[a:b]:
                g = want
                self._request_at += 1
                if self._request_at > r.frames_ahead:
                    self._request = None  # the jump is taken
            else:  # the walk is not where the choice was made: forget it
                self._request = None
                g = _next(self._T, f, u, self._since >= self._dwell)
        else:
            g = _next(self._T, f, u, self._since >= self._dwell)
        jumped = g != f + 1
        tr = self._track
        self.position = self.position + blend._rot2(np.array(self.facing), tr.step_pos[f])
        self.facing += float(tr.step_yaw[f])
        if jumped and self._n > 0:
            self._off = blend.jump_offset(self.db.rotations, tr, self._off, self._s + 1, self._n, f, g)
            self._s = 0
        else:
            self._s = min(self._s + 1, 10**6)
        self._since = self._since + 1 if not jumped else 1
        self.frame = g
        self.frames_shown += 1
        pose = self.pose(jumped)
        if self._feet is not None and 1 <= self._s < self._n and self._n > 1:
            if self._last_points is None:  # the previous frame's feet (kept from the last step)
                self._last_points = blend.foot_points(self._feet, self._last.rotations, self._last.root)
            corr, self._last_points = blend.foot_hold_step(
                self._feet, self._last_points, pose.rotations, pose.root, g, f
            )
            self.position = self.position + corr
            pose = Pose(pose.frame, pose.rotations, pose.root + np.array([corr[0], 0.0, corr[1]]), jumped)
        else:
            self._last_points = None
        self._last = pose
        return pose

    def choices(self, k: int = 5, horizon: float = 2.0, path_time: float = 2.0, distinct: bool = False) -> list[Choice]:
        return choices(self.db, self.frame, k, horizon, path_time, self.position, self.facing, distinct)

    @property
    def dwell_left(self) -> int:
        """Frames the walk must still follow its clip before it may jump."""
        return max(0, self._dwell - self._since)

    def follow(self, path: npt.ArrayLike, hold: np.ndarray | None = None) -> None:
        """Show `path` (database frames, each a successor of the one before, starting after
        the current frame), then the clip's natural frames while `hold` (F,) bool holds for
        them (an action's labelled run), then the random walk again. A path that stops
        fitting is dropped at that frame; this cancels a pending choice."""
        self._plan = [int(x) for x in np.asarray(path).tolist()]
        self._plan_at = 0
        self._hold = hold
        self._request = None

    @property
    def following(self) -> bool:
        return self._plan is not None

    def _planned(self, f: int, u: float) -> int:
        T = self._T
        a, b = T.indptr[f], T.indptr[f + 1]
        plan = self._plan
        assert plan is not None
        if self._plan_at < len(plan):
            want = plan[self._plan_at]
            if want in T.targets[a:b]:
                self._plan_at += 1
                return want
        elif self._hold is not None and T.natural[a] and self._hold[f] and self._hold[T.targets[a]]:
            return T.targets[a]
        self._plan, self._hold = None, None
        return _next(T, f, u, self._since >= self._dwell)

    def request(self, choice: Choice | None) -> None:
        """Follow `choice` (from this walker's choices() at its current frame): the clip to
        its source, then its jump. None cancels. A choice made elsewhere is dropped at the
        first frame that does not fit."""
        self._request = choice
        self._request_at = 0


# ---- quality --------------------------------------------------------------------------------
def angular_velocity_jumps(rotations: np.ndarray, fps: float, joints: np.ndarray) -> np.ndarray:
    """(..., F) change of joint-angle velocity into each frame, rad/s: ||omega_t - omega_{t-1}||
    over `joints`, omega_t = log(q_{t-1}^-1 q_t) * fps (0 for the first two frames).
    rotations (..., F, J, 4)."""
    q = np.asarray(rotations, dtype=float)[..., joints, :]
    F = q.shape[-3]
    out = np.zeros(q.shape[:-2])
    if F < 3:
        return out
    w = quat.log(quat.mul(quat.conj(q[..., :-1, :, :]), q[..., 1:, :, :])) * fps
    d = w[..., 1:, :, :] - w[..., :-1, :, :]
    out[..., 2:] = np.sqrt((d * d).sum(axis=(-1, -2)))
    return out


def quality_joints(db: Database) -> np.ndarray:
    """The joints quality figures measure: those Lee et al. weigh (every joint if none is there)."""
    from engine.graph.features import joint_weights

    joints = np.flatnonzero(joint_weights(db.names, {}, "lee") > 0)
    return joints if len(joints) else np.arange(db.rotations.shape[1])


def natural_jumps(db: Database) -> np.ndarray:
    """Frame-to-frame velocity changes inside the source clips (rad/s, quality_joints)."""
    nat = [
        angular_velocity_jumps(db.rotations[a:b], db.settings.fps, quality_joints(db))[2:]
        for a, b in zip(db.starts[:-1].tolist(), db.starts[1:].tolist(), strict=True)
    ]
    return np.concatenate(nat) if nat else np.zeros(0)


def cut_jumps(db: Database, path: np.ndarray, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Output indices of a rendered path's cuts, and each cut's velocity jump (the larger of
    the change into the jump's target and into the frame after it), as measure_quality takes them."""
    jumps = angular_velocity_jumps(motion.rotations, db.settings.fps, quality_joints(db))
    at = np.flatnonzero(path[1:] != path[:-1] + 1) + 1
    at = at[at + 1 < len(path)]
    return at, np.maximum(jumps[at], jumps[at + 1])


def measure_quality(db: Database, frames: int = 3000, seed: int = 0) -> dict:
    """Transition smoothness and foot skating, measured on the source clips, on the raw jumps
    of the graph and on a blended random walk. Velocity jumps are in rad/s per frame over the
    joints Lee et al. weigh (features.PRESETS["lee"]: pelvis, spine, shoulders, elbows, hips, knees), whatever
    the metric, so figures compare across settings; foot speeds in database units per second
    (metres once converted)."""
    from engine.graph.contacts import foot_joints, foot_skating

    fps = db.settings.fps
    joints = quality_joints(db)
    starts = db.starts
    nat = natural_jumps(db)
    p99 = float(np.percentile(nat, 99)) if len(nat) else 0.0
    out = {"natural_velocity_jump_p50": float(np.median(nat)) if len(nat) else 0.0, "natural_velocity_jump_p99": p99}
    g = db.graph
    first = np.zeros(db.num_frames, bool)
    first[starts[:-1][starts[:-1] < starts[1:]]] = True
    ok = ~first[g.src]  # needs frame i - 1 in the clip
    if ok.any():
        i, j = g.src[ok], g.dst[ok]
        seq = np.stack((i - 1, i, j, np.minimum(j + 1, db.num_frames - 1)), axis=1)
        raw = angular_velocity_jumps(db.rotations[seq[:20000]], fps, joints)[:, 2:].max(axis=1)  # unblended cuts
        out.update(
            raw_transition_jump_p50=float(np.median(raw)),
            raw_transition_jump_p99=float(np.percentile(raw, 99)),
            raw_transitions_within_natural_p99=float(np.mean(raw <= p99)),
        )
    if len(g.src) == 0 or not g.alive.any():
        return out
    path = random_walk(db, frames, seed)
    m = render_path(db, path)
    jumps = angular_velocity_jumps(m.rotations, fps, joints)
    at, cut = cut_jumps(db, path, m)
    n = max(_blend_frames(db), 1)
    window = np.zeros(len(path), bool)
    for t in at:
        window[t : t + n + 1] = True
    if len(at):
        out.update(
            walk_transitions=int(len(at)),
            walk_cut_jump_p50=float(np.median(cut)),
            walk_cut_jump_p99=float(np.percentile(cut, 99)),
            walk_cuts_within_natural_p99=float(np.mean(cut <= p99)),
            walk_blend_window_jump_p99=float(np.percentile(jumps[window], 99)),
            walk_blend_window_within_natural_p99=float(np.mean(jumps[window] <= p99)),
        )
    feet = foot_joints(db.names)
    if feet:
        src = [
            foot_skating(
                db.skeleton_motion(db.rotations[a:b], db.root[a:b]).positions(), db.contacts[a:b], feet, 1 / fps
            )
            for a, b in zip(starts[:-1], starts[1:], strict=True)
            if b - a > 1
        ]
        w = np.array([s["contact_fraction"] for s in src])
        out["source_skating_mean_speed"] = float(
            np.average([s["mean_speed"] for s in src], weights=np.maximum(w, 1e-9))
        )
        walk = foot_skating(m.positions(), db.contacts[path][:, : len(feet)], feet, 1 / fps)
        out["walk_skating_mean_speed"] = walk["mean_speed"]
        out["walk_skating_p95_speed"] = walk["p95_speed"]
    return out
