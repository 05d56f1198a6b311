"""Which clips a database's walks can reach, and why the others cannot.

A clip's frames are *in the graph* when walks can enter them (the largest strongly connected
component, or with prune="future_cost" the frames that can reach a cycle). A clip with none
or few of its frames in the graph is reported with the reason, in plain words:

- no frame of another clip comes close enough: the closest pair is N times the distance
  threshold (-sigma ln threshold), so no transition can pass;
- frames are close enough, but the other rules (local minimum, too near, foot contacts)
  left no transition to or from another clip;
- it has transitions, but they are cut off from the largest strongly connected component
  (walks could enter and never leave, or the reverse).

A clip's *source* is the folder its file sits in (`archive/walk/x.bvh` -> `walk`).
"""

from __future__ import annotations

from pathlib import PurePath

import numpy as np

from .distances import augment, gemm_distances

#: A clip is "few" when less than this share of its frames is in the graph.
FEW = 0.5
#: Database.__dict__ key of the per-clip smallest S to another clip's frame, when a build measured
#: it in its own blocks (engine.graph.database._append); a database read from a file has none, and
#: the pairs are measured here where a reason needs them.
CLIP_NEAREST = "clip_nearest"
#: At most this many frame pairs are measured to say how far a left-out clip is from the others.
CLOSEST_BUDGET = 200_000_000


def source_of(name: str) -> str:
    """A clip's source: the folder its file sits in (segments `name#k` count as the file)."""
    p = PurePath(str(name).split("#")[0])
    return p.parent.name or "."


def _closest_ratio(db, c: int, rows: list | None = None) -> float:
    """Smallest D between a frame of clip c and a frame of another clip, over the threshold:
    from the build's own blocks when it measured them (database.CLIP_NEAREST), else measured here."""
    s = db.settings
    if not s.threshold > 0:
        return 0.0
    dmax = -db.sigma * np.log(s.threshold)
    known = db.__dict__.get(CLIP_NEAREST)
    if known is not None:
        return float(known[c]) / dmax if dmax > 0 else float("inf")
    X = np.asarray(db.features, dtype=np.float32)
    a, b = int(db.starts[c]), int(db.starts[c + 1])
    other = np.ones(len(X), dtype=bool)
    other[a:b] = False
    if not other.any() or b <= a:
        return float("inf")
    if rows is not None and not rows:
        rows.extend(augment(X))  # made once for every clip measured here
    L, R = rows if rows else augment(X)
    Y = R[other]
    best = np.inf
    for r in range(a, b, 512):
        best = min(best, float(gemm_distances(L[r : min(r + 512, b)], Y).min()))
    return best / dmax if dmax > 0 else float("inf")


def clip_coverage(db, few: float = FEW) -> list[dict]:
    """Per clip: name, source, frames, frames_in_graph, jumps out to / in from other clips
    (after every rule), and for a clip with less than `few` of its frames in the graph a
    plain-words `reason` (else None). Kept on the database (it does not change)."""
    key = f"_coverage_{few}"
    if key in db.__dict__:
        return db.__dict__[key]
    budget = CLOSEST_BUDGET
    aug: list = []  # the augmented feature rows, once a clip's closest pair is measured here
    g = db.graph
    cid = db.clip_of_frame
    cs, cd = (cid[db.cand_src], cid[db.cand_dst]) if len(db.cand_src) else (np.zeros(0, int), np.zeros(0, int))
    gs, gd = (cid[g.src], cid[g.dst]) if len(g.src) else (np.zeros(0, int), np.zeros(0, int))
    C = db.num_clips
    graph_out = np.bincount(gs[gs != gd], minlength=C)
    graph_in = np.bincount(gd[gs != gd], minlength=C)
    cand_out = np.bincount(cs[cs != cd], minlength=C)
    cand_in = np.bincount(cd[cs != cd], minlength=C)
    out = []
    for c, name in enumerate(db.clip_names):
        a, b = int(db.starts[c]), int(db.starts[c + 1])
        n, k = b - a, int(g.alive[a:b].sum())
        row = {
            "name": name,
            "source": source_of(name),
            "frames": n,
            "frames_in_graph": k,
            "jumps_out": int(graph_out[c]),
            "jumps_in": int(graph_in[c]),
            "reason": None,
        }
        if k < few * n:
            c_out, c_in = int(cand_out[c]), int(cand_in[c])
            where = "the largest strongly connected component" if db.settings.prune == "scc" else "a cycle of the graph"
            if c_out == 0 and c_in == 0:
                measured = db.__dict__.get(CLIP_NEAREST) is not None
                ratio = _closest_ratio(db, c, aug) if measured or n * db.num_frames <= budget else None
                budget -= 0 if measured else n * db.num_frames
                if ratio is None:
                    row["reason"] = "no transition to or from another clip passes the threshold and the other rules"
                elif ratio >= 1.0:
                    row["reason"] = (
                        f"no transition under the threshold: its closest frame in another clip is {ratio:.2f} times "
                        "the distance threshold (a looser --threshold or a larger --sigma lets it in)"
                    )
                else:
                    row["reason"] = (
                        "frames come under the threshold, but the other rules (local minimum, too near, "
                        "foot contacts) left no transition to or from another clip"
                    )
            elif k == 0:
                alive_c = g.alive[db.cand_dst] if len(db.cand_dst) else np.zeros(0, bool)
                alive_s = g.alive[db.cand_src] if len(db.cand_src) else np.zeros(0, bool)
                to_graph = int(np.count_nonzero((cs == c) & (cd != c) & alive_c))
                from_graph = int(np.count_nonzero((cd == c) & (cs != c) & alive_s))
                links = f"{_n(c_out, 'transition')} out, {c_in} in"
                if to_graph == 0 and from_graph == 0:
                    row["reason"] = (
                        f"cut off from {where}: its transitions ({links}) link it only to clips that are outside it too"
                    )
                elif from_graph == 0:
                    row["reason"] = (
                        f"cut off from {where}: walks could leave it ({links}) but nothing in the graph leads into it"
                    )
                else:
                    row["reason"] = f"cut off from {where}: walks could enter it ({links}) but never leave it again"
            else:
                row["reason"] = (
                    f"only part of it is connected to {where} ({_n(c_out, 'transition')} out, {c_in} in); "
                    "the frames after its last way out are dead ends"
                )
        out.append(row)
    db.__dict__[key] = out
    return out


def _n(k: int, word: str) -> str:
    return f"{k} {word}" + ("" if k == 1 else "s")


def source_totals(rows: list[dict]) -> dict:
    """source -> clips, frames, frames_in_graph (from clip_coverage rows)."""
    out: dict[str, dict] = {}
    for r in rows:
        t = out.setdefault(r["source"], {"clips": 0, "frames": 0, "frames_in_graph": 0})
        t["clips"] += 1
        t["frames"] += r["frames"]
        t["frames_in_graph"] += r["frames_in_graph"]
    return out


def warnings(rows: list[dict]) -> list[str]:
    """One plain-words line per clip with few or no frames in the graph."""
    out = []
    for r in rows:
        if r["reason"] is None:
            continue
        if r["frames_in_graph"] == 0:
            what = f"none of its {r['frames']} frames are in the graph"
        else:
            what = f"only {r['frames_in_graph']} of its {r['frames']} frames are in the graph"
        out.append(f"clip {r['name']}: {what}: {r['reason']}")
    return out
