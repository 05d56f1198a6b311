"""Transitions between frames: Lee et al. 2002's Markov process, computed blocked.

Index convention. A *transition* i -> j means: after showing frame i, show frame j instead of
i's natural successor i + 1. It is judged by

    D(i, j) = S(i + 1, j)          (S: engine.graph.features, the squared feature distance)

so the natural continuation (j = i + 1) scores 0, the best possible. P(i, j) = exp(-D / sigma),
sigma = sigma_factor * (mean of D over all pairs: exact, in closed form). Frames are numbered
database-wide; clip c owns frames starts[c] .. starts[c+1]-1. The last frame of a clip has no
successor, so no D row (it can only be left by a jump from an earlier frame, i.e. it is a
dead end and the SCC rule removes it).

Pruning rules, in order (counts of transitions i -> j, j != i + 1, left after each):
  pairs         every (i, j) with i not the last frame of its clip
  threshold     P > threshold, i.e. D < -sigma ln(threshold)
  local_maxima  P(i, j) >= its 8 neighbours in the (i, j) grid (neighbours inside the clips)
  nearby        drop jumps within `min_jump` frames of the natural successor in the same clip
                (they stutter: j = i shows a frame twice)
  contacts      drop jumps where frame j's foot-contact state differs from frame i + 1's
  top_k         (optional) keep the `max_per_frame` best jumps leaving each frame
  scc           keep frames in the largest strongly connected component of the graph of
                natural successors + jumps, and the edges among them: no dead ends
  or future_cost  (Schoedl et al. 2000) keep every frame that can reach a cycle; walks weigh
                each choice by its future cost instead (engine.synthesis)

Computation. S is symmetric, so each unordered pair is computed once: row blocks of S against
the columns to their right (plus a one-frame halo for the neighbour tests), as one float32
GEMM on augmented rows [f, |f|^2, 1] . [-2 f, 1, |f|^2] = |f_a - f_b|^2. Per block only the
threshold and horizontal local-minimum tests run densely; the rest run on the few survivors.
Memory is blocks x columns plus the survivors, never frames x frames. Blocks run on a thread
pool (numpy releases the GIL) with BLAS held to one thread per worker.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .distances import (
    WindowRows,
    _Buffers,
    augment,
    blas_threads,
    block_distances,
    clip_layout,
    default_workers,
    gemm_distances,
    nonzero_2d,
    window_rows,
)
from .pruning import Candidates

STAGES = ("pairs", "threshold", "local_maxima", "nearby", "contacts", "top_k", "scc")


# ---- blocked candidates ------------------------------------------------------------------
_DENSE = 0.02  # above this fraction of pairs under the threshold, test horizontal minima densely


def _block(L, R, r0, r1, lo, own_below, dmax, first, last, starts, bufs: _Buffers, win: WindowRows | None = None):
    """Candidates (k, j, s) of S rows [r0, r1) that pass threshold + 8-neighbour local minimum.

    Columns [lo, F). A pair is owned by this block if j > k or j < own_below. Returns the
    candidates, the number of owned pairs under the threshold (k != j), and per clip the
    smallest S in the block between one of its frames and a frame of another clip."""
    F = R.shape[0]
    rs, re = max(r0 - 1, 0), min(r1 + 1, F)
    nr, W = re - rs, F - lo
    B = bufs.get("S", nr * W, np.float32).reshape(nr, W)
    block_distances(L, R, rs, re, lo, F, B, win, bufs)  # S for rows rs..re-1, columns lo..F-1
    c0 = r0 - rs
    core = B[c0 : c0 + (r1 - r0)]
    m = bufs.get("mask", core.size, np.bool_).reshape(core.shape)
    np.less(core, dmax, out=m)
    n_thr = int(np.count_nonzero(m))
    tri_w = min(r1, F) - lo  # columns lo .. r1-1 may hold j <= k
    if tri_w > 0:
        kk = np.arange(r0, r1)[:, None]
        jj = np.arange(lo, lo + tri_w)[None, :]
        not_owned = (jj <= kk) & (jj >= own_below)
        m[:, :tri_w] &= ~not_owned
        n_thr_owned = int(np.count_nonzero(m))
    else:
        n_thr_owned = n_thr
    dense = n_thr_owned > _DENSE * m.size
    if dense and W > 2:
        # horizontal local minimum on every pair (clip boundaries are fixed by the sparse test)
        t = bufs.get("tmp", core.shape[0] * (W - 2), np.bool_).reshape(core.shape[0], W - 2)
        np.less_equal(core[:, 1:-1], core[:, :-2], out=t)
        np.logical_and(m[:, 1:-1], t, out=m[:, 1:-1])
        np.less_equal(core[:, 1:-1], core[:, 2:], out=t)
        np.logical_and(m[:, 1:-1], t, out=m[:, 1:-1])
        # the dense test compared across clip boundaries: give those columns their pairs back
        for cols in (np.flatnonzero(first[lo:]), np.flatnonzero(last[lo:])):
            cols = cols[(cols > 0) & (cols < W - 1)]
            if len(cols):
                m[:, cols] = core[:, cols] < dmax
                if tri_w > 0:
                    inside = cols < tri_w
                    m[:, cols[inside]] &= ~not_owned[:, cols[inside]]
    ki, ci = nonzero_2d(m)
    k = ki + r0
    j = ci + lo
    s = core[ki, ci]
    bi = ki + c0
    keep = np.ones(len(k), dtype=bool)
    okk = {-1: ~first[k], 0: np.ones(len(k), bool), 1: ~last[k]}
    okj = {-1: ~first[j], 0: np.ones(len(j), bool), 1: ~last[j]}
    for dk in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if dk == 0 and dj == 0:
                continue
            v = okk[dk] & okj[dj] & keep
            idx = np.flatnonzero(v)
            if len(idx):
                keep[idx] = s[idx] <= B[bi[idx] + dk, ci[idx] + dj]
    near = nearest_other_clip(core, r0, lo, starts)
    return k[keep].astype(np.int32), j[keep].astype(np.int32), s[keep].astype(np.float32), n_thr_owned, near


def nearest_other_clip(core: np.ndarray, r0: int, lo: int, starts: np.ndarray) -> np.ndarray:
    """(C,) float32: per clip, the smallest S in `core` (rows r0.., columns lo..) between one of
    its frames and a frame of another clip (inf where the block has none). S is symmetric, so a
    pair counts for the clip of its row and for the clip of its column: one column-wise minimum
    per clip of rows, then a minimum per clip of columns. The coverage report's closest pair
    comes from the build's own blocks this way, with no pass of its own."""
    starts = np.asarray(starts, dtype=np.int64)
    C = len(starts) - 1
    near = np.full(C, np.inf, np.float32)
    nr, W = core.shape
    if nr == 0 or W == 0 or C < 2:
        return near
    r1, hi = r0 + nr, lo + W
    col_first = int(np.searchsorted(starts, lo, side="right")) - 1
    col_last = int(np.searchsorted(starts, hi - 1, side="right")) - 1
    col_clips = np.arange(col_first, col_last + 1)
    seg = np.maximum(starts[col_clips], lo) - lo  # where each clip's columns begin in the block
    for c in range(
        int(np.searchsorted(starts, r0, side="right")) - 1, int(np.searchsorted(starts, r1 - 1, side="right"))
    ):
        a, b = max(int(starts[c]), r0), min(int(starts[c + 1]), r1)
        if b <= a:
            continue
        colmin = core[a - r0 : b - r0].min(axis=0)
        colmin[max(int(starts[c]) - lo, 0) : max(min(int(starts[c + 1]) - lo, W), 0)] = np.inf  # its own frames
        per = np.minimum.reduceat(colmin, seg)  # per clip of columns: its nearest frame of clip c
        best = float(per.min())  # clip c's nearest frame of another clip
        near[col_clips] = np.minimum(near[col_clips], per)
        near[c] = min(float(near[c]), best)
    return near


def build_candidates(
    features: np.ndarray,
    starts: np.ndarray,
    contact_codes: np.ndarray,
    sigma: float,
    threshold: float,
    min_jump: int,
    new_from: int = 0,
    block_rows: int = 1024,
    workers: int | None = None,
    progress=None,
    window: int = 0,
) -> Candidates:
    """Transitions that pass threshold, local maxima, nearby and contact rules (exact, local).

    new_from > 0 computes only pairs touching frames >= new_from (an incremental add: the
    pairs among earlier frames are already known). Counts cover the computed pairs only.
    progress(fraction) is called from this thread as blocks finish; raise from it to stop.
    window > 0: the features are 2 window + 1 per-frame rows side by side (the points metric,
    distances.WindowRows): the blocks sum per-frame products along diagonals, fewer flops.
    engine.graph.candidates chooses between this, approximate neighbours and a Dask cluster."""
    X = np.asarray(features, dtype=np.float32)
    starts = np.asarray(starts, dtype=np.int64)
    dmax = threshold_distance(sigma, threshold)
    rows = augment(X)
    k, j, s, n_thr_pairs, near = exact_pairs(X, starts, dmax, new_from, block_rows, workers, progress, rows, window)
    counts = exact_counts(X, starts, dmax, new_from, n_thr_pairs, rows)
    return pair_transitions(k, j, s, counts, starts, contact_codes, min_jump, near)


def threshold_distance(sigma: float, threshold: float) -> float:
    """D below which P = exp(-D / sigma) is above the threshold."""
    return float(-sigma * np.log(threshold)) if threshold > 0 else np.inf


def row_blocks(F: int, new_from: int, block_rows: int) -> list[tuple[int, int, int]]:
    """The (r0, r1, lo) blocks of an exact build: rows [r0, r1) of S against columns [lo, F)."""
    return [(r, min(r + block_rows, F), 0 if new_from > 0 else max(r - 1, 0)) for r in range(new_from, F, block_rows)]


def block_pairs(L, R, block, new_from, dmax, first, last, starts, bufs=None, win=None):
    """One block's pairs (k, j, s, owned pairs under the threshold, nearest other-clip S per
    clip): a task of its own. win: distances.WindowRows of the features, or None."""
    r0, r1, lo = block
    return _block(L, R, r0, r1, lo, new_from, dmax, first, last, starts, bufs if bufs is not None else _Buffers(), win)


def exact_pairs(X, starts, dmax, new_from=0, block_rows=1024, workers=None, progress=None, rows=None, window=0):
    """Every unordered pair {k, j} (k < j, or one of them >= new_from) of S rows that passes the
    threshold and the 8-neighbour local minimum, with S; how many owned pairs are under the
    threshold; and per clip the smallest S to a frame of another clip among the pairs computed
    (nearest_other_clip). Row blocks on a local thread pool. rows: augment(X), if already made;
    window: as for build_candidates."""
    F = len(X)
    if F == 0:
        return join_parts([], len(starts) - 1)
    _, first, last = clip_layout(starts, F)
    L, R = rows if rows is not None else augment(X)
    win = window_rows(X, starts, window) if window > 0 else None
    bufs = _Buffers()
    blocks = row_blocks(F, new_from, block_rows)
    workers = workers or default_workers()

    def run(b):
        return block_pairs(L, R, b, new_from, dmax, first, last, starts, bufs, win)

    work = np.array([(F - lo) * (r1 - r0) for r0, r1, lo in blocks], dtype=float)
    done = np.cumsum(work) / max(work.sum(), 1.0)
    parts = []
    with blas_threads(1 if workers > 1 else (os.cpu_count() or 1)):
        if workers > 1 and len(blocks) > 1:
            with ThreadPoolExecutor(workers) as pool:
                futures = [pool.submit(run, b) for b in blocks]
                try:
                    for n, fut in enumerate(futures):
                        parts.append(fut.result())
                        if progress is not None:
                            progress(float(done[n]))
                except BaseException:
                    for fut in futures:
                        fut.cancel()
                    raise
        else:
            for n, b in enumerate(blocks):
                parts.append(run(b))
                if progress is not None:
                    progress(float(done[n]))
    return join_parts(parts, len(starts) - 1)


def join_parts(parts, clips: int):
    """Concatenate block results, in block order; the per-clip nearest, their minimum."""
    if not parts:
        z = np.zeros(0, np.int32)
        return z, z, np.zeros(0, np.float32), 0, np.full(max(clips, 0), np.inf, np.float32)
    k = np.concatenate([p[0] for p in parts])
    j = np.concatenate([p[1] for p in parts])
    s = np.concatenate([p[2] for p in parts])
    near = np.minimum.reduce([p[4] for p in parts])
    return k, j, s, int(sum(p[3] for p in parts)), near


def exact_counts(X, starts, dmax, new_from, n_thr_pairs, rows=None) -> dict:
    """The pairs and threshold stage counts of an exact build (rows: augment(X), if made).

    Ordered-pair counts: every owned unordered pair {k, j} gives (k -> row k) and (j -> row j);
    a row k is valid (it is i + 1 for some i) when k is not a clip start."""
    F = len(X)
    if F == 0:
        return {"pairs": 0, "threshold": 0}
    _, first, _ = clip_layout(starts, F)
    L, R = rows if rows is not None else augment(X)
    threshold_count = 2 * n_thr_pairs - _threshold_on_invalid_rows(L, R, first, new_from, dmax)
    return {"pairs": _valid_rows_in_new_pairs(~first, new_from), "threshold": int(threshold_count)}


def pair_transitions(k, j, s, counts: dict, starts, contact_codes, min_jump: int, clip_nearest=None) -> Candidates:
    """Unordered local-minimum pairs {k, j} of S -> transitions, through the nearby and contact
    rules. counts: the pairs and threshold counts, completed here with the later stages. clip_nearest:
    per clip, the smallest S to another clip's frame among the pairs computed (or None)."""
    starts = np.asarray(starts, dtype=np.int64)
    F = int(starts[-1]) if len(starts) else 0
    counts = dict(counts)
    if F == 0:
        z = np.zeros(0, np.int32)
        counts.update({st: 0 for st in STAGES[2:5]})
        return Candidates(z, z, np.zeros(0, np.float32), counts, clip_nearest)
    cid, first, _ = clip_layout(starts, F)
    valid = ~first
    # mirror: pair (k, j) -> transition (k-1 -> j) if k valid, (j-1 -> k) if j valid
    a = valid[k]
    b = valid[j]
    src = np.concatenate((k[a] - 1, j[b] - 1)).astype(np.int32)
    dst = np.concatenate((j[a], k[b])).astype(np.int32)
    dist = np.concatenate((s[a], s[b])).astype(np.float32)
    counts["local_maxima"] = len(src)
    # nearby: same clip and |j - (i + 1)| <= min_jump
    near = (cid[src] == cid[dst]) & (np.abs(dst.astype(np.int64) - src - 1) <= min_jump)
    src, dst, dist = src[~near], dst[~near], dist[~near]
    counts["nearby"] = len(src)
    cc = np.asarray(contact_codes)
    same = cc[src + 1] == cc[dst]
    src, dst, dist = src[same], dst[same], dist[same]
    counts["contacts"] = len(src)
    order = np.lexsort((dist, src))
    return Candidates(src[order], dst[order], dist[order], counts, clip_nearest)


def _valid_rows_in_new_pairs(valid: np.ndarray, new_from: int) -> int:
    """Ordered pairs (k, j), k valid, j != k, with k or j >= new_from."""
    F = len(valid)
    v_old = int(valid[:new_from].sum())
    v_new = int(valid[new_from:].sum())
    n_new = F - new_from
    return v_new * (F - 1) + v_old * n_new


def _threshold_on_invalid_rows(L, R, first, new_from, dmax) -> int:
    """How many owned ordered pairs under the threshold sit on an invalid row (a clip start),
    j != k: subtracted from the symmetric double count."""
    ks = np.flatnonzero(first)
    if len(ks) == 0:
        return 0
    total = 0
    for a in range(0, len(ks), 256):
        kb = ks[a : a + 256]
        S = gemm_distances(L[kb], R)
        under = dmax > S
        under[np.arange(len(kb)), kb] = False
        if new_from > 0:
            old_k = kb < new_from
            under[old_k, :new_from] = False  # old-old pairs were counted before
        total += int(np.count_nonzero(under))
    return total
