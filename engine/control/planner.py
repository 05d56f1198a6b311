"""Action requests: the way from the frame playing now to the nearest frames of a label.

`plan(db, frame, label)` searches the graph (Dijkstra) from `frame` for the cheapest way to a
frame that carries `label` and starts a run of it at least MIN_RUN seconds long. A step to
the natural successor costs its time; a transition costs its time, JUMP_SECONDS and its
distance over the threshold's (1 at the threshold) x DISTANCE_SECONDS, and is followed by
the blend window before the next (as synthesis's walks are). The search is bounded by the
horizon (seconds of motion ahead) and by MAX_EXPANSIONS, never by the size of the graph, so
a decision costs the same at 1,000 or 100,000 frames.

A label that cannot be reached says why: not in the database, no frame of it in the graph,
or not within the horizon from here.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from engine import labels as frame_labels
from engine.errors import AvatarError
from engine.graph.database import Database
from engine.synthesis import walk

HORIZON = 4.0  # seconds
MIN_RUN = 0.3  # seconds of the label a target frame must start
JUMP_SECONDS = 0.1
DISTANCE_SECONDS = 0.2
MAX_EXPANSIONS = 4000


class Unreachable(AvatarError, ValueError):
    """An action that cannot be reached from here, and why."""


@dataclass(frozen=True)
class Plan:
    """The way to a label: `path` the database frames to show after `frame` (the first frame
    of the label last), `seconds` until that frame shows, `cost` the search's, `label`."""

    label: str
    frame: int
    path: np.ndarray
    seconds: float
    cost: float


class _Index:
    """Per database and label: successor lists as Python lists and where labelled runs start."""

    def __init__(self, db: Database) -> None:
        g = db.graph
        self.indptr = g.indptr.tolist()
        self.targets = g.targets.tolist()
        self.natural = g.natural.tolist()
        dmax = -db.sigma * np.log(db.settings.threshold)
        cost = np.zeros(len(g.targets))
        rows = np.repeat(np.arange(db.num_frames), np.diff(g.indptr))
        jump = ~g.natural
        # each edge's distance: find it in the final jumps (sorted by (src, dist))
        d = np.zeros(len(g.targets))
        if jump.any():
            key = rows[jump].astype(np.int64) * (db.num_frames + 1) + g.targets[jump]
            ref = g.src.astype(np.int64) * (db.num_frames + 1) + g.dst
            order = np.argsort(ref, kind="stable")
            at = order[np.searchsorted(ref[order], key)]
            d[jump] = g.dist[at]
        cost[jump] = JUMP_SECONDS + DISTANCE_SECONDS * d[jump] / max(dmax, 1e-12)
        self.cost = cost.tolist()
        self.dt = db.frame_time
        self.dwell = walk._blend_frames(db) + 1
        br = db.bridge_set
        self.long = [(int(a), int(b)) in br for a, b in zip(rows.tolist(), g.targets.tolist(), strict=True)]
        self.bridge_dwell = walk.bridge_frames(db) + 1
        self.targets_of: dict[str, list[bool]] = {}
        self.db = db

    def goal(self, label: str) -> list[bool]:
        """Per frame: it carries `label` and the next MIN_RUN seconds do too (naturally)."""
        hit = self.targets_of.get(label)
        if hit is None:
            db = self.db
            m = db.label_mask(label) & db.graph.alive
            need = max(1, int(round(MIN_RUN * db.settings.fps)))
            nat = np.zeros(db.num_frames + 1, bool)
            rows = np.repeat(np.arange(db.num_frames), np.diff(db.graph.indptr))
            nat[rows[db.graph.natural]] = True
            run = np.zeros(db.num_frames + 1, np.int64)  # labelled frames from f on, naturally
            for f in range(db.num_frames - 1, -1, -1):
                run[f] = (run[f + 1] + 1 if nat[f] else 1) if m[f] else 0
            hit = (run[: db.num_frames] >= need).tolist()
            self.targets_of[label] = hit
        return hit


def _index(db: Database) -> _Index:
    ix = db.__dict__.get("_planner_index")
    if ix is None:
        ix = _Index(db)
        db.__dict__["_planner_index"] = ix
    return ix


def check_label(db: Database, label: str) -> str:
    """The label as stored; Unreachable when the database has none of it in its graph."""
    n = frame_labels.normalize(label)
    if n not in db.label_names:
        raise Unreachable(f"no {label[:40]!r} in this database; its labels: {', '.join(db.label_names) or 'none'}")
    if not (db.label_mask(n) & db.graph.alive).any():
        raise Unreachable(f"no {n} frame is in the graph walks use (see the Databases screen's coverage)")
    return n


def plan(db: Database, frame: int, label: str, horizon: float = HORIZON, dwell_left: int = 0) -> Plan:
    """The cheapest way from `frame` to a run of `label` (see the module docstring).
    dwell_left: frames the walk must still follow its clip before it may jump (a blend running)."""
    n = check_label(db, label)
    ix = _index(db)
    goal = ix.goal(n)
    if goal[frame]:
        return Plan(n, frame, np.zeros(0, np.int64), 0.0, 0.0)
    H = int(round(horizon / ix.dt))
    indptr, targets, natural, cost, long = ix.indptr, ix.targets, ix.natural, ix.cost, ix.long
    # state: (cost, frames ahead, frame, frames before a jump is allowed); parents by (frame, ahead)
    heap = [(0.0, 0, frame, dwell_left)]
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    best: dict[int, float] = {frame: 0.0}
    expansions = 0
    while heap and expansions < MAX_EXPANSIONS:
        c, t, f, wait = heapq.heappop(heap)
        if c > best.get(f, np.inf) + 1e-12:
            continue
        expansions += 1
        if goal[f] and t > 0:
            return _plan(n, frame, f, t, c, parent, ix.dt)
        if t >= H:
            continue
        for e in range(indptr[f], indptr[f + 1]):
            g = targets[e]
            if natural[e]:
                nc, nw = c + ix.dt, max(wait - 1, 0)
            elif wait > 0 and natural[indptr[f]]:
                continue  # following the clip through a blend
            else:
                nc, nw = c + ix.dt + cost[e], (ix.bridge_dwell if long[e] else ix.dwell) - 1
            if nc < best.get(g, np.inf) - 1e-12:
                best[g] = nc
                parent[(g, t + 1)] = (f, t)
                heapq.heappush(heap, (nc, t + 1, g, nw))
    why = "within the search's budget" if expansions >= MAX_EXPANSIONS else f"within {horizon:g} s"
    raise Unreachable(f"{n} cannot be reached from here {why}: no transition leads to it in time")


def _plan(label: str, start: int, f: int, t: int, c: float, parent: dict, dt: float) -> Plan:
    path = [f]
    key = (f, t)
    while key in parent:
        key = parent[key]
        if key[1] == 0:
            break
        path.append(key[0])
    path.reverse()
    return Plan(label, start, np.asarray(path, np.int64), t * dt, c)
