"""Bridges: transitions that join frames outside the graph's largest strongly connected
component (SCC) to it, so every category of an archive links.

The SCC rule keeps only the largest component: a clip that no transition under the threshold
reaches, or leaves, is lost to walks (in the sample archive, most of `misc` and a third of
`dance`). Frames outside the SCC always lie at a clip's head, its tail, or make up a whole
clip (a run inside a clip with SCC frames on both sides is reached naturally). For each
such run of at least `MIN_RUN` seconds a bridge is looked for at each open end:

- into a run that starts a clip: the best transition from an SCC frame to one of the run's
  first `REACH` seconds; out of a run that ends a clip: the best from one of its last
  `REACH` seconds to an SCC frame;
- "best": the smallest frame distance under the looser `settings.bridge_threshold`
  (P = exp(-D / sigma) above it), with the same feet on the ground;
- kept only if its cut, blended over the longer `settings.bridge_blend_time`, stays natural:
  the velocity jump at the cut (as engine.synthesis.walk.measure_quality measures cuts) at
  most `settings.bridge_quality` x the natural 99th percentile of the clips. Up to
  `TRIES` candidates are tried per end, best first.

A run that gets both the bridges it needs joins the SCC; the search repeats until nothing
changes (a run joined can be the way into the next). Deterministic: no randomness.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from engine.graph import contacts, pruning
from engine.graph.database import Database

from . import walk

MIN_RUN = 1.0  # seconds: shorter runs are left out
REACH = 0.5  # seconds of a run's end a bridge may land in or leave from
TRIES = 12
ROUNDS = 6
_PAD = 4  # frames shown before a cut when its quality is measured


def connect(db: Database) -> Database:
    """db with bridges (settings.bridges off, or nothing to join: db itself)."""
    s = db.settings
    if not s.bridges or db.num_frames < 4 or not db.graph.alive.any():
        return db
    X = np.asarray(db.features, dtype=np.float32)
    sq = np.einsum("ij,ij->i", X, X)
    cc = contacts.contact_state(db.contacts)
    nat = walk.natural_jumps(db)
    limit = s.bridge_quality * (float(np.percentile(nat, 99)) if len(nat) else 0.0)
    dmax = -db.sigma * np.log(s.bridge_threshold)
    fps = s.fps
    reach, min_run = max(2, int(round(REACH * fps))), max(2, int(round(MIN_RUN * fps)))
    nb = walk.bridge_frames(db)
    g = db.graph
    cap_src, cap_dst, _ = pruning.cap_per_frame(g.src, g.dst, g.dist, 0)  # the final jumps
    src: list[int] = []
    dst: list[int] = []
    dist: list[float] = []
    tried: set[tuple[int, int, str]] = set()
    for _ in range(ROUNDS):
        e_src = np.concatenate((cap_src, np.asarray(src, np.int32)))
        e_dst = np.concatenate((cap_dst, np.asarray(dst, np.int32)))
        alive = pruning.largest_scc(db.num_frames, db.starts, e_src, e_dst)
        added = 0
        for a, b, head, tail in _runs(db, alive, min_run):
            ends = []
            if head:
                ends.append(("in", a, min(b, a + reach)))
            if tail:
                ends.append(("out", max(a, b - reach), b))
            found = []
            for kind, lo, hi in ends:
                if (lo, hi, kind) in tried:
                    continue
                tried.add((lo, hi, kind))
                br = _best(db, X, sq, cc, alive, kind, lo, hi, dmax, limit, nb)
                if br is None:
                    break
                found.append(br)
            if len(found) == len(ends) and found:
                for i, j, d in found:
                    src.append(i)
                    dst.append(j)
                    dist.append(d)
                added += 1
        if not added:
            break
    if not src:
        return db
    order = np.lexsort((np.asarray(dist), np.asarray(src)))
    new = dataclasses.replace(
        db,
        bridge_src=np.asarray(src, np.int32)[order],
        bridge_dst=np.asarray(dst, np.int32)[order],
        bridge_dist=np.asarray(dist, np.float32)[order],
    )
    new.__dict__["features"] = db.features
    return new


def _runs(db: Database, alive: np.ndarray, min_run: int):
    """(a, b, needs a way in, needs a way out) of each run of frames outside the SCC within a clip."""
    for c in range(db.num_clips):
        s, e = int(db.starts[c]), int(db.starts[c + 1])
        out = ~alive[s:e]
        if not out.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate(([0], out.astype(np.int8), [0]))))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            if b - a >= min_run:
                yield s + int(a), s + int(b), a == 0, b == e - s


def _best(db, X, sq, cc, alive, kind, lo, hi, dmax, limit, nb):
    """The best bridge at one end of a run (frames lo .. hi - 1): (i, j, D), or None."""
    F = db.num_frames
    last = np.zeros(F, bool)
    last[db.starts[1:] - 1] = True
    if kind == "in":  # i in the SCC (i + 1 in its clip) -> j in the run
        i_all = np.flatnonzero(alive & ~last)
        j_all = np.arange(lo, min(hi, F - 1))
    else:  # i in the run (i + 1 in its clip) -> j in the SCC
        i_all = np.arange(lo, hi)
        i_all = i_all[~last[i_all]]
        j_all = np.flatnonzero(alive & ~last)
    if not len(i_all) or not len(j_all):
        return None
    A, B = i_all + 1, j_all  # the distance of i -> j compares frame i + 1 with frame j
    D = sq[A][:, None] + sq[B][None, :] - 2.0 * (X[A] @ X[B].T)
    D = np.maximum(D, 0.0)
    D[cc[A][:, None] != cc[B][None, :]] = np.inf
    D[dmax < D] = np.inf
    flat = np.argsort(D, axis=None)[:TRIES]
    for k in flat:
        r, c = np.unravel_index(int(k), D.shape)
        if not np.isfinite(D[r, c]):
            return None
        i, j = int(i_all[r]), int(j_all[c])
        if cut_jump(db, i, j, nb) <= limit:
            return i, j, float(D[r, c])
    return None


def _cut_path(db: Database, i: int, j: int, nb: int) -> np.ndarray:
    c_i, c_j = db.clip_of_frame[i], db.clip_of_frame[j]
    a = max(int(db.starts[c_i]), i - _PAD)
    b = min(int(db.starts[c_j + 1]), j + nb + _PAD)
    return np.concatenate((np.arange(a, i + 1), np.arange(j, b)))


def cut_jump(db: Database, i: int, j: int, nb: int) -> float:
    """The velocity jump at the cut i -> j blended over nb frames (rad/s)."""
    path = _cut_path(db, i, j, nb)
    track = walk._track(db)
    from . import blend

    rot, root = blend.render(db.rotations, track, path, nb, None, None, walk._feet(db))
    at, cut = walk.cut_jumps(db, path, db.skeleton_motion(rot, root))
    return float(cut.max()) if len(cut) else float("inf")


def bridge_quality(db: Database) -> dict:
    """The bridges' cuts against the natural motion: count, the cuts' velocity jump p50/p99
    (blended over the bridge window, as kept), the natural p99 and their ratio."""
    nat = walk.natural_jumps(db)
    p99 = float(np.percentile(nat, 99)) if len(nat) else 0.0
    out: dict = {"bridges": int(len(db.bridge_src)), "natural_velocity_jump_p99": p99}
    if not len(db.bridge_src):
        return out
    nb = walk.bridge_frames(db)
    cuts = np.array([cut_jump(db, int(i), int(j), nb) for i, j in zip(db.bridge_src, db.bridge_dst, strict=True)])
    out.update(
        cut_jump_p50=float(np.median(cuts)),
        cut_jump_p99=float(np.percentile(cuts, 99)),
        cut_p99_over_natural_p99=float(np.percentile(cuts, 99) / p99) if p99 else None,
        within_natural_p99=float(np.mean(cuts <= p99)),
    )
    return out
