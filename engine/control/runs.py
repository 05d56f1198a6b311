"""Scripted steering runs: what `avatar synth DB --steer ... | --follow PATH.json` plays.

A run drives one engine.control.controller.SteeringController for a number of frames, either
holding headings from given times (`steer_run`, the `--steer T:H,...` schedule) or
walking a path (`follow_run`), and records the motion with per-frame state for checks,
plots and the command's report lines (`scripted_run`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from engine import quat
from engine.motion import Motion
from engine.synthesis.walk import check_output_frames

from .controller import SteeringController
from .goal import ControllerSettings
from .matching import MatchingDatabase, wrap_angle
from .paths import Path, path_heading_at

if TYPE_CHECKING:
    from engine.footskate import FootskateReport
    from engine.graph.database import Database


@dataclass(frozen=True)
class SteeringRun:
    """A recorded controller run: the motion plus per-frame state for checks and plots."""

    motion: Motion
    positions: np.ndarray  # (F, 2) character ground positions (m)
    headings: np.ndarray  # (F,) character facing
    desired_headings: np.ndarray  # (F,)
    frames: np.ndarray  # (F,) database frame played
    jumps: int
    searches: int
    path_progress: np.ndarray | None = field(default=None)


def parse_steer_schedule(text: str) -> list[tuple[float, float]]:
    """'0:0,4:90,8:-90' -> [(0.0, 0.0), (4.0, pi/2), (8.0, -pi/2)]: from T seconds hold H degrees."""
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            t, h = part.split(":")
            out.append((float(t), float(np.radians(float(h)))))
        except ValueError:
            raise ValueError(f"--steer wants T:H pairs (seconds:degrees) separated by commas, got {part!r}") from None
    if not out:
        raise ValueError("--steer needs at least one T:H pair")
    return sorted(out)


def matching_db_frames(db: Database, mdb: MatchingDatabase) -> np.ndarray:
    """(N,) the motion database frame of each frame of its MatchingDatabase (a mirrored clip's
    frames map to the frames they mirror)."""
    out = np.zeros(mdb.num_frames, np.int64)
    starts = {str(n): int(db.starts[c]) for c, n in enumerate(db.clip_names)}
    for r, name in enumerate(mdb.clip_names):
        base = name.removesuffix(" (mirrored)") if mdb.mirrored[r] else name
        a, b = int(mdb.range_starts[r]), int(mdb.range_stops[r])
        out[a:b] = starts[base] + np.arange(b - a)
    return out


def _wants(db: Database, mdb: MatchingDatabase, script: str) -> Callable[[int, SteeringController], None]:
    """An on_frame hook that asks the controller for the label a script wants at each frame."""
    from engine.synthesis.script import parse_script, timeline

    want, names = timeline(db, parse_script(script))
    to_db = matching_db_frames(db, mdb)
    masks = [db.label_mask(n)[to_db] for n in names]

    def on_frame(i: int, c: SteeringController) -> None:
        c.want(masks[int(want[min(i, len(want) - 1)])])

    return on_frame


_Hook = Callable[[int, SteeringController], None]


def _both(a: _Hook | None, b: _Hook | None) -> _Hook | None:
    if a is None or b is None:
        return a or b

    def both(i: int, c: SteeringController) -> None:
        a(i, c)
        b(i, c)

    return both


def _record(
    ctrl: SteeringController, frames: int, on_frame: Callable[[int, SteeringController], None] | None = None
) -> SteeringRun:
    db = ctrl.db
    J = db.rotations.shape[1]
    rots = np.empty((frames, J, 4))
    roots = np.empty((frames, 3))
    pos = np.empty((frames, 2))
    hdg = np.empty(frames)
    des = np.empty(frames)
    fr = np.empty(frames, dtype=np.int64)
    prog = np.full(frames, np.nan)
    for i in range(frames):
        if on_frame is not None:
            on_frame(i, ctrl)
        rots[i], roots[i] = ctrl.step()
        pos[i], hdg[i], des[i], fr[i] = ctrl.position, ctrl.heading, ctrl.desired_heading, ctrl.frame
        if ctrl.path is not None:
            prog[i] = ctrl.path_progress
    motion = db.template.replace(rotations=quat.unroll(rots, axis=0), root=roots, frame_time=1.0 / db.fps, warnings=())
    return SteeringRun(
        motion, pos, hdg, des, fr, ctrl.num_jumps, ctrl.num_searches, prog if ctrl.path is not None else None
    )


def steer_run(
    db: MatchingDatabase,
    schedule: list[tuple[float, float]],
    frames: int,
    *,
    speed: float = 1.2,
    seed: int = 0,
    settings: ControllerSettings | None = None,
    also: Callable[[int, SteeringController], None] | None = None,
) -> SteeringRun:
    """Play `frames` frames holding each (time s, heading rad) of `schedule` from its time on
    (`also`: called before each frame as well, e.g. a script's wishes)."""
    first = schedule[0][1] if schedule and schedule[0][0] <= 0.0 else 0.0
    ctrl = SteeringController(db, settings, heading=first, speed=speed, seed=seed)
    times = [t for t, _ in schedule]

    def on_frame(i: int, c: SteeringController) -> None:
        t = i / db.fps
        k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
        if k >= 0 and abs(wrap_angle(schedule[k][1] - c.desired_heading)) > 1e-9:
            c.steer(heading=schedule[k][1])

    return _record(ctrl, frames, _both(on_frame, also))


def follow_run(
    db: MatchingDatabase,
    path: Path,
    frames: int,
    *,
    speed: float = 1.2,
    seed: int = 0,
    settings: ControllerSettings | None = None,
    also: Callable[[int, SteeringController], None] | None = None,
) -> SteeringRun:
    """Play `frames` frames walking `path` from its first point, facing along it."""
    start = path.points[0]
    heading = float(path_heading_at(path, 0.0))
    ctrl = SteeringController(db, settings, position=start, heading=heading, speed=speed, seed=seed)
    ctrl.follow(path)
    return _record(ctrl, frames, also)


def scripted_run(
    source: Database | MatchingDatabase | Sequence[tuple[str, Motion]],
    *,
    steer: str | None = None,
    follow: Path | Sequence[Sequence[float]] | str | os.PathLike | None = None,
    frames: int,
    seed: int = 0,
    speed: float = 1.2,
    script: str | None = None,
) -> tuple[SteeringRun, list[str]]:
    """What `avatar synth DB --steer ... | --follow PATH.json` runs: `source` is a motion
    database (engine.graph.database.Database), a MatchingDatabase or [(name, Motion)]; `follow` a
    Path, a list of [x, z] points or a JSON file name. Returns the run and report lines.
    script (a Database source only): the labels wanted over time (engine.synthesis.script's
    syntax); the run lasts the script's length and searches land on the label wanted."""
    from .matching import matching_database_for
    from .paths import load_path, path_deviation, path_from_points

    if (steer is None) == (follow is None):
        raise ValueError("give exactly one of steer and follow")
    if frames < 1:
        raise ValueError("frames must be at least 1")
    db = matching_database_for(source)
    also = None
    if script is not None:
        from engine.synthesis.script import parse_script, timeline

        frames = len(timeline(source, parse_script(script))[0])  # type: ignore[arg-type]
        also = _wants(source, db, script)  # type: ignore[arg-type]
    check_output_frames(frames, db.rotations.shape[1])
    lines = [f"steering database: {db.num_frames} frames, {len(db.range_starts)} clips (with mirrors), {db.fps:g} fps"]
    if steer is not None:
        schedule = parse_steer_schedule(steer)
        run = steer_run(db, schedule, frames, speed=speed, seed=seed, also=also)
        from .matching import MatchingJoints, facing_heading

        measured = facing_heading(run.motion.positions(), MatchingJoints.of(run.motion.names))  # of the output itself
        for k, (t, h) in enumerate(schedule):
            end = schedule[k + 1][0] if k + 1 < len(schedule) else frames / db.fps
            f = min(int(round((end - 0.5) * db.fps)), frames - 1)
            if f >= 0 and end > t:
                got = float(np.degrees(wrap_angle(measured[f])))
                lines.append(f"hold {np.degrees(h):.0f} deg from {t:g} s: heading {got:.1f} deg at {f / db.fps:.2f} s")
    else:
        path = follow
        assert path is not None  # exactly one of steer and follow
        if isinstance(path, (str, bytes, os.PathLike)):
            path = load_path(path)
        elif not isinstance(path, Path):
            path = path_from_points(path)
        run = follow_run(db, path, frames, speed=speed, seed=seed, also=also)
        prog = run.path_progress
        assert prog is not None  # follow_run records it
        done = np.flatnonzero(np.nan_to_num(prog) >= path.length - 0.05)
        upto = int(done[0]) + 1 if len(done) else frames
        d = path_deviation(path, run.positions[:upto], float(np.nan_to_num(prog)[upto - 1]))
        lines.append(
            f"path {path.length:.2f} m: covered {100 * d.final_progress:.0f}% in {upto / db.fps:.2f} s; "
            f"distance from the path mean {d.mean:.3f} m, max {d.max:.3f} m"
        )
    lines.append(f"{run.jumps} jumps in {run.searches} searches over {frames} frames")
    return run, lines


def clean_run(
    run: SteeringRun, source: Database | MatchingDatabase | Sequence[tuple[str, Motion]]
) -> tuple[Motion, FootskateReport]:
    """Footskate cleanup (engine.footskate) of a recorded run: the contacts of the clips'
    frames it played (engine.control.goal.controller_feet) as the prior, its jumps as the cuts,
    the clips' knee bends as the range. Returns (Motion, engine.footskate.FootskateReport)."""
    from engine.footskate import clean, knee_range

    from .goal import controller_feet
    from .matching import matching_database_for

    db = matching_database_for(source)
    feet = controller_feet(db)
    contacts = np.zeros((len(run.frames), 2), bool) if feet is None else feet.contacts[run.frames]
    bends = db.__dict__.get("_knee_range")
    if bends is None:
        t = db.template
        bends = db.__dict__["_knee_range"] = knee_range(db.rotations, t.names, t.parents, t.offsets)
    return clean(run.motion, contacts, run.frames, bends)


__all__ = [
    "SteeringRun",
    "parse_steer_schedule",
    "steer_run",
    "follow_run",
    "scripted_run",
    "matching_db_frames",
    "clean_run",
]
