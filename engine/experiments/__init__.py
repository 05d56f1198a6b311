"""Experiments: build one database per combination of settings over a set of clips, and
measure what each gives (coverage per source, transitions, blended-cut quality against the
natural motion, foot skating against the source, build time).

    from engine import experiments
    sweeps = [experiments.parse_sweep("threshold=0.1:0.5:5"), experiments.parse_sweep("metric=rotations,points")]
    result = experiments.run(clips, Settings(), sweeps)        # clips: [(name, Motion)]
    experiments.report.write_report(result, "report/")         # index.html, results.json, plots

A clip's *source* is the folder its file sits in (`archive/walk/x.bvh` -> `walk`), unless
`sources` names it. numpy and the engine only; the HTML report and its plots (Jinja2,
matplotlib) live in `engine.experiments.report`, imported only when a report is written.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from engine.graph import coverage, database
from engine.synthesis import walk

#: Settings an experiment may sweep (plus `weight.JOINT` for one joint's weight); the bridge
#: settings are not among them: experiments measure the graph before bridges (engine.synthesis.bridges)
SWEEPABLE = tuple(
    f.name for f in dataclasses.fields(database.Settings) if f.name != "weights" and not f.name.startswith("bridge")
)


@dataclass(frozen=True)
class Sweep:
    """One setting and the values it takes."""

    key: str
    values: tuple


def _value(key: str, text: str):
    kind = {f.name: f.type for f in dataclasses.fields(database.Settings)}.get(key, "float")
    text = text.strip()
    if kind in ("str", str):
        return text
    if kind in ("bool", bool):
        if text.lower() in ("1", "true", "yes", "on"):
            return True
        if text.lower() in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"{key}={text}: write on or off")
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{key}={text}: not a number") from None
    return int(v) if kind in ("int", int) else v


def parse_sweep(text: str, option: str = "--sweep") -> Sweep:
    """`key=a:b:n` (n values from a to b) or `key=v1,v2,...`; errors name `option`."""
    key, sep, spec = text.partition("=")
    key = key.strip().replace("-", "_")
    if not sep or not spec.strip():
        raise ValueError(f"{option} {text!r}: write KEY=A:B:N or KEY=V1,V2 (for example threshold=0.1:0.5:5)")
    if key not in SWEEPABLE and not (key.startswith("weight.") and len(key) > 7):
        raise ValueError(f"{option} {text!r}: unknown setting {key!r}; one of {', '.join(SWEEPABLE)} or weight.JOINT")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ValueError(f"{option} {text!r}: a range is A:B:N (for example 0.1:0.5:5)")
        a, b = _value("threshold", parts[0]), _value("threshold", parts[1])
        try:
            n = int(parts[2])
        except ValueError:
            raise ValueError(f"{option} {text!r}: N in A:B:N must be a whole number") from None
        if not 1 <= n <= 100:
            raise ValueError(f"{option} {text!r}: N must be between 1 and 100")
        vals = tuple(round(float(x), 10) for x in np.linspace(a, b, n))
        if key in ("max_per_frame",):
            vals = tuple(dict.fromkeys(int(round(v)) for v in vals))
    else:
        try:
            vals = tuple(
                _value(key if not key.startswith("weight.") else "threshold", v) for v in spec.split(",") if v.strip()
            )
        except ValueError as exc:
            raise ValueError(f"{option} {exc}") from None
    if not vals:
        raise ValueError(f"{option} {text!r}: no values")
    return Sweep(key, vals)


def settings_for(base: database.Settings, changes: dict) -> database.Settings:
    """base with `changes` (setting names, and weight.JOINT for one joint's weight); ValueError if invalid."""
    plain = {k: v for k, v in changes.items() if not k.startswith("weight.")}
    weights = dict(base.weights)
    weights.update({k[7:]: float(v) for k, v in changes.items() if k.startswith("weight.")})
    try:
        return dataclasses.replace(base, weights=tuple(weights.items()), **plain)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{', '.join(f'{k}={v}' for k, v in changes.items())}: {exc}") from None


def grid(sweeps) -> list[dict]:
    """Every combination of the sweeps' values, in order (the last sweep varies fastest)."""
    keys = [s.key for s in sweeps]
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(s.values for s in sweeps))]


source_of = coverage.source_of


def measure(db: database.Database, sources, walk_frames: int = 3000, visit_frames: int = 5000, seed: int = 0) -> dict:
    """Figures of one database. `sources`: a source name per clip."""
    g = db.graph
    cid = db.clip_of_frame
    src = np.asarray(list(sources), dtype=object)
    names = sorted(set(src.tolist()))
    code = np.array([names.index(s) for s in src], dtype=np.int64)
    fsrc = code[cid] if len(cid) else np.zeros(0, np.int64)
    a, b = (fsrc[g.src], fsrc[g.dst]) if len(g.src) else (np.zeros(0, np.int64), np.zeros(0, np.int64))
    cross = a != b
    per: dict[str, dict[str, Any]] = {}
    for n, s in enumerate(names):
        mine = fsrc == n
        per[s] = {
            "clips": int(np.count_nonzero(code == n)),
            "frames": int(mine.sum()),
            "frames_in_graph": int(g.alive[mine].sum()),
            "cross_source_transitions": int(np.count_nonzero(cross & ((a == n) | (b == n)))),
        }
    out = {
        "frames": db.num_frames,
        "transitions": int(len(g.src)),
        "cross_clip_transitions": int(np.count_nonzero(cid[g.src] != cid[g.dst])) if len(g.src) else 0,
        "cross_source_transitions": int(np.count_nonzero(cross)),
        "frames_in_graph": int(g.alive.sum()),
        "sigma": float(db.sigma),
        "stages": db.stage_counts(),
        "sources": per,
    }
    for s in names:
        per[s]["share_in_graph"] = per[s]["frames_in_graph"] / max(per[s]["frames"], 1)
    out["min_source_share_in_graph"] = min((per[s]["share_in_graph"] for s in names), default=0.0)
    q = walk.measure_quality(db, frames=walk_frames, seed=seed) if g.alive.any() else {}
    out["quality"] = q
    nat = q.get("natural_velocity_jump_p99", 0.0)
    out["cut_p99_over_natural_p99"] = q["walk_cut_jump_p99"] / nat if nat and "walk_cut_jump_p99" in q else None
    sk = q.get("source_skating_mean_speed")
    out["skating_over_source"] = q["walk_skating_mean_speed"] / sk if sk and "walk_skating_mean_speed" in q else None
    visited = []
    if g.alive.any() and visit_frames > 0:
        path = walk.random_walk(db, visit_frames, seed=seed)
        visited = sorted({names[i] for i in np.unique(fsrc[path])})
    out["walk_visits"] = visited
    out["walk_visits_every_source"] = len(visited) == len(names)
    return out


def run(
    clips,
    base: database.Settings,
    sweeps,
    sources=None,
    walk_frames: int = 3000,
    visit_frames: int = 5000,
    seed: int = 0,
    progress=None,
    keep=None,
    left_out: database.LeftOut | None = None,
) -> dict:
    """Build and measure one database per combination of the sweeps' values.

    clips: [(name, Motion)]; sources: a source per clip (default: source_of(name)).
    progress(fraction, what) is called between steps (raise from it to stop).
    keep: index of the run whose database is returned as result["database"] (default: the
    run closest to `base`, for the distance-matrix picture).
    left_out: if given, clips that cannot be converted are listed there (name, why) and every run
    goes on without them (result["left_out"]); otherwise one stops the experiment."""
    clips = list(clips)
    if not clips:
        raise ValueError("no clips to experiment on")
    source_by_name = None if sources is None else dict(zip((n for n, _ in clips), sources, strict=True))
    combos = grid(sweeps) or [{}]
    settings = [settings_for(base, c) for c in combos]  # all checked before any work starts
    runs = []
    kept = None
    if keep is None:
        base_json = base.to_json()
        keep = int(np.argmin([sum(s.to_json()[k] != base_json[k] for k in base_json) for s in settings]))
    for n, (changes, s) in enumerate(zip(combos, settings, strict=True)):
        if progress is not None:
            progress(n / len(combos), ", ".join(f"{k}={v}" for k, v in changes.items()) or "defaults")
        t0 = time.perf_counter()
        found: database.LeftOut | None = None if left_out is None else []
        db = database.create_database(clips, s, left_out=found)
        build = time.perf_counter() - t0
        if found and left_out is not None:  # the same clips fail every run: leave them out of the next
            left_out += found
            gone = {name for name, _ in found}
            clips = [c for c in clips if c[0] not in gone]
        if source_by_name is None:
            clip_sources = [source_of(name) for name in db.clip_names]
        else:
            by_name = source_by_name
            clip_sources = [
                by_name[name.split("#")[0]] if name not in by_name else by_name[name] for name in db.clip_names
            ]
        r = measure(db, clip_sources, walk_frames, visit_frames, seed)
        r["build_seconds"] = build
        runs.append({"changes": changes, "settings": db.settings.to_json(), **r})
        if n == keep:
            kept = (db, clip_sources)
    if progress is not None:
        progress(1.0, "done")
    return {
        "clips": [name for name, _ in clips],
        "left_out": [list(x) for x in left_out or ()],
        "sweeps": {s.key: list(s.values) for s in sweeps},
        "base_settings": base.to_json(),
        "runs": runs,
        "kept_run": keep,
        "database": kept,
    }
