"""The last pruning rules and the walkable graph (engine.graph.motion_graph's top_k, scc and
future_cost stages): the per-frame cap, the largest strongly connected component, frames
that can reach a cycle, Schoedl et al.'s future costs, and the successor lists walks use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .distances import clip_layout


@dataclass(frozen=True)
class Candidates:
    """Transitions i -> j with distance d (float32), sorted by (i, d); and stage counts.
    clip_nearest: per clip, the smallest S between one of its frames and another clip's among
    the pairs the build computed (exact builds; None when not measured). ann: what an ANN build
    measured of itself (engine.graph.candidates.ann_pairs' info), else None."""

    src: np.ndarray
    dst: np.ndarray
    dist: np.ndarray
    counts: dict
    clip_nearest: np.ndarray | None = None
    ann: dict | None = None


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


def future_costs(
    F,
    starts,
    src,
    dst,
    dist,
    alpha: float = 0.99,
    power: float = 1.0,
    dead_end: float | None = None,
    tol: float = 1e-6,
    iterations: int = 20000,
) -> np.ndarray:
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


def finalize_graph(
    F,
    starts,
    cand: Candidates,
    sigma: float,
    max_per_frame: int = 0,
    prune: str = "scc",
    alpha: float = 0.99,
    extra: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Graph:
    """Apply the top_k cap and the dead-end rule to candidates; build successor lists.
    extra: (src, dst, dist) transitions added after the cap (bridges), before the dead-end rule."""
    src, dst, dist = cap_per_frame(cand.src, cand.dst, cand.dist, max_per_frame)
    counts = {"top_k": int(len(src))}
    if extra is not None and len(extra[0]):
        src = np.concatenate((src, extra[0])).astype(np.int32)
        dst = np.concatenate((dst, extra[1])).astype(np.int32)
        dist = np.concatenate((dist, extra[2])).astype(np.float32)
        order = np.lexsort((dist, src))
        src, dst, dist = src[order], dst[order], dist[order]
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
