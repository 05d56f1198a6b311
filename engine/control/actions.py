"""Action requests: the way from the frame playing now to the nearest frames of a label.

`plan(db, frame, label)` searches the graph (A*) from `frame` for the cheapest way to a
frame that carries `label` and starts a run of it at least MIN_RUN seconds long. Its
heuristic is each frame's cost to the label over the whole graph, found once per database
and label (a Dijkstra from the label's frames on the reversed graph) and kept; it ignores
the blend windows, so it never overestimates. A step to
the natural successor costs its time; a transition costs its time, JUMP_SECONDS and its
distance over the threshold's (1 at the threshold) x DISTANCE_SECONDS, and is followed by
the blend window before the next (as synthesis's walks are). The search is bounded by the
horizon (seconds of motion ahead), by MAX_EXPANSIONS and by MAX_BRANCH jumps per frame (the
cheapest), never by the size of the graph, so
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

HORIZON = 3.0  # seconds
MIN_RUN = 0.3  # seconds of the label a target frame must start
JUMP_SECONDS = 0.05
DISTANCE_SECONDS = 0.1
MAX_EXPANSIONS = 2500
MAX_BRANCH = 8  # jumps considered per frame: its cheapest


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
        self.dt = db.frame_time
        self.dwell = walk._blend_frames(db) + 1
        br = db.bridge_set
        self.bridge_dwell = walk.bridge_frames(db) + 1
        # per frame: (target, added cost, frames to follow the clip after it or -1 for the natural successor)
        wait = np.full(len(g.targets), self.dwell - 1, np.int64)
        if br:
            long = np.array([(int(a), int(b)) in br for a, b in zip(rows.tolist(), g.targets.tolist(), strict=True)])
            wait[long] = self.bridge_dwell - 1
        wait[g.natural] = -1
        step = (self.dt + cost).tolist()
        tg, wt = g.targets.tolist(), wait.tolist()
        ip = g.indptr.tolist()
        # the natural successor first, then the cheapest MAX_BRANCH jumps (rows keep that order)
        k = MAX_BRANCH + 1
        self.edges = [
            list(zip(tg[a : min(b, a + k)], step[a : min(b, a + k)], wt[a : min(b, a + k)], strict=True))
            for a, b in zip(ip[:-1], ip[1:], strict=True)
        ]
        self.targets_of: dict[str, list[bool]] = {}
        self.fields: dict[str, np.ndarray] = {}
        self.F = db.num_frames
        self.rows, self.cols, self.weights = rows, g.targets, np.maximum(self.dt + cost, 1e-9)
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

    def field(self, label: str) -> np.ndarray:
        """(F,) the cost from each frame to the nearest goal frame of `label` over the whole graph
        (a Dijkstra from the goals on the reversed graph, once per database and label): the
        search's heuristic."""
        h = self.fields.get(label)
        if h is None:
            from scipy.sparse import csr_matrix
            from scipy.sparse.csgraph import dijkstra

            goals = np.flatnonzero(self.goal(label))
            if not len(goals):
                h = np.full(self.F, np.inf)
            else:
                G = csr_matrix((self.weights, (self.rows, self.cols)), shape=(self.F, self.F))
                h = dijkstra(G.T.tocsr(), indices=goals, min_only=True)
            self.fields[label] = h
        return h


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
    h = ix.field(n)
    if not np.isfinite(h[frame]):
        raise Unreachable(f"{n} cannot be reached from here: no way through the graph leads to a run of it")
    if h[frame] > horizon + 0.5:
        raise Unreachable(f"{n} is {h[frame]:.1f} s away from here through the graph, beyond the {horizon:g} s horizon")
    hl = h.tolist() if len(h) <= 20_000 else None
    edges = ix.edges
    # A*: cost so far + the whole graph's cost-to-go (it ignores the blend windows: a lower bound)
    heap = [(float(h[frame]), 0.0, 0, frame, dwell_left)]
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    best: dict[int, float] = {frame: 0.0}
    expansions = 0
    push, pop = heapq.heappush, heapq.heappop
    while heap and expansions < MAX_EXPANSIONS:
        _, c, t, f, wait = pop(heap)
        if c > best[f] + 1e-12:
            continue
        expansions += 1
        if goal[f] and t > 0:
            return _plan(n, frame, f, t, c, parent, ix.dt)
        if t >= H:
            continue
        out = edges[f]
        through = wait > 0 and out[0][2] < 0  # following the clip through a blend
        for g, step, w in out:
            if w < 0:
                nw = wait - 1 if wait > 0 else 0
            elif through:
                continue
            else:
                nw = w
            nc = c + step
            if nc < best.get(g, 1e300) - 1e-12:
                best[g] = nc
                parent[(g, t + 1)] = (f, t)
                push(heap, (nc + (hl[g] if hl is not None else float(h[g])), nc, t + 1, g, nw))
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
