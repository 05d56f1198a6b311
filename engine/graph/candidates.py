"""How the transition candidates are found: exact blocks here, exact tiles on a Dask cluster,
or approximate neighbours (faiss IVF lists) scanned exactly, with Lee's rules on exact distances.

    method "exact"  every pair of frames, blocked float32 GEMMs (engine.graph.motion_graph)
    method "ann"    the frames are put in IVF lists (faiss k-means, about 4 sqrt(F) lists); each
                    list is compared with the NPROBE lists nearest it (itself included), in one
                    exact block: a GEMM of the same augmented rows as the exact build, holding
                    every pair's 8 neighbours (k +- 1, j +- 1), so the threshold and the
                    local-minimum test are exactly the exact build's on the pairs searched
    method "auto"   "ann" from ANN_FRAMES frames on, "exact" below

Either way the later rules (nearby, contacts, per-frame cap, SCC) are the same code. A
Dask scheduler address runs an exact build's row blocks as tasks on the cluster
(engine.graph.cluster); the result is identical to the local exact build.

What ANN finds. A pair is kept only if it is a local minimum of the exact distances, so ANN
never adds a transition the exact build would not have; it misses a pair whose frames are in
lists that do not search each other. Near frames share a list or neighbouring lists, and the
best transitions of each frame are its nearest pairs, so with the per-frame cap that big
databases use (LARGE_CAP) ANN keeps almost all of them (docs/scaling.md has the measured
recall). The threshold count of an ANN build is the number of ordered pairs under the
threshold *among the pairs searched* (a lower bound of the exact count). Deterministic for a
given seed: the k-means is seeded and every block is exact.

faiss is imported lazily, inside ann_pairs, so the engine's core needs only numpy and scipy.
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import motion_graph
from .distances import augment, blas_threads, clip_layout, gemm_distances, nonzero_2d
from .pruning import Candidates, cap_per_frame

METHODS = ("exact", "ann", "auto")
#: method "auto" uses ANN from this many frames on (the exact build is quadratic: ~40 s at
#: 100,000 frames on 2 cores, against ~linear for ANN).
ANN_FRAMES = 50_000
#: from this many frames on, a database keeps at most LARGE_CAP jumps per frame unless told
#: otherwise (max_per_frame): 1M frames x 40 jumps would outweigh the motion itself.
LARGE_FRAMES = 50_000
LARGE_CAP = 8
#: lists each IVF list is compared with, itself included
NPROBE = 8
#: local minima an ANN build keeps per frame, the nearest: 4x LARGE_CAP, so that the cap can
#: be raised later (database.retune) and a million frames do not keep 130 million candidates
PER_FRAME = 32


def resolve_method(method: str, frames: int) -> str:
    """'exact' or 'ann' for a build of `frames` frames."""
    if method not in METHODS:
        raise ValueError(f"candidates must be one of {', '.join(METHODS)}, not {method!r}")
    if method == "auto":
        return "ann" if frames >= ANN_FRAMES else "exact"
    return method


def default_cap(frames: int) -> int:
    """The per-frame cap a database of `frames` frames gets when none is asked for (0: none)."""
    return LARGE_CAP if frames >= LARGE_FRAMES else 0


def build_candidates(
    features: np.ndarray,
    starts: np.ndarray,
    contact_codes: np.ndarray,
    sigma: float,
    threshold: float,
    min_jump: int,
    method: str = "exact",
    scheduler: str | None = None,
    new_from: int = 0,
    seed: int = 0,
    nprobe: int = NPROBE,
    per_frame: int = PER_FRAME,
    progress=None,
    window: int = 0,
    cap: int = 0,
    max_nprobe: int | None = None,
) -> Candidates:
    """Transitions that pass the threshold, local maxima, nearby and contact rules.

    method: "exact", "ann" or "auto" (module docstring). scheduler: a Dask scheduler address
    (tcp://host:8786) for an exact build on a cluster. new_from > 0 (adding clips) is always
    exact: only pairs touching the new frames are computed. window: the features' per-frame
    window, for the exact blocks (motion_graph.build_candidates).
    An ANN build measures its own recall (ann_pairs; cap: the per-frame cap the final graph
    will apply, 0 for none) and raises the lists it probes, up to max_nprobe (MAX_NPROBE), until
    the estimate reaches RECALL_TARGET; short of it, it builds exact. The result's `ann` says
    what it measured (None for an exact build asked for)."""
    X = np.asarray(features, dtype=np.float32)
    starts = np.asarray(starts, dtype=np.int64)
    max_nprobe = MAX_NPROBE if max_nprobe is None else int(max_nprobe)
    method = "exact" if new_from > 0 else resolve_method(method, len(X))
    dmax = motion_graph.threshold_distance(sigma, threshold)
    info = None
    if method == "ann":
        k, j, s, counts, info = ann_pairs(
            X,
            starts,
            dmax,
            nprobe,
            per_frame,
            seed,
            progress,
            cap=cap,
            min_jump=min_jump,
            max_nprobe=max_nprobe,
            contact_codes=contact_codes,
        )
        if not info["exact_instead"]:
            return dataclasses.replace(
                motion_graph.pair_transitions(k, j, s, counts, starts, contact_codes, min_jump), ann=info
            )
        del k, j, s  # the recall estimate stayed under the target: every pair, exactly
    if scheduler:
        from .cluster import dask_pairs

        k, j, s, n_thr, near = dask_pairs(
            X, starts, dmax, scheduler, new_from=new_from, progress=progress, window=window
        )
        counts = motion_graph.exact_counts(X, starts, dmax, new_from, n_thr)
        c = motion_graph.pair_transitions(k, j, s, counts, starts, contact_codes, min_jump, near)
    else:  # exact, in this process
        c = motion_graph.build_candidates(
            X, starts, contact_codes, sigma, threshold, min_jump, new_from, progress=progress, window=window
        )
    return dataclasses.replace(c, ann=info)


# ---- approximate neighbours: IVF lists, scanned a list at a time ---------------------------------
def ivf_lists(X: np.ndarray, nprobe: int, seed: int) -> tuple[list[np.ndarray], np.ndarray]:
    """The IVF lists of the frames (faiss k-means, seeded): each list's frames, ascending, and
    (nlist, min(nprobe, nlist)) the lists each list searches: itself first, then those whose
    centroids are nearest its centroid, nearest first (so a prefix is a smaller search)."""
    import faiss

    F, d = X.shape
    nlist = int(max(1, min(4 * np.sqrt(F), F // 40)))
    kmeans = faiss.Kmeans(d, nlist, niter=10, seed=int(seed), min_points_per_centroid=16, max_points_per_centroid=16)
    rng = np.random.default_rng(seed)
    kmeans.train(X[np.sort(rng.choice(F, min(F, 16 * nlist), replace=False))])
    quantizer = faiss.IndexFlatL2(d)
    quantizer.add(kmeans.centroids)
    _, assign = quantizer.search(X, 1)
    _, probes = quantizer.search(kmeans.centroids, int(min(nprobe, nlist)))
    own = np.arange(nlist)
    lost = ~(probes == own[:, None]).any(axis=1)  # a centroid tied with another: search itself anyway
    probes[lost, -1] = own[lost]
    first = np.argsort(probes != own[:, None], axis=1, kind="stable")  # itself first, the rest in order
    probes = np.take_along_axis(probes, first, axis=1)
    order = np.argsort(assign.ravel(), kind="stable")
    bounds = np.searchsorted(assign.ravel()[order], np.arange(nlist + 1))
    return [order[bounds[c] : bounds[c + 1]] for c in range(nlist)], probes


def _with_clip_neighbours(frames: np.ndarray, first: np.ndarray, last: np.ndarray) -> np.ndarray:
    """frames (ascending) and the frames either side of each inside its clip, ascending, unique."""
    return np.unique(np.concatenate((frames, frames[~first[frames]] - 1, frames[~last[frames]] + 1)))


def _runs_apart(frames: np.ndarray, first: np.ndarray, F: int) -> tuple[np.ndarray, np.ndarray]:
    """The block axis for ascending frames: F (a gap) before every run of consecutive frames of
    one clip and at the end; and where each frame sits on it."""
    gap = np.ones(len(frames), bool)
    gap[1:] = (frames[1:] != frames[:-1] + 1) | first[frames[1:]]
    at = np.arange(len(frames)) + np.cumsum(gap)
    axis = np.full(len(frames) + int(gap.sum()) + 1, F, np.int64)
    axis[at] = frames
    return axis, at


def block_minima(L, R, rows, cols, first, last, dmax, per_frame=0):
    """Exact local minima (k, j, S) among rows x cols (ascending frames) under dmax, at most
    per_frame (0: all) per row k, the nearest; and the ordered pairs under dmax with k a valid
    row.

    The block holds each row's and column's clip neighbours too, so every pair's 8 neighbours
    (k +- 1, j +- 1) inside the clips are in it; gaps between runs are +inf. One GEMM of the
    augmented rows (the exact build's arithmetic), a 3 x 3 minimum filter, one comparison."""
    F = len(L)
    rx, cx = _with_clip_neighbours(rows, first, last), _with_clip_neighbours(cols, first, last)
    ra, r_at = _runs_apart(rx, first, F)
    ca, c_at = _runs_apart(cx, first, F)
    E = gemm_distances(L[np.minimum(ra, F - 1)], R[np.minimum(ca, F - 1)])
    E[ra == F] = np.inf
    E[:, ca == F] = np.inf
    H = np.minimum(E[:, :-2], E[:, 1:-1])
    np.minimum(H, E[:, 2:], out=H)
    V = np.minimum(H[:-2], H[1:-1])  # the minimum of each 3 x 3 neighbourhood, itself included
    np.minimum(V, H[2:], out=V)
    C = E[1:-1, 1:-1]
    centre_row = np.zeros(len(ra), bool)
    centre_row[r_at[np.isin(rx, rows, assume_unique=True)]] = True
    centre_col = np.zeros(len(ca), bool)
    centre_col[c_at[np.isin(cx, cols, assume_unique=True)]] = True
    under = dmax > C
    under &= centre_row[1:-1, None]
    under &= centre_col[None, 1:-1]
    valid = ~first[np.minimum(ra[1:-1], F - 1)]  # rows that are i + 1 for a transition i -> j
    n_thr = int(np.count_nonzero(under[valid])) - int(np.count_nonzero(~first[rows]))  # less the pairs (k, k)
    under &= V >= C
    n, m = nonzero_2d(under)  # row-major: by row, then column
    own = ra[n + 1] != ca[m + 1]
    n, m = n[own], m[own]
    s = C[n, m]
    if per_frame > 0:  # each row's per_frame nearest minima
        order = np.lexsort((s, n))
        n, m, s = cap_per_frame(n[order], m[order], s[order], per_frame)
    return ra[n + 1], ca[m + 1], s, n_thr


def _threads() -> int:
    # on a loaded machine more threads than free cores is slower, not faster
    return max(1, min(os.cpu_count() or 1, int(os.environ.get("AVATAR_ANN_THREADS", os.cpu_count() or 1))))


#: an ANN build raises the lists it probes until its recall estimate is at least this
RECALL_TARGET = 0.95
#: ... doubling them up to this many lists; still under the target there, it builds exact instead
MAX_NPROBE = 64
#: the recall estimate checks about this many distances exactly (sample rows x frames), 300 to
#: 2,000 rows: ~1 s at 100,000 frames, ~10 s at 1,000,000
RECALL_DISTANCES = 100_000_000
#: an exact block's distance matrix (and its minimum filters) stays under about this many bytes:
#: a list with many frames is scanned a part of its rows at a time
BLOCK_BYTES = 1 << 27


def _row_chunks(rows: np.ndarray, n_cols: int) -> list[np.ndarray]:
    """rows split so that each part's block (rows and their neighbours x n_cols, ~20 bytes an
    entry with the filters) stays under BLOCK_BYTES, whatever the size of the list."""
    per = int(max(16, BLOCK_BYTES // (20 * 3 * max(n_cols, 1))))
    return [rows[a : a + per] for a in range(0, len(rows), per)]


def recall_rows(first: np.ndarray, seed: int) -> np.ndarray:
    """The frames k whose exact transitions (k - 1 -> j) an ANN build checks itself on: a seeded
    sample, ascending, of the frames that are not the first of their clip."""
    valid = np.flatnonzero(~first)
    F = len(first)
    n = int(min(len(valid), max(300, min(2000, RECALL_DISTANCES // max(F, 1)))))
    return np.sort(np.random.default_rng([int(seed), 24]).choice(valid, n, replace=False))


def sample_minima(L, R, rows, first, last, dmax, cid, min_jump: int, cap: int, codes=None, pool=None):
    """The exact build's pairs (k, j) for sample rows k (all columns, in column chunks, as exact
    blocks) as the final graph keeps the transitions k - 1 -> j: local minima under dmax, not
    within min_jump frames of k in its clip, the same foot contacts (codes[k] == codes[j], if
    given), each row's `cap` nearest (0: all)."""
    F = len(L)
    width = int(max(256, BLOCK_BYTES // (20 * 3 * max(len(rows), 1))))
    chunks = [np.arange(a, min(a + width, F)) for a in range(0, F, width)]

    def one(cols):
        return block_minima(L, R, rows, cols, first, last, dmax)[:3]

    parts = list(pool.map(one, chunks)) if pool is not None else [one(c) for c in chunks]
    k = np.concatenate([p[0] for p in parts]).astype(np.int64)
    j = np.concatenate([p[1] for p in parts]).astype(np.int64)
    d = np.concatenate([p[2] for p in parts])
    keep = (cid[k] != cid[j]) | (np.abs(j - k) > min_jump)
    if codes is not None:
        keep &= codes[k] == codes[j]
    k, j, d = k[keep], j[keep], d[keep]
    order = np.lexsort((d, k))
    k, j, d = k[order], j[order], d[order]
    if cap > 0:
        k, j, d = cap_per_frame(k, j, d, cap)
    return k, j


def recall_of(k: np.ndarray, j: np.ndarray, found: np.ndarray, F: int) -> float:
    """Share of the pairs (k, j) that `found` (sorted unordered keys min * F + max) has, a
    match within one frame (k +- 1, j +- 1) counting."""
    if len(k) == 0:
        return 1.0
    hit = np.zeros(len(k), bool)
    if len(found) == 0:
        return 0.0
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            x, y = np.clip(k + a, 0, F - 1), np.clip(j + b, 0, F - 1)
            q = np.minimum(x, y) * F + np.maximum(x, y)
            p = np.minimum(np.searchsorted(found, q), len(found) - 1)
            hit |= found[p] == q
    return float(hit.mean())


def ann_pairs(
    X,
    starts,
    dmax: float,
    nprobe: int = NPROBE,
    per_frame: int = PER_FRAME,
    seed: int = 0,
    progress=None,
    cap: int = 0,
    min_jump: int = 0,
    target: float = RECALL_TARGET,
    max_nprobe: int = MAX_NPROBE,
    contact_codes=None,
):
    """Unordered pairs {k, j} (k < j) that pass the threshold and the 8-neighbour local minimum
    on exact distances, among the frames of the IVF lists each frame's list searches, each
    frame's per_frame nearest (0: all); with their distance, the counts of the pairs and
    threshold stages, and what the build measured of itself (`info`).

    The build checks itself: the exact pairs of a seeded sample of rows (recall_rows, computed
    as exact blocks; after the nearby and contact rules, each row's `cap` nearest, as the final
    graph keeps them) against the pairs found, a match within one frame counting. While that recall
    estimate is under `target` it doubles the lists probed (scanning only the new ones) up to
    max_nprobe; info: recall (the estimate), nprobe (lists probed), lists, rows (sampled), and
    exact_instead (True when the target was not reached: the caller builds exact)."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before libgomp starts: no spinning on a busy machine
    import faiss

    faiss.omp_set_num_threads(_threads())
    X = np.ascontiguousarray(X, dtype=np.float32)
    F = len(X)
    starts = np.asarray(starts, dtype=np.int64)
    cid, first, last = clip_layout(starts, F)
    counts = {"pairs": motion_graph._valid_rows_in_new_pairs(~first, 0), "threshold": 0}
    info = {"recall": 1.0, "nprobe": 0, "lists": 0, "rows": 0, "exact_instead": False}
    if F < 2:
        z = np.zeros(0, np.int32)
        return z, z, np.zeros(0, np.float32), counts, info

    def step(f):
        if progress is not None:
            progress(f)

    top = int(max(nprobe, min(max_nprobe, 10**9)))
    members, probes = ivf_lists(X, top, seed)
    nlist = len(members)
    rows = list(augment(X))  # L, R; dropped once the blocks are done
    sample = recall_rows(first, seed)
    near_sample = np.zeros(F, bool)
    for o in (-1, 0, 1):
        near_sample[np.clip(sample + o, 0, F - 1)] = True
    step(0.05)
    keys, dists, skeys = [], [], []
    with blas_threads(1), ThreadPoolExecutor(_threads()) as pool:  # GEMMs and ufuncs release the GIL
        codes = None if contact_codes is None else np.asarray(contact_codes)
        ek, ej = sample_minima(rows[0], rows[1], sample, first, last, dmax, cid, min_jump, cap, codes, pool)
        step(0.1)
        done, cur = 0, int(min(nprobe, probes.shape[1]))
        while True:
            a, b = done, cur

            def lists(batch, a=a, b=b):
                out = []
                for c in batch:
                    if len(members[c]) and b > a:
                        cols = np.unique(np.concatenate([members[p] for p in probes[c, a:b]]))
                        for part in _row_chunks(members[c], len(cols)):
                            out.append(block_minima(rows[0], rows[1], part, cols, first, last, dmax, per_frame))
                return out

            batches = [range(x, min(x + 16, nlist)) for x in range(0, nlist, 16)]
            for n, found in enumerate(pool.map(lists, batches)):
                for k, j, s, n_thr in found:
                    key = np.minimum(k, j).astype(np.int64) * F + np.maximum(k, j)  # the unordered pair
                    keys.append(key)
                    dists.append(s)
                    skeys.append(key[near_sample[k] | near_sample[j]])
                    counts["threshold"] += n_thr
                step(0.1 + 0.85 * (a + (b - a) * (n + 1) / len(batches)) / probes.shape[1])
            skeys = [np.unique(np.concatenate(skeys))] if skeys else []
            est = recall_of(ek, ej, skeys[0] if skeys else np.zeros(0, np.int64), F)
            info.update(recall=est, nprobe=b, lists=nlist, rows=len(sample))
            if est >= target or b >= probes.shape[1]:
                break
            done, cur = b, int(min(2 * b, probes.shape[1]))
    info["exact_instead"] = bool(info["recall"] < target and info["nprobe"] < nlist)
    rows.clear()
    key, dist = np.concatenate(keys), np.concatenate(dists)
    del keys, dists
    # a pair is found from k's list, and again from j's if k is among the frames j's list searches
    order = np.argsort(key, kind="stable")
    key, dist = key[order], dist[order]
    del order
    once = np.r_[True, key[1:] != key[:-1]]
    key, dist = key[once], dist[once]
    step(1.0)
    return (key // F).astype(np.int32), (key % F).astype(np.int32), dist.astype(np.float32), counts, info
