"""Transitions between frames: Lee et al. 2002's Markov process, computed blocked.

Index convention. A *transition* i -> j means: after showing frame i, show frame j instead of
i's natural successor i + 1. It is judged by

    D(i, j) = S(i + 1, j)          (S: engine.features, the squared feature distance)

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

import contextlib
import ctypes
import glob
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

STAGES = ("pairs", "threshold", "local_maxima", "nearby", "contacts", "top_k", "scc")


@dataclass(frozen=True)
class Candidates:
    """Transitions i -> j with distance d (float32), sorted by (i, d); and stage counts."""

    src: np.ndarray
    dst: np.ndarray
    dist: np.ndarray
    counts: dict


# ---- BLAS threads ------------------------------------------------------------------------
def _openblas():
    import numpy

    here = os.path.dirname(numpy.__file__)
    for path in sorted(glob.glob(os.path.join(here, "..", "numpy.libs", "*openblas*"))) + sorted(glob.glob(os.path.join(here, ".libs", "*openblas*"))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, set_ in (("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"), ("openblas_get_num_threads64_", "openblas_set_num_threads64_"), ("openblas_get_num_threads", "openblas_set_num_threads")):
            if hasattr(lib, get) and hasattr(lib, set_):
                return getattr(lib, get), getattr(lib, set_)
    return None


_BLAS = _openblas()


@contextlib.contextmanager
def blas_threads(n: int):
    """Hold numpy's OpenBLAS to n threads inside the block (no-op if it cannot be found)."""
    if _BLAS is None:
        yield
        return
    get, set_ = _BLAS
    old = int(get())
    set_(int(n))
    try:
        yield
    finally:
        set_(old)


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


# ---- distances ---------------------------------------------------------------------------
def augment(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right augmented rows whose product is the squared distance."""
    f = np.asarray(features, dtype=np.float32)
    n2 = np.einsum("ij,ij->i", f.astype(np.float64), f.astype(np.float64)).astype(np.float32)[:, None]
    one = np.ones_like(n2)
    return np.ascontiguousarray(np.hstack((f, n2, one))), np.ascontiguousarray(np.hstack((-2.0 * f, one, n2)))


def mean_distance(features: np.ndarray, starts: np.ndarray) -> float:
    """Exact mean of D(i, j) over every valid row i and every column j."""
    f = np.asarray(features, dtype=np.float64)
    first = np.zeros(len(f), dtype=bool)
    first[np.asarray(starts[:-1], dtype=np.int64)] = True
    rows = f[~first]  # rows of S are k = i + 1: every frame that is not a clip start
    if len(rows) == 0 or len(f) == 0:
        return 0.0
    return float((rows * rows).sum(1).mean() + (f * f).sum(1).mean() - 2.0 * rows.mean(0) @ f.mean(0))


def clip_layout(starts: np.ndarray, F: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(clip id, is first frame of its clip, is last frame of its clip), each (F,)."""
    starts = np.asarray(starts, dtype=np.int64)
    cid = np.repeat(np.arange(len(starts) - 1), np.diff(starts))
    first = np.zeros(F, dtype=bool)
    last = np.zeros(F, dtype=bool)
    nonempty = starts[:-1] < starts[1:]
    first[starts[:-1][nonempty]] = True
    last[starts[1:][nonempty] - 1] = True
    return cid, first, last


def nonzero_2d(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """np.nonzero of a C-contiguous 2-D bool array, fast when it is sparse (scans 8 bytes
    at a time)."""
    R, W = m.shape
    flat = m.reshape(-1)
    n8 = flat.size - flat.size % 8
    wi = np.flatnonzero(flat[:n8].view(np.uint64))
    idx = (wi[:, None] * 8 + np.arange(8)).ravel()
    idx = idx[flat[idx]]
    if n8 < flat.size:
        idx = np.concatenate((idx, n8 + np.flatnonzero(flat[n8:])))
    return np.divmod(idx, W)


class _Buffers(threading.local):
    """Per-thread work arrays, reused from block to block (fresh memory costs page faults)."""

    def get(self, name: str, size: int, dtype) -> np.ndarray:
        buf = getattr(self, name, None)
        if buf is None or buf.size < size or buf.dtype != dtype:
            buf = np.empty(size, dtype=dtype)
            setattr(self, name, buf)
        return buf[:size]


_DENSE = 0.02  # above this fraction of pairs under the threshold, test horizontal minima densely


def _block(L, R, r0, r1, lo, own_below, dmax, first, last, bufs: _Buffers):
    """Candidates (k, j, s) of S rows [r0, r1) that pass threshold + 8-neighbour local minimum.

    Columns [lo, F). A pair is owned by this block if j > k or j < own_below. Returns the
    candidates and the number of owned pairs under the threshold (k != j)."""
    F = R.shape[0]
    rs, re = max(r0 - 1, 0), min(r1 + 1, F)
    nr, W = re - rs, F - lo
    B = bufs.get("S", nr * W, np.float32).reshape(nr, W)
    np.matmul(L[rs:re], R[lo:].T, out=B)  # S for rows rs..re-1, columns lo..F-1
    c0 = r0 - rs
    core = B[c0: c0 + (r1 - r0)]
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
    return k[keep].astype(np.int32), j[keep].astype(np.int32), s[keep].astype(np.float32), n_thr_owned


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
) -> Candidates:
    """Transitions that pass threshold, local maxima, nearby and contact rules.

    new_from > 0 computes only pairs touching frames >= new_from (an incremental add: the
    pairs among earlier frames are already known). Counts cover the computed pairs only.
    progress(fraction) is called from this thread as blocks finish; raise from it to stop."""
    X = np.asarray(features, dtype=np.float32)
    F = len(X)
    starts = np.asarray(starts, dtype=np.int64)
    cid, first, last = clip_layout(starts, F)
    if F == 0:
        z = np.zeros(0, np.int32)
        return Candidates(z, z, np.zeros(0, np.float32), {s: 0 for s in STAGES[:5]})
    dmax = float(-sigma * np.log(threshold)) if threshold > 0 else np.inf
    L, R = augment(X)
    bufs = _Buffers()
    own_below = new_from
    rows = [(r, min(r + block_rows, F)) for r in range(new_from, F, block_rows)]
    lo_of = (lambda r0: 0) if new_from > 0 else (lambda r0: max(r0 - 1, 0))
    workers = workers or default_workers()

    def run(rr):
        r0, r1 = rr
        return _block(L, R, r0, r1, lo_of(r0), own_below, dmax, first, last, bufs)

    work = np.array([(F - lo_of(r0)) * (r1 - r0) for r0, r1 in rows], dtype=float)
    done = np.cumsum(work) / max(work.sum(), 1.0)
    parts = []
    with blas_threads(1 if workers > 1 else (os.cpu_count() or 1)):
        if workers > 1 and len(rows) > 1:
            with ThreadPoolExecutor(workers) as pool:
                futures = [pool.submit(run, rr) for rr in rows]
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
            for n, rr in enumerate(rows):
                parts.append(run(rr))
                if progress is not None:
                    progress(float(done[n]))
    k = np.concatenate([p[0] for p in parts])
    j = np.concatenate([p[1] for p in parts])
    s = np.concatenate([p[2] for p in parts])
    n_thr_pairs = sum(p[3] for p in parts)

    # ordered-pair counts: every owned unordered pair {k, j} gives (k -> row k) and (j -> row j);
    # a row k is valid (it is i + 1 for some i) when k is not a clip start.
    valid = ~first
    n_new = F - new_from
    n_rows_new_pairs = _valid_rows_in_new_pairs(valid, new_from)
    threshold_count = 2 * n_thr_pairs - _threshold_on_invalid_rows(L, R, first, new_from, dmax)
    counts = {"pairs": n_rows_new_pairs, "threshold": int(threshold_count)}
    assert n_new >= 0

    # mirror: pair (k, j) -> transition (k-1 -> j) if k valid, (j-1 -> k) if j valid
    def mirrored(k, j, s):
        a = valid[k]
        b = valid[j]
        return (np.concatenate((k[a] - 1, j[b] - 1)).astype(np.int32), np.concatenate((j[a], k[b])).astype(np.int32), np.concatenate((s[a], s[b])))

    src, dst, dist = mirrored(k, j, s)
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
    return Candidates(src[order], dst[order], dist[order], counts)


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
    F = len(first)
    ks = np.flatnonzero(first)
    if len(ks) == 0:
        return 0
    total = 0
    for a in range(0, len(ks), 256):
        kb = ks[a: a + 256]
        S = L[kb] @ R.T
        under = S < dmax
        under[np.arange(len(kb)), kb] = False
        if new_from > 0:
            old_k = kb < new_from
            under[old_k, :new_from] = False  # old-old pairs were counted before
        total += int(np.count_nonzero(under))
    return total


# ---- graph pruning -----------------------------------------------------------------------
def cap_per_frame(src, dst, dist, max_per_frame: int):
    """Keep the max_per_frame smallest-distance jumps leaving each frame (input sorted by (src, dist))."""
    if not max_per_frame or len(src) == 0:
        return src, dst, dist
    start = np.searchsorted(src, src, side="left")
    rank = np.arange(len(src)) - start
    k = rank < max_per_frame
    return src[k], dst[k], dist[k]


def graph_matrix(F: int, starts: np.ndarray, src: np.ndarray, dst: np.ndarray) -> csr_matrix:
    """Directed graph of natural successors plus jumps, (F, F) sparse."""
    _, first, last = clip_layout(starts, F)
    nat = np.flatnonzero(~last)
    rows = np.concatenate((nat, src)).astype(np.int64)
    cols = np.concatenate((nat + 1, dst)).astype(np.int64)
    return csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(F, F))


def largest_scc(F: int, starts: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(F,) bool: frames in the largest strongly connected component."""
    if F == 0:
        return np.zeros(0, dtype=bool)
    n, labels = connected_components(graph_matrix(F, starts, src, dst), directed=True, connection="strong")
    sizes = np.bincount(labels, minlength=n)
    alive = labels == int(np.argmax(sizes))
    if sizes.max() < 2:
        alive[:] = False
    return alive


def can_reach_cycle(F: int, starts: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(F,) bool: frames from which a walk can go on forever (they reach a cycle)."""
    G = graph_matrix(F, starts, src, dst)
    n, labels = connected_components(G, directed=True, connection="strong")
    sizes = np.bincount(labels, minlength=n)
    alive = sizes[labels] > 1
    GT = G.T.tocsr()
    frontier = np.flatnonzero(alive)
    while len(frontier):
        preds = np.unique(GT[frontier].indices)
        preds = preds[~alive[preds]]
        alive[preds] = True
        frontier = preds
    return alive


def future_costs(F, starts, src, dst, dist, alpha: float = 0.99, power: float = 1.0, dead_end: float | None = None, tol: float = 1e-6, iterations: int = 20000) -> np.ndarray:
    """Schoedl et al. 2000: V(i) = min over edges i -> j of (D(i, j)^p + alpha V(j)), natural
    edges costing 0 and frames without successors costing `dead_end` (default: more than any
    walk that avoids dead ends can cost). Value iteration to a fixed point."""
    _, first, last = clip_layout(starts, F)
    nat = np.flatnonzero(~last)
    e_src = np.concatenate((nat, src)).astype(np.int64)
    e_dst = np.concatenate((nat + 1, dst)).astype(np.int64)
    cost = np.concatenate((np.zeros(len(nat)), np.asarray(dist, float) ** power))
    order = np.argsort(e_src, kind="stable")
    e_src, e_dst, cost = e_src[order], e_dst[order], cost[order]
    top = float(cost.max()) if len(cost) else 0.0
    big = float(dead_end if dead_end is not None else 10.0 * (top + 1.0) / (1.0 - alpha))
    has_out = np.zeros(F, dtype=bool)
    has_out[e_src] = True
    heads = np.flatnonzero(np.r_[True, e_src[1:] != e_src[:-1]]) if len(e_src) else np.zeros(0, np.int64)
    V = np.where(has_out, 0.0, big)
    for _ in range(iterations):
        nv = V.copy()
        if len(e_src):
            nv[e_src[heads]] = np.minimum.reduceat(cost + alpha * V[e_dst], heads)
        if np.max(np.abs(nv - V)) <= tol * big:
            return nv
        V = nv
    return V


@dataclass(frozen=True)
class Graph:
    """The walkable graph. Row f of (indptr, targets, weights) lists the successors of frame f:
    its natural successor first (when alive), then its jumps by increasing distance.
    weights are unnormalised probabilities: 1 for the natural successor, exp(-D / sigma) for
    a jump (future_cost mode: exp(-(D + alpha V(j) - alpha V(i + 1)) / sigma) relative to the
    natural successor). Only alive frames have successors; every alive frame has one."""

    alive: np.ndarray  # (F,) bool
    indptr: np.ndarray  # (F+1,) int64
    targets: np.ndarray  # (E,) int32
    weights: np.ndarray  # (E,) float64
    natural: np.ndarray  # (E,) bool: the edge is f -> f + 1
    src: np.ndarray  # final jumps (after every rule), sorted by (src, dist)
    dst: np.ndarray
    dist: np.ndarray
    counts: dict  # "top_k" and "scc" (or "future_cost")


def finalize_graph(F, starts, cand: Candidates, sigma: float, max_per_frame: int = 0, prune: str = "scc", alpha: float = 0.99) -> Graph:
    """Apply the top_k cap and the dead-end rule to candidates; build successor lists."""
    src, dst, dist = cap_per_frame(cand.src, cand.dst, cand.dist, max_per_frame)
    counts = {"top_k": int(len(src))}
    if prune == "scc":
        alive = largest_scc(F, starts, src, dst)
    elif prune == "future_cost":
        alive = can_reach_cycle(F, starts, src, dst)
    else:
        raise ValueError(f"prune must be 'scc' or 'future_cost', not {prune!r}")
    k = alive[src] & alive[dst]
    src, dst, dist = src[k], dst[k], dist[k]
    counts[prune] = int(len(src))
    _, first, last = clip_layout(starts, F)
    nat = np.flatnonzero(~last)
    nat = nat[alive[nat] & alive[np.minimum(nat + 1, F - 1)]]
    e_src = np.concatenate((nat, src)).astype(np.int64)
    e_dst = np.concatenate((nat + 1, dst)).astype(np.int32)
    is_nat = np.concatenate((np.ones(len(nat), bool), np.zeros(len(src), bool)))
    sig = max(float(sigma), 1e-30)
    w = np.concatenate((np.ones(len(nat)), np.exp(-np.asarray(dist, float) / sig)))
    if prune == "future_cost" and len(e_src):
        V = future_costs(F, starts, src, dst, dist, alpha=alpha)
        ref = np.full(F, np.inf)
        np.minimum.at(ref, e_src, alpha * V[e_dst])
        extra = alpha * V[e_dst] - ref[e_src]
        w = w * np.exp(-np.minimum(extra, 700 * sig) / sig)
    order = np.lexsort((~is_nat, e_src))  # natural first, jumps keep their distance order
    e_src, e_dst, is_nat, w = e_src[order], e_dst[order], is_nat[order], w[order]
    indptr = np.zeros(F + 1, dtype=np.int64)
    np.cumsum(np.bincount(e_src, minlength=F), out=indptr[1:])
    assert np.all(indptr[1:][alive] > indptr[:-1][alive]), "an alive frame without successors"
    return Graph(alive, indptr, e_dst, w, is_nat, src, dst, dist, counts)
