"""Exact, blocked frame distances for the motion graph (engine.graph.motion_graph): the augmented
rows whose product is the squared feature distance, that product clamped at zero (`gemm_distances`,
the one place every build path forms a distance), its closed-form mean, the clip layout,
a fast sparse nonzero, per-thread work buffers, and numpy's OpenBLAS held to a thread count.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os
import threading
from dataclasses import dataclass

import numpy as np

from .features import clip_ids


# ---- BLAS threads ------------------------------------------------------------------------
def _openblas():
    import numpy

    here = os.path.dirname(numpy.__file__)
    for path in sorted(glob.glob(os.path.join(here, "..", "numpy.libs", "*openblas*"))) + sorted(
        glob.glob(os.path.join(here, ".libs", "*openblas*"))
    ):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, set_ in (
            ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
            ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
            ("openblas_get_num_threads", "openblas_set_num_threads"),
        ):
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
def augment(features: np.ndarray, chunk: int = 8192) -> tuple[np.ndarray, np.ndarray]:
    """Left and right augmented rows whose product is the squared distance.

    The rows are centred first: distances do not change when every row moves by the same
    vector, and small norms lose less of the float32 |a|^2 + |b|^2 - 2 a.b to cancellation.
    Rows are centred in float64 a chunk at a time, so no float64 copy of the whole matrix is
    made (fresh memory costs page faults; the result is the same)."""
    src = np.asarray(features)
    F, d = src.shape
    L = np.empty((F, d + 2), np.float32)
    R = np.empty((F, d + 2), np.float32)
    mean = src.mean(axis=0, dtype=np.float64) if F else np.zeros(d)
    for a in range(0, F, chunk):
        f = (src[a : a + chunk].astype(np.float64) - mean).astype(np.float32)
        f64 = f.astype(np.float64)
        n2 = np.einsum("ij,ij->i", f64, f64).astype(np.float32)
        L[a : a + chunk, :d] = f
        L[a : a + chunk, d] = n2
        L[a : a + chunk, d + 1] = 1.0
        R[a : a + chunk, :d] = -2.0 * f
        R[a : a + chunk, d] = 1.0
        R[a : a + chunk, d + 1] = n2
    return L, R


def gemm_distances(left: np.ndarray, right: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """S = |a - b|^2 between augmented rows (`augment`: left rows of L, right rows of R), one
    float32 GEMM, clamped at 0 in place.

    In float32, |a|^2 + |b|^2 - 2 a.b comes out slightly below zero (by rounding, ~1e-7 of the
    norms) for two frames that are the same or nearly so: a clip given twice, a copy of a take,
    a loop whose cycles repeat. A squared distance is never negative, so such a pair is 0, the
    distance it is within rounding. NaN stays NaN (np.maximum keeps it), so a bad feature is
    still caught where the database is checked. Every path that forms a distance (the exact
    blocks, the ANN lists, the Dask tasks, the counts, coverage) calls this."""
    out = np.matmul(left, right.T, out=out)
    np.maximum(out, np.float32(0.0), out=out)
    return out


@dataclass(frozen=True)
class WindowRows:
    """Feature rows that are 2w + 1 per-frame rows side by side (offsets -w .. w from the frame,
    clamped inside its clip), as the points metric makes them (engine.graph.features.point_features,
    root term off). Their cross term is a sum along diagonals of the per-frame products,

        f_a . f_b = sum_o x_{a+o} . x_{b+o}     (a, b at least w frames inside their clips)

    so a block of S costs one GEMM of the per-frame rows (1/(2w+1) of the width) and 2w + 1
    shifted additions, instead of one GEMM of the full rows. Frames nearer than w to a clip's
    ends (whose windows are clamped) are computed from the full rows.

    x: (F + 2w, p) per-frame rows, centred, times -2, with w zero rows either end (frame k at
    row k + w); y: the same, not times -2; n2: (F,) squared norms of the full rows centred the
    same way; edge: (F,) frames within w of their clip's first or last frame."""

    w: int
    x: np.ndarray
    y: np.ndarray
    n2: np.ndarray
    edge: np.ndarray


def window_rows(features: np.ndarray, starts: np.ndarray, w: int, chunk: int = 8192) -> WindowRows | None:
    """WindowRows of features made of 2w + 1 per-frame rows (None when w < 1 or they cannot be)."""
    X = np.asarray(features)
    F, d = X.shape
    n = 2 * w + 1
    if w < 1 or d % n or F == 0:
        return None
    p = d // n
    mid = X[:, w * p : (w + 1) * p]  # each frame's own rows: offset 0
    mu = mid.mean(axis=0, dtype=np.float64)
    y = np.zeros((F + 2 * w, p), np.float32)
    n2 = np.empty(F, np.float32)
    full = np.tile(mu, n)
    for a in range(0, F, chunk):
        y[w + a : w + min(a + chunk, F)] = (mid[a : a + chunk].astype(np.float64) - mu).astype(np.float32)
        f = X[a : a + chunk].astype(np.float64) - full
        n2[a : a + chunk] = np.einsum("ij,ij->i", f, f)
    k = np.arange(F)
    cid = clip_ids(np.asarray(starts, dtype=np.int64))
    starts = np.asarray(starts, dtype=np.int64)
    edge = (k - starts[cid] < w) | (starts[cid + 1] - 1 - k < w)
    return WindowRows(w, -2.0 * y, y, n2, edge)


#: rows and columns of a windowed block's per-frame product done at a time (its tile stays in
#: cache while the 2w + 1 shifted sums read it: 256 x 256 was fastest here, 1.7x of 1024 x 1024)
_TILE = 256


def block_distances(
    L, R, rs: int, re: int, lo: int, hi: int, out: np.ndarray, win: WindowRows | None = None, bufs=None
):
    """S for frames rs..re-1 against frames lo..hi-1 into out (re - rs, hi - lo), clamped at 0:
    one GEMM of the augmented rows (gemm_distances), or with WindowRows the diagonal sums of the
    per-frame products (the same S up to float32 rounding, several times fewer flops)."""
    if win is None:
        return gemm_distances(L[rs:re], R[lo:hi], out=out)
    bufs = bufs if bufs is not None else _Buffers()
    w, nr, W = win.w, re - rs, hi - lo
    for r0 in range(0, nr, _TILE):
        th = min(_TILE, nr - r0)
        A = win.x[rs + r0 : rs + r0 + th + 2 * w]  # frames rs + r0 - w .. rs + r0 + th + w - 1, times -2
        for c0 in range(0, W, _TILE):
            tw = min(_TILE, W - c0)
            G = bufs.get("G", (th + 2 * w) * (tw + 2 * w), np.float32).reshape(th + 2 * w, tw + 2 * w)
            np.matmul(A, win.y[lo + c0 : lo + c0 + tw + 2 * w].T, out=G)
            o = out[r0 : r0 + th, c0 : c0 + tw]
            np.add(G[:th, :tw], G[1 : th + 1, 1 : tw + 1], out=o)
            for k in range(2, 2 * w + 1):
                o += G[k : k + th, k : k + tw]
    out += win.n2[rs:re, None]
    out += win.n2[None, lo:hi]
    er = np.flatnonzero(win.edge[rs:re])
    if len(er):
        out[er] = gemm_distances(L[rs + er], R[lo:hi])
    ec = np.flatnonzero(win.edge[lo:hi])
    if len(ec):
        out[:, ec] = gemm_distances(L[rs:re], R[lo + ec])
    np.maximum(out, np.float32(0.0), out=out)
    return out


def mean_distance(features: np.ndarray, starts: np.ndarray, chunk: int = 1 << 16) -> float:
    """Exact mean of D(i, j) over every valid row i and every column j (float64 sums; big
    inputs a chunk of rows at a time, so no float64 copy of the whole matrix is made)."""
    F = len(features)
    first = np.zeros(F, dtype=bool)
    first[np.asarray(starts[:-1], dtype=np.int64)] = True
    if chunk >= F:
        f = np.asarray(features, dtype=np.float64)
        rows = f[~first]  # rows of S are k = i + 1: every frame that is not a clip start
        if len(rows) == 0 or len(f) == 0:
            return 0.0
        return float((rows * rows).sum(1).mean() + (f * f).sum(1).mean() - 2.0 * rows.mean(0) @ f.mean(0))
    n_rows = int(np.count_nonzero(~first))
    if n_rows == 0:
        return 0.0
    d = features.shape[1]
    sq_rows = sq_all = 0.0
    sum_rows, sum_all = np.zeros(d), np.zeros(d)
    for a in range(0, F, chunk):
        f = np.asarray(features[a : a + chunk], dtype=np.float64)
        v = ~first[a : a + chunk]
        n2 = np.einsum("ij,ij->i", f, f)
        sq_all += float(n2.sum())
        sq_rows += float(n2[v].sum())
        sum_all += f.sum(0)
        sum_rows += f[v].sum(0)
    return float(sq_rows / n_rows + sq_all / F - 2.0 * (sum_rows / n_rows) @ (sum_all / F))


def clip_layout(starts: np.ndarray, F: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(clip id, is first frame of its clip, is last frame of its clip), each (F,)."""
    starts = np.asarray(starts, dtype=np.int64)
    cid = clip_ids(starts)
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
