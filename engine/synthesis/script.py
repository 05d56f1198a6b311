"""Scripts: motion that follows a timeline of labels (Arikan, Forsyth & O'Brien 2003,
"Motion synthesis from annotations"), found by a dynamic program over frames and time.

A script is a comma-separated list of `LABEL SECONDS` items, e.g. "walk 4, run 3, jump,
walk 3"; a bare label means one occurrence of it (as long as the database's typical run of
that label: the median length of its labelled runs, between 0.5 and 2 s). It becomes a
timeline: the label wanted at each output frame.

The program. The state at output time t is the database frame shown. From frame i the
motion either goes on to i + 1 (cost 0) or takes a transition i -> j of the graph and
then follows j's clip for the blend window and one frame (a bridge's longer window for a
bridge), or to the clip's last frame in the graph when that comes sooner. Each output frame
shown costs MISMATCH when it does not carry the label wanted then; each transition costs
JUMP + its distance over the threshold's distance (1 at the threshold). The start frame
is free, and `seed` adds a small seeded jitter (up to JITTER) to the start and transition
costs, so seeds give different motion and each seed the same. The cheapest path over the
whole timeline wins (Viterbi with back-pointers: time x frames memory, refused over
MAX_STATES). A cut whose blended velocity jump goes over the natural 99th percentile of
the clips is banned and the program run again (up to REPAIRS times), so cuts stay natural.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from engine import labels as frame_labels
from engine.errors import AvatarError
from engine.graph.database import Database
from engine.motion import Motion

from . import walk

MISMATCH = 1.0
JUMP = 0.5
JITTER = 0.05
REPAIRS = 8
MAX_STATES = 20_000_000  # output frames x database frames the program may hold
BARE = (0.5, 2.0)  # seconds: a bare label's length, from the database's runs of it, within these


class ScriptError(AvatarError, ValueError):
    """A script that cannot be played: what is wrong and what to write."""


@dataclass(frozen=True)
class Item:
    label: str
    seconds: float | None  # None: one occurrence


_ITEM = re.compile(r"\s*([^\s,]+)(?:\s+([0-9]*\.?[0-9]+)\s*s?)?\s*")


def parse_script(text: str) -> tuple[Item, ...]:
    """'walk 4, run 3, jump' -> items; ScriptError naming the item that cannot be read."""
    items = []
    for part in text.split(","):
        if not part.strip():
            raise ScriptError(
                f"--script {text[:80]!r}: an empty item; write LABEL SECONDS items separated by commas, "
                "e.g. walk 4, run 3, jump"
            )
        m = _ITEM.fullmatch(part)
        if m is None:
            raise ScriptError(
                f"--script item {part.strip()[:40]!r}: write LABEL SECONDS (e.g. run 3) or a bare LABEL (e.g. jump)"
            )
        try:
            label = frame_labels.check_label(m[1], "--script: ")
        except frame_labels.LabelError as exc:
            raise ScriptError(str(exc)) from None
        secs = float(m[2]) if m[2] else None
        if secs is not None and not 0 < secs <= 3600:
            raise ScriptError(f"--script item {part.strip()[:40]!r}: seconds must be more than 0 and at most 3600")
        items.append(Item(label, secs))
    return tuple(items)


def bare_seconds(db: Database, label: str) -> float:
    """How long one occurrence of `label` lasts: the median of its runs in the graph (clamped to BARE)."""
    m = db.label_mask(label) & db.graph.alive
    m = m & ~np.isin(np.arange(db.num_frames), db.starts[1:-1] - 1) if db.num_clips > 1 else m
    edges = np.flatnonzero(np.diff(np.concatenate(([0], m.astype(np.int8), [0]))))
    runs = edges[1::2] - edges[::2]
    secs = float(np.median(runs)) / db.settings.fps if len(runs) else BARE[1]
    return float(np.clip(secs, *BARE))


def timeline(db: Database, items: tuple[Item, ...]) -> tuple[np.ndarray, tuple[str, ...]]:
    """(T,) index into the returned labels of the label wanted at each output frame.
    ScriptError, listing the database's labels, for a label no frame in the graph carries."""
    alive = db.graph.alive
    names: list[str] = []
    out = []
    for it in items:
        if it.label not in db.label_names or not (db.label_mask(it.label) & alive).any():
            have = [n for k, n in enumerate(db.label_names) if (db.labels[:, k] & alive).any()]
            raise ScriptError(
                f"--script: no frame in the database's graph is labelled {it.label!r}; "
                f"its labels: {', '.join(have) or 'none'}"
            )
        if it.label not in names:
            names.append(it.label)
        secs = it.seconds if it.seconds is not None else bare_seconds(db, it.label)
        out.append(np.full(max(1, int(round(secs * db.settings.fps))), names.index(it.label)))
    return np.concatenate(out), tuple(names)


@dataclass(frozen=True)
class ScriptResult:
    path: np.ndarray  # (T,) database frames
    want: np.ndarray  # (T,) label index wanted
    labels: tuple[str, ...]
    cost: float
    banned: int  # transitions banned because their cut was not natural
    motion: Motion


def _edges(db: Database, banned: set[tuple[int, int]]):
    g = db.graph
    keep = np.array([(int(i), int(j)) not in banned for i, j in zip(g.src, g.dst, strict=True)], bool)
    src, dst, dist = g.src[keep].astype(np.int64), g.dst[keep].astype(np.int64), g.dist[keep].astype(float)
    br = db.bridge_set
    long = np.array([(int(i), int(j)) in br for i, j in zip(src, dst, strict=True)], bool)
    d = np.where(long, walk.bridge_frames(db), walk._blend_frames(db)) + 1
    return src, dst, dist, d


def solve(
    db: Database,
    want: np.ndarray,
    names: tuple[str, ...],
    seed: int = 0,
    banned: frozenset[tuple[int, int]] = frozenset(),
) -> tuple[np.ndarray, float]:
    """The cheapest path (T,) of database frames for the timeline `want` (indices into `names`)."""
    g = db.graph
    F, T = db.num_frames, len(want)
    if T * F > MAX_STATES:
        raise ScriptError(
            f"--script: {T:,} output frames x {F:,} database frames is more than the program holds "
            f"({MAX_STATES:,}); write a shorter script"
        )
    rng = np.random.default_rng(seed)
    alive = g.alive
    big = 1e9
    # miss[l][f]: 0 when frame f carries label l; frames outside the graph are never entered
    n_labels = len(names)
    lab = db.labels[:, [db.label_names.index(n) for n in names]]
    miss = np.where(lab.T, 0.0, MISMATCH)
    miss[:, ~alive] = big
    cm = np.concatenate((np.zeros((n_labels, 1)), np.cumsum(miss, axis=1)), axis=1)
    # natural edges f -> f + 1 of the graph
    nat_ok = np.zeros(F, bool)
    nat_e = np.flatnonzero(g.natural)
    rows = np.repeat(np.arange(F), np.diff(g.indptr))
    nat_ok[rows[nat_e]] = True  # f -> f + 1 exists
    src, dst, dist, dwell = _edges(db, set(banned))
    # a jump is followed by `dwell` natural frames: j .. j + dwell - 1 must chain naturally
    run = np.zeros(F + 1, np.int64)  # natural frames that follow f (capped)
    for f in range(F - 1, -1, -1):
        run[f] = run[f + 1] + 1 if nat_ok[f] else 0
    dwell = np.minimum(dwell, run[dst] + 1)  # (a clip ending sooner: the next jump comes inside the blend)
    dmax = -db.sigma * np.log(db.settings.threshold)
    cjump = JUMP + dist / max(dmax, 1e-12) + JITTER * rng.random(len(src))
    V = np.full((T, F), np.inf)
    back = np.full((T, F), -1, np.int64)  # predecessor frame; jumps are marked by edge id + F
    V[0] = miss[want[0]] + JITTER * rng.random(F)
    V[0, ~alive] = np.inf
    by_d = {int(d): np.flatnonzero(dwell == d) for d in np.unique(dwell)}
    nat_from = np.flatnonzero(nat_ok)
    for t in range(1, T):
        row = V[t]
        row[nat_from + 1] = V[t - 1, nat_from] + miss[want[t], nat_from + 1]
        back[t, nat_from + 1] = nat_from
        for d, es in by_d.items():
            s = t - d
            if s < 0:
                continue
            cost = V[s, src[es]] + cjump[es] + _window_cost(cm, want, s + 1, t + 1, dst[es])
            land = dst[es] + d - 1
            order = np.lexsort((cost, land))
            first = np.r_[True, land[order][1:] != land[order][:-1]]
            pick = order[first]
            better = cost[pick] < row[land[pick]]
            row[land[pick[better]]] = cost[pick[better]]
            back[t, land[pick[better]]] = es[pick[better]] + F
    f = int(np.argmin(V[T - 1]))
    total = float(V[T - 1, f])
    if not np.isfinite(total) or total >= big:
        raise ScriptError("--script: no motion in the database's graph plays this timeline")
    path = np.empty(T, np.int64)
    t = T - 1
    while t >= 0:
        b = int(back[t, f])
        if b < F:  # natural, or the start
            path[t] = f
            f, t = b, t - 1
        else:
            e = b - F
            d = int(dwell[e])
            path[t - d + 1 : t + 1] = dst[e] + np.arange(d)
            f, t = int(src[e]), t - d
    return path, total


def _window_cost(cm: np.ndarray, want: np.ndarray, a: int, b: int, start: np.ndarray) -> np.ndarray:
    """Mismatch of frames start + k shown at output times a + k, for k < b - a (want may change inside)."""
    out = np.zeros(len(start))
    t = a
    while t < b:
        lab = int(want[t])
        e = t + 1
        while e < b and want[e] == lab:
            e += 1
        out += cm[lab, start + (e - a)] - cm[lab, start + (t - a)]
        t = e
    return out


def play_script(db: Database, text: str, seed: int = 0) -> ScriptResult:
    """The motion of a script (see the module docstring)."""
    items = parse_script(text)
    want, names = timeline(db, items)
    walk.check_output_frames(len(want), db.rotations.shape[1])
    nat = walk.natural_jumps(db)
    limit = float(np.percentile(nat, 99)) if len(nat) else np.inf
    banned: set[tuple[int, int]] = set()
    for _ in range(REPAIRS + 1):
        path, cost = solve(db, want, names, seed, frozenset(banned))
        motion = walk.render_path(db, path)
        at, cut = walk.cut_jumps(db, path, motion)
        bad = {(int(path[t - 1]), int(path[t])) for t in at[cut > limit]}
        if not bad:
            break
        banned |= bad
    return ScriptResult(path, want, names, cost, len(banned), motion)
