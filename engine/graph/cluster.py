"""Exact builds on a Dask cluster (dask.distributed): the distance matrix's row blocks as tasks.

The augmented feature rows (engine.graph.distances.augment) and the clip layout are
scattered to the workers once (broadcast); each task is one row block of S against the
columns to its right (engine.graph.motion_graph.block_pairs, the same function the local
build runs) and returns only its pairs that pass the threshold and the local-minimum test,
plus a count. The client joins them in block order and runs everything that needs the
whole graph (nearby, contacts, per-frame cap, SCC), so the result is identical to a local
exact build. docs/scaling.md gives the cost model and how to run a cluster.

dask is imported lazily, inside dask_pairs: the engine's core needs only numpy and scipy.
"""

from __future__ import annotations

import os

import numpy as np

from . import motion_graph
from .distances import augment, blas_threads, clip_layout, window_rows

#: a task's work buffer (rows x F float32) stays under this many bytes
TASK_BYTES = 1 << 28


def task_rows(F: int) -> int:
    """Rows per task: a buffer under TASK_BYTES, at least 32 tasks (so N workers balance), and
    64..2048 rows (a task's GEMM, rows x F x d, dwarfs its scheduling, ~1 ms)."""
    return int(max(64, min(2048, TASK_BYTES // (4 * max(F, 1)), -(-F // 32))))


def scheduler_address(address: str | None) -> str | None:
    """The address to use: the one given, else DASK_SCHEDULER_ADDRESS, else None (local)."""
    return address or os.environ.get("DASK_SCHEDULER_ADDRESS") or None


def _task(L, R, first, last, starts, win, block, new_from, dmax):
    with blas_threads(1):
        return motion_graph.block_pairs(L, R, block, new_from, dmax, first, last, starts, win=win)


def dask_pairs(
    X,
    starts,
    dmax: float,
    address: str,
    new_from: int = 0,
    block_rows: int | None = None,
    progress=None,
    timeout: float = 10.0,
    window: int = 0,
):
    """motion_graph.exact_pairs, with the row blocks run as tasks on the cluster at `address`
    (window: as for motion_graph.build_candidates)."""
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - a dependency of the package
        raise RuntimeError("Dask builds need dask[distributed]: pip install 'dask[distributed]'") from exc
    F = len(X)
    if F == 0:
        return motion_graph.join_parts([], len(starts) - 1)
    starts = np.asarray(starts, dtype=np.int64)
    _, first, last = clip_layout(starts, F)
    L, R = augment(X)
    win = window_rows(X, starts, window) if window > 0 else None
    blocks = motion_graph.row_blocks(F, new_from, block_rows or task_rows(F))
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise ConnectionError(
            f"cannot reach the Dask scheduler at {address} ({exc}); start one with `dask scheduler`"
        ) from None
    try:
        if not client.scheduler_info().get("workers"):
            client.wait_for_workers(1, timeout=timeout)
        data = client.scatter([L, R, first, last, starts], broadcast=True)
        data.append(None if win is None else client.scatter(win, broadcast=True))
        futures = [
            client.submit(_task, *data, b, new_from, dmax, key=f"avatar-block-{b[0]}-{F}", pure=False) for b in blocks
        ]
        index = {f.key: n for n, f in enumerate(futures)}
        parts: list = [None] * len(blocks)
        for done, fut in enumerate(as_completed(futures), start=1):
            parts[index[fut.key]] = fut.result()
            fut.release()
            if progress is not None:
                progress(done / len(blocks))
    finally:
        client.close()
    return motion_graph.join_parts(parts, len(starts) - 1)
