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
