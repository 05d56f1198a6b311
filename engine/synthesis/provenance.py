"""Provenance: where each output frame of synthesized motion comes from.

One row per output frame: `frame` (the output frame), `clip` (the clip's path as stored in
the database), `clip_frame` (the source frame in that clip's own numbering), `labels` (the
frame's labels, `;`-separated) and `blend` (1 inside a transition's blend window, else 0).
Outside blends the output pose is the source frame's pose (joint positions in the root's
facing frame); this is how a user finds the clip behind a bad cut.
"""

from __future__ import annotations

import csv
import os

import numpy as np

from engine.graph.database import Database

HEADER = ("frame", "clip", "clip_frame", "labels", "blend")


def rows(db: Database, path: np.ndarray, blend: np.ndarray) -> list[tuple[int, str, int, str, int]]:
    """The provenance rows of a path of database frames; blend (n,) bool: inside a blend window."""
    path = np.asarray(path, dtype=np.int64)
    clip = db.clip_of_frame[path]
    src = db.source_frames(path)
    names = [n.split("#")[0] for n in db.clip_names]
    tags = [";".join(n for n, on in zip(db.label_names, r, strict=True) if on) for r in db.labels[path].tolist()]
    return [
        (t, names[int(c)], int(s), tags[t], int(b))
        for t, (c, s, b) in enumerate(zip(clip.tolist(), src.tolist(), np.asarray(blend).tolist(), strict=True))
    ]


def write_csv(db: Database, path: np.ndarray, blend: np.ndarray, out: str | os.PathLike) -> int:
    """Write the provenance CSV (HEADER); returns the rows written."""
    r = rows(db, path, blend)
    with open(out, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(HEADER)
        w.writerows(r)
    return len(r)


def read_csv(path: str | os.PathLike) -> list[dict]:
    """The rows of a provenance CSV as dicts (frame, clip_frame, blend as ints; labels as a tuple)."""
    with open(path, newline="", encoding="utf-8") as fh:
        return [
            {
                "frame": int(r["frame"]),
                "clip": r["clip"],
                "clip_frame": int(r["clip_frame"]),
                "labels": tuple(x for x in r["labels"].split(";") if x),
                "blend": int(r["blend"]),
            }
            for r in csv.DictReader(fh)
        ]
