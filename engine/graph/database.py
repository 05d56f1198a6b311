"""Motion databases: clips on one skeleton at one frame rate, and the transitions between them.

A database is a few arrays (see `Database`) plus its settings. It is created from a base
motion, grows by `add_clips` (only pairs that touch the new frames are computed: sigma is
fixed when the database is created, so an incremental add gives exactly what a full build
of the same clips with that sigma gives), and is saved as `.avdb` (engine.graph.avdb):
a zip of .npy arrays written and read with allow_pickle=False, plus a JSON metadata entry
carrying the format version, the settings, and a SHA-256 of every array. `load_database`
checks all of it and raises DatabaseError for a truncated, tampered, foreign or
inconsistent file; nothing in a file is ever executed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from engine import kinematics, quat
from engine import labels as frame_labels
from engine.errors import AvatarError
from engine.motion import Motion

from . import candidates, cleanup, contacts, distances, features, motion_graph, pruning
from .coverage import CLIP_NEAREST

FORMAT = "avatar-motion-database"
VERSION = 2  # 2: labels per frame, the clips' source frame times, bridges (1 is still read)


class DatabaseError(AvatarError, ValueError):
    """A database file or request that cannot be used: `path` and a human `message`."""

    def __init__(self, path: str | os.PathLike | None, message: str) -> None:
        self.path = None if path is None else str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path else message)


#: The points metric's distance scale, metres^2: with sigma 0, sigma = sigma_factor x this.
POINT_SCALE = 0.04


@dataclass(frozen=True)
class Settings:
    """How a database measures and prunes. Lengths of time are seconds.

    metric: "points" (joint positions in the root's facing frame over a window of frames,
    Kovar et al.) or "rotations" (joint angles and velocities, Lee et al.); engine.graph.features.
    joints: the joint weight preset (features.PRESETS); "" is the metric's own (points: body,
    rotations: lee). weights: per-joint overrides on top, by file or canonical name.
    window: points: seconds of motion either side of a frame that its features include.
    sigma: P = exp(-D / sigma). 0 means: points, sigma_factor x POINT_SCALE (a fixed scale);
    rotations, sigma_factor x the mean distance over all the database's clips (recomputed
    when clips are added: `sigma_from_data` records that). Creating resolves it.
    threshold: keep jumps with P above it. nu: rotations: weight of the joint velocities.
    root_weight: weight of the facing-invariant root motion (height, ground velocity, yaw rate).
    prune: "scc" (largest strongly connected component) or "future_cost" (Schoedl et al.).
    max_per_frame: keep at most this many jumps leaving each frame; 0: all; -1 (the default):
    engine.graph.candidates.default_cap for the database's size, resolved as it grows.
    candidates: how the transitions were found, "exact" or "ann" (engine.graph.candidates).
    bridges: connect frames outside the largest strongly connected component to it with
    bridges (engine.synthesis.bridges): transitions under the looser `bridge_threshold`,
    blended over `bridge_blend_time`, kept when the blended cut's velocity jump is at most
    `bridge_quality` x the natural 99th percentile.

    ann_recall, ann_nprobe: what an ANN build measured of itself: its recall estimate (the share
    of a sample of rows' exact transitions it found) and the IVF lists each list searched; -1
    and 0 when not measured (exact builds asked for, files from before). With candidates
    "exact" and an ann_recall, the ANN build fell short of the target and built exact instead."""

    fps: float = 30.0
    sigma_factor: float = 0.1
    sigma: float = 0.0
    threshold: float = 0.3
    nu: float = 0.1
    root_weight: float = 0.0
    weights: tuple[tuple[str, float], ...] = ()
    min_jump: float = 0.2
    max_per_frame: int = -1
    prune: str = "scc"
    contact_height: float = 0.12
    contact_speed: float = 0.7
    blend_time: float = 1.0 / 3.0
    foot_lock: bool = True
    clean: bool = True
    metric: str = "points"
    joints: str = ""
    window: float = 1.0 / 30.0
    sigma_from_data: bool = False
    candidates: str = "exact"
    bridges: bool = True
    bridge_threshold: float = 1e-4
    bridge_blend_time: float = 2.0 / 3.0
    bridge_quality: float = 1.0
    ann_recall: float = -1.0
    ann_nprobe: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "weights", tuple((str(k), float(v)) for k, v in dict(self.weights).items()))
        if not (self.fps > 0 and np.isfinite(self.fps)):
            raise ValueError("fps must be positive")
        if not (0.0 <= self.threshold < 1.0):
            raise ValueError("threshold must be in [0, 1)")
        if self.sigma < 0 or self.sigma_factor <= 0:
            raise ValueError("sigma must be >= 0 and sigma_factor > 0")
        if self.prune not in ("scc", "future_cost"):
            raise ValueError("prune must be 'scc' or 'future_cost'")
        if self.metric not in features.METRICS:
            raise ValueError(f"metric must be one of {', '.join(features.METRICS)}, not {self.metric!r}")
        if self.joints and self.joints not in features.PRESETS:
            raise ValueError(f"joints must be one of {', '.join(features.PRESETS)}, not {self.joints!r}")
        if not (self.window >= 0 and np.isfinite(self.window)) or self.window * self.fps > 30:
            raise ValueError("window must be between 0 and 30 frames")
        if not (self.nu >= 0 and self.root_weight >= 0 and np.isfinite(self.nu) and np.isfinite(self.root_weight)):
            raise ValueError("nu and root_weight must be >= 0")
        if self.max_per_frame < -1:
            raise ValueError("max_per_frame must be >= 0 (or -1: the default cap for the database's size)")
        if self.candidates not in ("exact", "ann"):
            raise ValueError("candidates must be 'exact' or 'ann'")
        if not (0.0 < self.bridge_threshold < 1.0):
            raise ValueError("bridge_threshold must be in (0, 1)")
        if not (self.bridge_blend_time >= 0 and self.bridge_quality > 0):
            raise ValueError("bridge_blend_time must be >= 0 and bridge_quality > 0")
        if not (-1.0 <= self.ann_recall <= 1.0) or self.ann_nprobe < 0:
            raise ValueError("ann_recall must be in [0, 1] (or -1: not measured) and ann_nprobe >= 0")

    @property
    def min_jump_frames(self) -> int:
        return max(1, int(round(self.min_jump * self.fps)))

    @property
    def window_frames(self) -> int:
        return int(round(self.window * self.fps))

    @property
    def preset(self) -> str:
        """The joint weight preset in use."""
        return self.joints or features.DEFAULT_PRESET[self.metric]

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["weights"] = dict(self.weights)
        return d

    @staticmethod
    def from_json(d: dict) -> Settings:
        names = {f.name for f in dataclasses.fields(Settings)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown settings {sorted(unknown)}")
        d = dict(d)
        d["weights"] = tuple(dict(d.get("weights", {})).items())
        d.setdefault("metric", "rotations")  # files from before the points metric
        return Settings(**d)


@dataclass(frozen=True, eq=False)
class Database:
    """Clips and transitions. Frames are numbered database-wide; clip c is frames
    starts[c] .. starts[c+1]-1 (its source: clip_names[c], frames clip_ranges[c] of the file
    at its own rate, before resampling).

    rotations (F, J, 4) local joint rotations; root (F, 3) world root position (metres once
    converted); contacts (F, 2) bool, left and right foot; weights (J,) joint weights in use;
    cand_src / cand_dst / cand_dist: jumps after the threshold, local-maxima, nearby and
    contact rules (engine.graph.motion_graph); counts: transitions left after each rule.
    label_names (L,) and labels (F, L) bool: what each frame is (engine.labels);
    clip_frame_times (C,): each clip's source frame time, seconds (0: not known, a file from
    before labels); bridge_src / bridge_dst / bridge_dist: bridges between strongly connected
    components (engine.synthesis.bridges), blended over settings.bridge_blend_time.
    `graph` (derived) applies the top_k and dead-end rules, adds the bridges and lists
    successors per frame."""

    settings: Settings
    names: tuple[str, ...]
    parents: npt.NDArray[np.int64]  # (J,)
    offsets: npt.NDArray[np.float64]  # (J, 3)
    end_parents: npt.NDArray[np.int64]  # (K,)
    end_offsets: npt.NDArray[np.float64]  # (K, 3)
    orders: tuple[str, ...]
    clip_names: tuple[str, ...]
    clip_ranges: npt.NDArray[np.int64]  # (C, 2)
    starts: npt.NDArray[np.int64]  # (C+1,)
    rotations: npt.NDArray[np.float64]  # (F, J, 4)
    root: npt.NDArray[np.float64]  # (F, 3)
    contacts: npt.NDArray[np.bool_]  # (F, 2)
    weights: npt.NDArray[np.float64]  # (J,)
    cand_src: npt.NDArray[np.int32]  # (T,)
    cand_dst: npt.NDArray[np.int32]  # (T,)
    cand_dist: npt.NDArray[np.float32]  # (T,)
    counts: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    label_names: tuple[str, ...] = ()
    labels: npt.NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), bool))  # (F, L)
    clip_frame_times: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))  # (C,)
    bridge_src: npt.NDArray[np.int32] = field(default_factory=lambda: np.zeros(0, np.int32))
    bridge_dst: npt.NDArray[np.int32] = field(default_factory=lambda: np.zeros(0, np.int32))
    bridge_dist: npt.NDArray[np.float32] = field(default_factory=lambda: np.zeros(0, np.float32))

    def __post_init__(self) -> None:
        F, C = self.rotations.shape[0], len(self.clip_names)
        if self.labels.shape[0] != F and self.labels.size == 0:
            object.__setattr__(self, "labels", np.zeros((F, len(self.label_names)), bool))
        if len(self.clip_frame_times) != C and self.clip_frame_times.size == 0:
            object.__setattr__(self, "clip_frame_times", np.zeros(C))

    # ---- sizes and derived arrays ----------------------------------------------------------
    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def num_clips(self) -> int:
        return len(self.clip_names)

    @property
    def frame_time(self) -> float:
        return 1.0 / self.settings.fps

    @property
    def sigma(self) -> float:
        return self.settings.sigma

    @cached_property
    def clip_of_frame(self) -> np.ndarray:
        return features.clip_ids(self.starts)

    @cached_property
    def features(self) -> np.ndarray:
        return _features(
            self.rotations, self.root, self.starts, self.settings, self.weights, self.offsets, self.parents
        )

    @cached_property
    def graph(self) -> pruning.Graph:
        s = self.settings
        cand = pruning.Candidates(self.cand_src, self.cand_dst, self.cand_dist, self.counts)
        cap = s.max_per_frame if s.max_per_frame >= 0 else candidates.default_cap(self.num_frames)
        extra = (self.bridge_src, self.bridge_dst, self.bridge_dist)
        return pruning.finalize_graph(self.num_frames, self.starts, cand, s.sigma, cap, s.prune, extra=extra)

    @cached_property
    def bridge_set(self) -> frozenset[tuple[int, int]]:
        """The bridges as (source, target) frame pairs."""
        return frozenset(zip(self.bridge_src.tolist(), self.bridge_dst.tolist(), strict=True))

    def label_mask(self, label: str) -> np.ndarray:
        """(F,) bool: the frames that carry `label` (DatabaseError listing the labels if none do)."""
        n = frame_labels.normalize(label)
        if n not in self.label_names:
            have = ", ".join(self.label_names) or "none"
            raise DatabaseError(None, f"no frame is labelled {label[:40]!r}; the database's labels: {have}")
        return self.labels[:, self.label_names.index(n)]

    def frame_labels(self, frame: int) -> tuple[str, ...]:
        return tuple(n for n, on in zip(self.label_names, self.labels[frame].tolist(), strict=True) if on)

    def source_frames(self, frames: npt.ArrayLike) -> np.ndarray:
        """The source frame (the clip file's own numbering) of database frames."""
        f = np.asarray(frames, dtype=np.int64)
        c = self.clip_of_frame[f]
        k = f - self.starts[c]
        a, b = self.clip_ranges[c, 0], self.clip_ranges[c, 1]
        ft = self.clip_frame_times[c]
        n = self.starts[c + 1] - self.starts[c]
        est = n / np.maximum(b - a, 1) / self.settings.fps  # files from before labels: the ratio of lengths
        step = 1.0 / (self.settings.fps * np.where(ft > 0, ft, est))
        return np.minimum(a + np.round(k * step).astype(np.int64), np.maximum(b - 1, a))

    @cached_property
    def facing(self) -> np.ndarray:
        """(F,) heading of the root about +Y, radians (atan2 of the forward x, z)."""
        return quat.yaw(self.rotations[:, 0])

    @cached_property
    def root_velocity(self) -> np.ndarray:
        """(F, 4): root velocity in the frame's own heading frame (x, y, z, per second) and
        yaw rate (rad/s): the motion a steering controller chooses between."""
        r = features.root_features(self.rotations, self.root, self.starts, self.frame_time)
        vel = np.zeros((self.num_frames, 3))
        for c in range(self.num_clips):
            a, b = int(self.starts[c]), int(self.starts[c + 1])
            if b - a >= 2:
                vel[a:b] = np.gradient(self.root[a:b], self.frame_time, axis=0)
        local = quat.rotate(quat.from_yaw(-self.facing), vel)
        return np.concatenate((local, r[:, 3:4]), axis=1)

    def stage_counts(self) -> dict:
        """Transitions left after each pruning rule, in order (motion_graph.STAGES)."""
        out = {k: int(v) for k, v in self.counts.items()}
        out.update(self.graph.counts)
        return out

    def skeleton_motion(self, rotations: np.ndarray, root: np.ndarray) -> Motion:
        """A Motion on this database's skeleton (BVH channels: root 6, others 3)."""
        ch = tuple(
            (("Xposition", "Yposition", "Zposition") if j == 0 else ())
            + tuple(a + "rotation" for a in (self.orders[j] or "ZXY"))
            for j in range(len(self.names))
        )
        return Motion(
            self.names,
            self.parents,
            self.offsets,
            ch,
            rotations,
            root,
            self.frame_time,
            self.end_parents,
            self.end_offsets,
        )


def _features(
    rotations: np.ndarray,
    root: np.ndarray,
    starts: np.ndarray,
    s: Settings,
    weights: np.ndarray,
    offsets: np.ndarray,
    parents: np.ndarray,
    positions: np.ndarray | None = None,
) -> np.ndarray:
    """The feature rows of frames on the database's skeleton (offsets, parents), per s.metric.
    positions: the frames' world joint positions on that skeleton, if already known."""
    if s.metric == "points":
        if positions is None:
            _, positions = kinematics.forward_kinematics(rotations, root, offsets, parents)
        return features.point_features(
            positions, rotations, root, starts, 1.0 / s.fps, weights, s.window_frames, s.root_weight
        )
    return features.frame_features(rotations, root, starts, 1.0 / s.fps, weights, s.nu, s.root_weight)


def _weights(names: tuple[str, ...] | list[str], s: Settings, flips: set[str]) -> np.ndarray:
    w = features.joint_weights(names, dict(s.weights), s.preset)
    w[[names.index(n) for n in flips if n in names]] = 0.0
    return w


def _flipped(db: Database) -> set[str]:
    """Joints the database weighs 0 because they flip (the preset or overrides weigh them more)."""
    w = features.joint_weights(db.names, dict(db.settings.weights), db.settings.preset)
    return {db.names[j] for j in np.flatnonzero((w > 0) & (db.weights == 0))}


def flip_note(joint: str) -> str:
    """What a flipping joint (engine.graph.cleanup) means for the person building the database."""
    return (
        f"joint {joint} jumps by more than 90 degrees from one frame to the next in these clips (as joints that were "
        "never captured, like CMU's thumbs, do): it is left out of the frame comparison, so that it cannot hide good "
        "transitions; the motion still shows it as captured"
    )


def _warnings(flips: set[str], notes: list[str]) -> tuple[str, ...]:
    return tuple(flip_note(n) for n in sorted(flips)) + tuple(notes)


def _resolve_sigma(s: Settings, X: np.ndarray, starts: np.ndarray) -> tuple[float, bool]:
    """(sigma, whether it depends on the clips)."""
    if s.sigma > 0 and not s.sigma_from_data:
        return float(s.sigma), False
    if s.metric == "points":
        return float(s.sigma_factor * POINT_SCALE), False
    sigma = s.sigma_factor * distances.mean_distance(X, starts)
    if not sigma > 0:
        raise DatabaseError(None, "the clips do not move: their mean frame distance is 0")
    return float(sigma), True


# ---- preparing clips -------------------------------------------------------------------------
def prepare_clip(motion: Motion, settings: Settings) -> tuple[list[tuple[Motion, tuple[int, int]]], tuple[str, ...]]:
    """Clean, convert to the maximal skeleton and resample one clip.

    Returns the kept segments [(motion at settings.fps, (start, stop) source frames)] and
    the names of joints found to flip. Outlier frames (e.g. a synthetic T-pose) are cut out;
    the clip is split around interior ones."""
    from engine.retarget.maximal import to_maximal

    m = to_maximal(motion)
    flips: tuple[str, ...] = ()
    segments = [(0, m.num_frames)]
    if settings.clean:
        c = cleanup.clean_clip(m.rotations)
        flips = tuple(m.names[j] for j in c.flipping_joints)
        segments = list(c.segments)
    out = []
    for a, b in segments:
        seg = _resample(m.slice(a, b), settings.fps)
        if seg.num_frames >= 2:
            out.append((seg, (a, b)))
    return out, flips


def _resample(m: Motion, fps: float) -> Motion:
    from engine.retarget.resample import resample

    return m if abs(m.fps - fps) < 1e-6 * fps else resample(m, fps)


def _clip_contacts(m: Motion, s: Settings) -> np.ndarray:
    feet = contacts.foot_joints(m.names)
    leg = contacts.leg_length(m.names, m.parents, m.offsets)
    c = contacts.foot_contacts(m.positions(), feet, m.frame_time, leg, s.contact_height, s.contact_speed)
    out = np.zeros((m.num_frames, 2), dtype=bool)
    out[:, : c.shape[1]] = c
    return out


def _walk_in_place(m: Motion, label: str) -> tuple[Motion, str | None]:
    """A clip that walks in place gets the root motion its planted feet imply (and a note)."""
    feet = contacts.foot_joints(m.names)
    if not feet or m.num_frames < 3:
        return m, None
    leg = contacts.leg_length(m.names, m.parents, m.offsets)
    belt = cleanup.in_place_speed(m.positions(), m.root, feet, m.frame_time, leg)
    if belt is None:
        return m, None
    root = m.root - belt[None, :] * (np.arange(m.num_frames) * m.frame_time)[:, None]
    speed = float(np.linalg.norm(belt))
    return m.with_root(
        root
    ), f"clip {label} walks in place: given the root motion its planted feet imply ({speed:.2g}/s)"


# ---- create and add --------------------------------------------------------------------------
#: progress(fraction, what): told how a build goes, from the building thread; raising from it cancels.
Progress = Callable[[float, str], object]
#: sidecar label ranges per clip name (engine.labels), in the clip's own frame numbering
ClipLabels = Mapping[str, Sequence[frame_labels.LabelRange]]


class _Row(NamedTuple):
    """A clip (or one usable segment of it) as it goes into a database. motion None: a clip
    kept from an earlier database (add_clips' full rebuild)."""

    name: str
    motion: Any  # Motion | None
    rng: tuple[int, int]  # source frames (first, stop)
    frame_time: float  # the source's frame time (0: not known)
    labels: dict[str, np.ndarray]  # label -> (frames,) bool


def _row_labels(
    name: str, n: int, rng: tuple[int, int], frame_time: float, fps: float, ranges: Sequence[frame_labels.LabelRange]
) -> dict[str, np.ndarray]:
    """The labels of a segment's n frames: its category everywhere, the sidecar's on their ranges."""
    out: dict[str, np.ndarray] = {}
    cat = frame_labels.category(name)
    if cat:
        out[cat] = np.ones(n, bool)
    if ranges:
        src = rng[0] + np.round(np.arange(n) / (fps * frame_time)).astype(np.int64)
        src = np.minimum(src, max(rng[1] - 1, rng[0]))
        for r in ranges:
            m = (src >= r.start) & (src < r.end)
            out[r.label] = out.get(r.label, np.zeros(n, bool)) | m
    return out


#: clips a build left out: (name, why), filled in when a caller asks for the build to go on without them
LeftOut = list[tuple[str, str]]


def _prepare_all(
    clips: list[tuple[str, Motion]],
    settings: Settings,
    progress: Progress | None = None,
    labels: ClipLabels | None = None,
    left_out: LeftOut | None = None,
    existing: Database | None = None,
    duplicates: dict[int, str] | None = None,
) -> tuple[list[_Row], set[str], list[str], list[str]]:
    """The clips prepared (prepare_clip) as rows with their labels, the joints that flip, notes
    to keep on the database (clips that walk in place), and notes on copies left out (`_once`).
    left_out: as for create_database."""
    rows: list[_Row] = []
    owner: list[int] = []
    flips: set[str] = set()
    notes: list[str] = []
    unusable: set[int] = set()

    def one(clip: tuple[str, Motion]) -> tuple[list[tuple[_Row, str | None]], tuple[str, ...]] | str:
        name, motion = clip
        try:
            segs, f = prepare_clip(motion, settings)
        except ValueError as exc:  # engine.ConversionError: not a humanoid we can convert
            if left_out is None:
                raise DatabaseError(name, f"cannot add this clip: {exc}") from exc
            return f"cannot add this clip: {exc}"
        ranges = (labels or {}).get(name, ())
        ft = float(motion.frame_time)
        out = []
        for k, (m, rng) in enumerate(segs):
            label = name if len(segs) == 1 else f"{name}#{k}"
            note = None
            if settings.clean:
                m, note = _walk_in_place(m, label)
            m.positions()  # computed here, in parallel: features and contacts use them
            row = _Row(label, m, rng, ft, _row_labels(name, m.num_frames, rng, ft, settings.fps, ranges))
            out.append((row, note))
        return out, f

    # clips are prepared on a thread pool (numpy releases the GIL), in order as they finish
    with ThreadPoolExecutor(min(distances.default_workers(), max(len(clips), 1))) as pool:
        futures = [pool.submit(one, c) for c in clips]
        try:
            for n, fut in enumerate(futures):
                if progress is not None:
                    progress(0.3 * n / max(len(clips), 1), f"converting {clips[n][0]}")
                got = fut.result()
                if isinstance(got, str):
                    assert left_out is not None
                    left_out.append((clips[n][0], got))
                    unusable.add(n)
                    continue
                segs, f = got
                flips.update(f)
                for row, note in segs:
                    if note:
                        notes.append(note)
                    rows.append(row)
                    owner.append(n)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
    copies: list[str] = []
    rows, owner = _once(rows, owner, existing, copies)
    if duplicates is not None:
        kept = set(owner) | unusable
        duplicates.update({n: name for n, (name, _) in enumerate(clips) if n not in kept})
    return rows, flips, notes, copies


def _content(rotations: np.ndarray, root: np.ndarray) -> tuple[int, str]:
    """A clip's frames as a key: (frames, SHA-256 of its rotations and root positions)."""
    h = hashlib.sha256()
    for a in (rotations, root):
        h.update(np.ascontiguousarray(a, dtype=np.float64).reshape(-1).view(np.uint8).data)
    return len(rotations), h.hexdigest()


def _once(rows: list[_Row], owner: list[int], db: Database | None, notes: list[str]) -> tuple[list[_Row], list[int]]:
    """Rows whose frames are identical to those of an earlier row, or of a clip already in db,
    go in once: the copies are left out, each with a note (a copy would only add transitions
    of distance 0 between the same frames). Prepared frames are compared, so the same file
    given twice, a copy under another name and a clip that is already in db all count."""
    lengths = {r.motion.num_frames for r in rows}
    held: dict[tuple[int, str], str] = {}
    if db is not None:
        for c, name in enumerate(db.clip_names):
            a, b = int(db.starts[c]), int(db.starts[c + 1])
            if b - a in lengths:
                held.setdefault(_content(db.rotations[a:b], db.root[a:b]), f"{name}, already in the database")
    out, out_owner = [], []
    for row, n in zip(rows, owner, strict=True):
        label, m = row.name, row.motion
        key = _content(m.rotations, m.root)
        if key in held:
            same = "is given twice" if held[key] == label else f"has the same frames as {held[key]}"
            notes.append(f"clip {label} {same}: it went in once")
            continue
        held[key] = label
        out.append(row)
        out_owner.append(n)
    return out, out_owner


def create_database(
    base: Motion | Iterable[tuple[str, Motion]],
    settings: Settings | None = None,
    name: str = "base",
    progress: Progress | None = None,
    method: str = "exact",
    scheduler: str | None = None,
    seed: int = 0,
    labels: ClipLabels | None = None,
    left_out: LeftOut | None = None,
    notes: list[str] | None = None,
    duplicates: dict[int, str] | None = None,
) -> Database:
    """A database from clips (a Motion, or a list of (name, Motion)); the first fixes the skeleton.
    Frames carry their clip's category (engine.labels.category) and the ranges `labels`
    gives per clip name (a sidecar's: engine.labels.clip_ranges).

    progress(fraction, what), if given, is called as the work goes on (from the calling
    thread); an exception raised from it stops the build and propagates (a cancel).
    method: how transitions are found, "exact", "ann" or "auto" (engine.graph.candidates);
    scheduler: a Dask scheduler address for an exact build on a cluster; seed: ANN's seed.
    A max_per_frame of -1 is the default cap for the database's size (Database.graph).
    left_out: if given, a clip that cannot be converted is listed there (name, why) and the build
    goes on without it; otherwise it stops the build (DatabaseError naming the clip).
    A clip whose frames are identical to an earlier clip's goes in once: notes, if given, gets
    a line for each copy left out, and duplicates {index in clips: name} the clips left out."""
    settings = settings or Settings()
    if method not in candidates.METHODS:
        raise ValueError(f"candidates must be one of {', '.join(candidates.METHODS)}, not {method!r}")
    if method == "ann" and scheduler:
        raise ValueError("a Dask scheduler runs exact builds: use --candidates exact with --scheduler")
    clips = [(name, base)] if isinstance(base, Motion) else list(base)
    rows, flips, kept_notes, copies = _prepare_all(clips, settings, progress, labels, left_out, duplicates=duplicates)
    if notes is not None:
        notes.extend(copies)
    if not rows:
        raise DatabaseError(None, "the clips have no usable frames")
    m0 = rows[0].motion
    empty = _empty(settings, m0, _weights(m0.names, settings, flips), _warnings(flips, kept_notes))
    rot, root, starts = _stack(empty, rows)
    settings = dataclasses.replace(settings, candidates=candidates.resolve_method(method, int(starts[-1])))
    X = _features(rot, root, starts, settings, empty.weights, m0.offsets, m0.parents, _positions(rows, m0))
    sigma, from_data = _resolve_sigma(settings, X, starts)
    empty = dataclasses.replace(empty, settings=dataclasses.replace(settings, sigma=sigma, sigma_from_data=from_data))
    return _append(empty, rows, progress, X, scheduler=scheduler, seed=seed)


def _empty(settings: Settings, m0: Motion, weights: np.ndarray, warnings: tuple[str, ...]) -> Database:
    return Database(
        settings,
        m0.names,
        m0.parents,
        m0.offsets,
        m0.end_parents,
        m0.end_offsets,
        m0.rotation_orders,
        (),
        np.zeros((0, 2), np.int64),
        np.zeros(1, np.int64),
        np.zeros((0, len(m0.names), 4)),
        np.zeros((0, 3)),
        np.zeros((0, 2), bool),
        weights,
        np.zeros(0, np.int32),
        np.zeros(0, np.int32),
        np.zeros(0, np.float32),
        {k: 0 for k in motion_graph.STAGES[:5]},
        warnings,
    )


def add_clips(
    db: Database,
    clips: Iterable[tuple[str, Motion]],
    progress: Progress | None = None,
    notes: list[str] | None = None,
    labels: ClipLabels | None = None,
    left_out: LeftOut | None = None,
    duplicates: dict[int, str] | None = None,
) -> Database:
    """The database `create_database` would build from db's clips and these: [(name, Motion)]
    (labels: as for create_database; the database's bridges are dropped: find them again).

    Incremental where that is exact: when the joint weights and sigma stay the same, only
    pairs that touch the new frames are computed. sigma changes when it is derived from the
    clips (the rotations metric's sigma_factor x mean distance), and the weights when an added
    clip has a flipping joint that counted so far; then every distance is computed again.
    notes, if given, gets a plain-words line saying which happened. progress, left_out: as for create.
    A clip whose frames are identical to a clip already in db (or to an earlier one of these)
    goes in once, as for create (notes and duplicates)."""
    s = db.settings
    rows, flips, clip_notes, copies = _prepare_all(
        list(clips), s, progress, labels, left_out, existing=db, duplicates=duplicates
    )
    if notes is not None:
        notes.extend(copies)
    db = drop_bridges(db)
    for label, m, *_ in rows:
        if tuple(m.names) != db.names or not np.array_equal(m.parents, db.parents):
            raise DatabaseError(
                None, f"{label}: its skeleton differs from the database's ({len(m.names)} joints vs {len(db.names)})"
            )
    if not rows:
        return db
    all_flips = _flipped(db) | set(flips)
    weights = _weights(db.names, s, all_flips)
    old_notes = [w for w in db.warnings if not w.startswith("joint ")]  # flip notes, made again below
    warnings = _warnings(all_flips, old_notes + clip_notes)
    rot, root, starts = _stack(db, rows)
    same_weights = np.array_equal(weights, db.weights)
    if same_weights:
        n0 = db.num_frames
        new = _features(
            rot[n0:], root[n0:], starts[db.num_clips :] - n0, s, weights, db.offsets, db.parents, _positions(rows, db)
        )
        X = np.concatenate((db.features, new)) if n0 else new
    else:
        X = _features(rot, root, starts, s, weights, db.offsets, db.parents)
    sigma, from_data = _resolve_sigma(s, X, starts)
    if same_weights and sigma == s.sigma:
        if notes is not None:
            notes.append(f"only the distances that involve the new frames were computed (sigma stays {sigma:.4g})")
        grow = dataclasses.replace(db, warnings=warnings)
        if CLIP_NEAREST in db.__dict__:  # measured by the build that made db: the new pairs add to it
            grow.__dict__[CLIP_NEAREST] = db.__dict__[CLIP_NEAREST]
        return _append(grow, rows, progress, X)
    if notes is not None:
        why = (
            []
            if same_weights
            else ["an added clip has a joint that jumps between frames, now left out of the comparison"]
        )
        if sigma != s.sigma:
            why.append(
                f"sigma changed from {s.sigma:.4g} to {sigma:.4g} (sigma_factor x the mean distance of all clips)"
            )
        notes.append("every distance was computed again: " + "; ".join(why))
    old = [
        _Row(n, None, (int(rng[0]), int(rng[1])), float(ft), {})
        for n, rng, ft in zip(db.clip_names, db.clip_ranges, db.clip_frame_times, strict=True)
    ]
    empty = dataclasses.replace(
        db,
        settings=dataclasses.replace(s, sigma=sigma, sigma_from_data=from_data),
        weights=weights,
        warnings=warnings,
        clip_names=(),
        clip_ranges=np.zeros((0, 2), np.int64),
        starts=np.zeros(1, np.int64),
        rotations=np.zeros((0, len(db.names), 4)),
        root=np.zeros((0, 3)),
        contacts=np.zeros((0, 2), bool),
        cand_src=np.zeros(0, np.int32),
        cand_dst=np.zeros(0, np.int32),
        cand_dist=np.zeros(0, np.float32),
        counts={k: 0 for k in motion_graph.STAGES[:5]},
        label_names=(),
        labels=np.zeros((0, 0), bool),
        clip_frame_times=np.zeros(0),
    )
    empty.__dict__.pop("features", None)
    kept = {n: db.labels[:, k] for k, n in enumerate(db.label_names)}
    return _append(empty, old + rows, progress, X, (db.rotations, db.root, db.contacts, db.starts), kept)


#: Settings that only change the last pruning steps or the blending: no distances to recompute.
RETUNABLE = ("max_per_frame", "prune", "blend_time", "foot_lock")


def retune(db: Database, **changes: Any) -> Database:
    """The database with other RETUNABLE settings (milliseconds: no distances are recomputed).
    Other settings change the distances: build the database again."""
    bad = set(changes) - set(RETUNABLE)
    if bad:
        raise ValueError(f"{sorted(bad)} change the distances; create the database again")
    new = dataclasses.replace(db, settings=dataclasses.replace(db.settings, **changes))
    new.__dict__["features"] = db.features
    return new


def _positions(rows: list[_Row], skeleton: Motion | Database) -> np.ndarray | None:
    """The rows' world joint positions, stacked, when every row is on `skeleton`'s offsets (they
    were computed while preparing the clips: no second forward kinematics); else None."""
    if all(np.array_equal(r.motion.offsets, skeleton.offsets) and r.motion.translations is None for r in rows):
        return np.concatenate([r.motion.positions() for r in rows])
    return None


def _stack(db: Database, rows: list[_Row]) -> tuple[np.ndarray, np.ndarray, npt.NDArray[np.int64]]:
    rot = np.concatenate([db.rotations] + [r.motion.rotations for r in rows])
    root = np.concatenate([db.root] + [r.motion.root for r in rows])
    lengths = [db.num_frames] + [r.motion.num_frames for r in rows]
    starts = np.concatenate((db.starts, db.num_frames + np.cumsum(lengths[1:], dtype=np.int64)))
    assert starts[-1] == sum(lengths)
    return rot, root, starts


def _append(
    db: Database,
    rows: list[_Row],  # motion None for clips kept from `old`
    progress: Progress | None,
    X: np.ndarray,
    old: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
    old_labels: dict[str, np.ndarray] | None = None,
    scheduler: str | None = None,
    seed: int = 0,
) -> Database:
    """db plus clips `rows`; X: the features of all frames. old = (rotations, root, contacts,
    starts) of clips given in rows with motion None (kept from an earlier database, in front
    of the others), old_labels their labels. scheduler, seed: as for create."""
    s = db.settings
    if not rows:
        return db
    fresh = [r for r in rows if r.motion is not None]
    if old is not None:
        k = len(rows) - len(fresh)
        o_rot, o_root, o_cont, o_starts = old
        rot = np.concatenate([o_rot] + [r.motion.rotations for r in fresh])
        root = np.concatenate([o_root] + [r.motion.root for r in fresh])
        lengths = [r.motion.num_frames for r in fresh]
        starts = np.concatenate((o_starts, len(o_rot) + np.cumsum(lengths, dtype=np.int64)))
        cont = np.concatenate([o_cont] + [_clip_contacts(r.motion, s) for r in fresh])
        assert len(o_starts) == k + 1
        base = [(old_labels or {}, len(o_rot))]
    else:
        rot, root, starts = _stack(db, rows)
        cont = np.concatenate([db.contacts] + [_clip_contacts(r.motion, s) for r in rows])
        base = [({n: db.labels[:, c] for c, n in enumerate(db.label_names)}, db.num_frames)]
    names, matrix = _label_matrix(base + [(r.labels, r.motion.num_frames) for r in fresh])
    assert len(X) == len(rot) == starts[-1]
    for r in fresh:  # the features and contacts have the joint positions now: free them
        r.motion.__dict__.pop("_fk", None)
    step = None if progress is None else (lambda f: progress(0.3 + 0.7 * f, "transitions"))
    F = int(starts[-1])
    cap = s.max_per_frame if s.max_per_frame >= 0 else candidates.default_cap(F)
    cand = candidates.build_candidates(
        X,
        starts,
        contacts.contact_state(cont),
        s.sigma,
        s.threshold,
        s.min_jump_frames,
        method=s.candidates,
        scheduler=scheduler,
        new_from=db.num_frames,
        seed=seed,
        progress=step,
        window=s.window_frames if s.metric == "points" and not s.root_weight > 0 else 0,
        cap=cap,
    )
    if cand.ann is not None:  # what the ANN build measured of itself, and whether it built exact instead
        method = "exact" if cand.ann["exact_instead"] else "ann"
        s = dataclasses.replace(
            s, candidates=method, ann_recall=round(cand.ann["recall"], 4), ann_nprobe=cand.ann["nprobe"]
        )
    src = np.concatenate((db.cand_src, cand.src))
    dst = np.concatenate((db.cand_dst, cand.dst))
    dist = np.concatenate((db.cand_dist, cand.dist))
    order = np.lexsort((dist, src))
    counts = {k: int(db.counts.get(k, 0)) + int(cand.counts[k]) for k in cand.counts}
    new = dataclasses.replace(
        db,
        settings=s,
        clip_names=db.clip_names + tuple(r.name for r in rows),
        clip_ranges=np.concatenate((db.clip_ranges, np.array([r.rng for r in rows], np.int64).reshape(-1, 2))),
        clip_frame_times=np.concatenate((db.clip_frame_times, np.array([r.frame_time for r in rows], float))),
        label_names=names,
        labels=matrix,
        starts=starts,
        rotations=rot,
        root=root,
        contacts=cont,
        cand_src=src[order].astype(np.int32),
        cand_dst=dst[order].astype(np.int32),
        cand_dist=dist[order].astype(np.float32),
        counts=counts,
    )
    new.__dict__["features"] = X  # cached_property: already computed
    near = _clip_nearest(db, cand.clip_nearest)
    if near is not None:
        new.__dict__[CLIP_NEAREST] = near  # the coverage report's closest pairs, from the build's own blocks
    return new


def _label_matrix(parts: list[tuple[dict[str, np.ndarray], int]]) -> tuple[tuple[str, ...], np.ndarray]:
    """Label names (sorted) and the (F, L) matrix of consecutive parts [(label -> mask, frames)]."""
    names = tuple(sorted({n for d, _ in parts for n in d}))
    out = np.zeros((sum(n for _, n in parts), len(names)), bool)
    at = 0
    for d, n in parts:
        for k, name in enumerate(names):
            if name in d:
                out[at : at + n, k] = d[name]
        at += n
    return names, out


def drop_bridges(db: Database) -> Database:
    """db without bridges (its clips changed: they are found again for the new graph)."""
    if not len(db.bridge_src):
        return db
    new = dataclasses.replace(
        db,
        bridge_src=np.zeros(0, np.int32),
        bridge_dst=np.zeros(0, np.int32),
        bridge_dist=np.zeros(0, np.float32),
    )
    new.__dict__["features"] = db.features
    return new


def label_summary(db: Database) -> dict[str, dict[str, int]]:
    """Per label: frames, frames in the graph, and clips."""
    alive = db.graph.alive
    cid = db.clip_of_frame
    out = {}
    for k, n in enumerate(db.label_names):
        m = db.labels[:, k]
        out[n] = {
            "frames": int(m.sum()),
            "frames_in_graph": int((m & alive).sum()),
            "clips": int(len(np.unique(cid[m]))),
        }
    return out


def _clip_nearest(db: Database, found: np.ndarray | None) -> np.ndarray | None:
    """The per-clip nearest of db plus new clips: what the build found, combined with db's own
    when only the new pairs were computed (None when either is unknown)."""
    if found is None:
        return None
    if db.num_clips == 0:
        return found
    old = db.__dict__.get(CLIP_NEAREST)
    if old is None:
        return None
    return np.minimum(np.concatenate((old, np.full(len(found) - len(old), np.inf, np.float32))), found)


def describe_candidates(s: Settings) -> dict:
    """How the transitions were found, with what an ANN build measured of itself: method,
    recall_estimate and lists_probed (None when not measured), exact_instead, and `words`."""
    measured = s.ann_recall >= 0
    out = {
        "method": s.candidates,
        "recall_estimate": s.ann_recall if measured else None,
        "lists_probed": s.ann_nprobe if measured else None,
        "exact_instead": bool(measured and s.candidates == "exact"),
    }
    if not measured:
        out["words"] = f"{s.candidates}" + (" (every pair of frames)" if s.candidates == "exact" else "")
    elif s.candidates == "ann":
        out["words"] = (
            f"ann, recall estimate {s.ann_recall:.3f} (rows checked exactly against what it found; "
            f"{s.ann_nprobe} lists probed per list)"
        )
    else:
        out["words"] = (
            f"exact: the ANN build's recall estimate stayed at {s.ann_recall:.3f} with {s.ann_nprobe} lists "
            f"probed, under {candidates.RECALL_TARGET:g}, so every pair was computed instead"
        )
    return out


def describe_database(db: Database) -> dict:
    """Plain figures: clips, frames, transitions (final jumps), stages (rule -> jumps left),
    scc_frames (frames walks can reach), sigma, settings, per-clip rows (frames_in_graph and,
    for a clip with few or none, the reason), per-source totals, and coverage warnings."""
    from . import coverage

    g = db.graph
    cid = db.clip_of_frame
    rows = coverage.clip_coverage(db)
    return {
        "format": FORMAT,
        "version": VERSION,
        "clips": db.num_clips,
        "frames": db.num_frames,
        "joints": len(db.names),
        "fps": db.settings.fps,
        "metric": db.settings.metric,
        "joint_preset": db.settings.preset,
        "transitions": int(len(g.src)),
        "cross_clip_transitions": int(np.count_nonzero(cid[g.src] != cid[g.dst])) if len(g.src) else 0,
        "stages": db.stage_counts(),
        "scc_frames": int(g.alive.sum()),
        "sigma": db.sigma,
        "settings": db.settings.to_json(),
        "candidates": describe_candidates(db.settings),
        "warnings": list(db.warnings),
        "coverage_warnings": coverage.warnings(rows),
        "sources": coverage.source_totals(rows),
        "labels": label_summary(db),
        "bridges": int(len(db.bridge_src)),
        "clip_list": [
            {
                "name": r["name"],
                "source": r["source"],
                "frames": r["frames"],
                "source_frames": [int(x) for x in db.clip_ranges[c]],
                "frames_in_graph": r["frames_in_graph"],
                "transitions_out": r["jumps_out"],
                "transitions_in": r["jumps_in"],
                "why_few": r["reason"],
            }
            for c, r in enumerate(rows)
        ],
    }
