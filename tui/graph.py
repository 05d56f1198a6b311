"""The one place the TUI calls the motion-graph engine (engine.graph.database, engine.synthesis).
Screens and the session use these functions only, so the engine's API is met here."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .messages import PlayItem, Segment

Progress = Callable[[float, str], None]


class GraphUnavailable(RuntimeError):
    pass


def _modules():
    try:
        from engine.graph import database
        from engine.synthesis import walk as synthesis
    except ImportError as exc:
        raise GraphUnavailable(f"the motion graph engine is not available ({exc})") from exc
    return database, synthesis


def available() -> str | None:
    try:
        _modules()
        return None
    except GraphUnavailable as exc:
        return str(exc)


def engine_settings(values: dict):
    """The form's parsed values -> engine.graph.database.Settings."""
    database, _ = _modules()
    fps = float(values.get("fps", 30.0))
    return database.Settings(
        fps=fps,
        sigma=float(values.get("sigma", 0.0)),
        threshold=float(values.get("threshold", 0.3)),
        nu=float(values.get("nu", 0.1)),
        root_weight=float(values.get("root_weight", 0.0)),
        weights=tuple(dict(values.get("joint_weights", {})).items()),
        blend_time=int(values.get("blend_window", 10)) / fps,
        prune=str(values.get("prune", "scc")),
    )


def settings_texts(db) -> dict[str, str]:
    """A database's settings as the form's texts (after a load)."""
    s = db.settings
    weights = ", ".join(f"{k}={v:g}" for k, v in s.weights) or "default"
    return {
        "fps": f"{s.fps:g}",
        "sigma": f"{s.sigma:.6g}",
        "threshold": f"{s.threshold:g}",
        "nu": f"{s.nu:g}",
        "blend_window": str(int(round(s.blend_time * s.fps))),
        "joint_weights": weights,
        "root_weight": f"{s.root_weight:g}",
        "prune": s.prune,
    }


def build(
    clips: list[tuple[str, Any]],
    values: dict,
    progress: Progress,
    cancelled: Callable[[], bool],
    labels: dict | None = None,
):
    """One database from all the clips (as `avatar db create` builds it, bridges included):
    progress as it goes, cancellable at each report. labels: engine.labels ranges per clip name."""
    database, _ = _modules()
    settings = engine_settings(values)

    def step(fraction: float, text: str = "") -> None:
        if cancelled():
            raise InterruptedError("cancelled")
        progress(0.97 * fraction, text)

    progress(0.0, f"{len(clips)} clips")
    db = database.create_database(clips, settings, progress=step, labels=labels)
    progress(0.98, "bridges")
    from engine.synthesis import bridges

    db = bridges.connect(db)
    progress(1.0, "graph")
    _ = db.graph, coverage(db)  # the pruned graph and its coverage, computed here rather than on the event loop
    return db


def add_clip(db, name: str, motion, progress: Progress, cancelled: Callable[[], bool], labels: dict | None = None):
    database, _ = _modules()
    from engine.synthesis import bridges

    progress(0.0, f"adding {name}")
    new = bridges.connect(database.add_clips(db, [(name, motion)], labels=labels))
    _ = new.graph, coverage(new)
    return new


def load(path):
    _modules()
    from engine.graph import avdb

    db = avdb.load_database(path)
    _ = db.graph, coverage(db)
    return db


def save(db, path) -> None:
    _modules()
    from engine.graph import avdb

    avdb.save_database(db, path)


def stats(db) -> list[tuple[str, str]]:
    """The Databases screen's table: short labels and values, so both columns fit an 80-column
    terminal (the settings, fps included, are beside it; the warnings below it: `warnings`)."""
    g = db.graph
    F = db.num_frames
    rows = [
        ("clips", str(db.num_clips)),
        ("frames", f"{F} ({F / db.settings.fps:.1f} s)"),
        ("sigma", f"{db.sigma:.4g}"),
        ("transitions after", ""),
    ]
    for stage, n in db.stage_counts().items():
        rows.append((f"  {stage.replace('_', ' ')}", str(n)))
    alive = int(np.count_nonzero(g.alive))
    rows.append(("strongly connected", f"{alive} frames ({alive / max(F, 1):.0%})"))
    rows.append(("bridges", str(len(db.bridge_src))))
    from engine.graph.database import label_summary

    for name, t in label_summary(db).items():
        share = t["frames_in_graph"] / max(t["frames"], 1)
        rows.append((f"label {name}", f"{t['frames_in_graph']}/{t['frames']} in the graph ({share:.0%})"))
    return rows


def warnings(db) -> list[str]:
    return [str(w) for w in db.warnings]


def clip_labels(rows) -> dict:
    """engine.labels ranges per clip name of archive rows: the row's category on every frame,
    and its sidecar's ranges (NAME.labels.csv beside the original)."""
    from engine import labels

    out = {}
    for row in rows:
        ranges = ()
        if row.category and labels.category(f"{row.category}/x"):
            ranges = (labels.LabelRange(0, 2**62, labels.normalize(row.category)),)
        if row.file:
            ranges += labels.clip_ranges(row.file)
        out[row.name] = ranges
    return out


def clip_names(db) -> list[str]:
    return list(db.clip_names)


def coverage(db) -> list[dict]:
    """Per clip: name, frames, frames_in_graph, and `reason` when few or none are in the graph."""
    from engine.graph import coverage as cov

    return cov.clip_coverage(db)


#: What the Databases screen's experiment sweeps (docs/experiments.md).
EXPERIMENT_SWEEPS = ("threshold=0.1:0.5:5", "metric=rotations,points")


def experiment(
    clips, values: dict, out_dir, progress: Progress, cancelled: Callable[[], bool], sweeps=EXPERIMENT_SWEEPS
):
    """Run `avatar experiment` on clips with the form's settings as the base; returns index.html."""
    _modules()
    from engine import experiments
    from engine.experiments import report

    def step(fraction: float, text: str = "") -> None:
        if cancelled():
            raise InterruptedError("cancelled")
        progress(0.95 * fraction, text)

    result = experiments.run(
        clips, engine_settings(values), [experiments.parse_sweep(x) for x in sweeps], progress=step
    )
    progress(0.96, "writing the report")
    return report.write_report(result, out_dir)


def _where(db, frame: int) -> tuple[str, int]:
    c = int(db.clip_of_frame[frame])
    return db.clip_names[c], int(frame - db.starts[c])


def segments_of_path(db, path: np.ndarray) -> tuple[Segment, ...]:
    """Runs of consecutive database frames: each run starts at a transition."""
    path = np.asarray(path)
    if len(path) == 0:
        return ()
    cuts = np.concatenate([[0], np.flatnonzero(path[1:] != path[:-1] + 1) + 1, [len(path)]])
    out = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        clip, f = _where(db, int(path[a]))
        out.append(Segment(int(a), int(b), clip, f))
    return tuple(out)


def check_script(db, text: str) -> str:
    """What is wrong with a script for this database, in plain words ("" when it can be played):
    the CLI's parser (engine.synthesis.script), its errors without the option's name."""
    from engine.synthesis import script

    try:
        script.timeline(db, script.parse_script(text))
    except script.ScriptError as exc:
        return str(exc).removeprefix("--script: ").removeprefix("--script ")
    return ""


def script_item(db, text: str, seed: int = 0) -> PlayItem:
    """The motion of a script (engine.synthesis.script.play_script), its segments as spans."""
    from engine.synthesis import script

    r = script.play_script(db, text, seed=seed)
    cuts = np.concatenate([[0], np.flatnonzero(r.want[1:] != r.want[:-1]) + 1, [len(r.want)]])
    spans = tuple((int(a), int(b), r.labels[int(r.want[a])]) for a, b in zip(cuts[:-1], cuts[1:], strict=True))
    item = synthesized(db, r.motion, f"script: {text}", r.path)
    return replace(item, spans=spans)


def synthesized(db, motion, title: str, path: np.ndarray) -> PlayItem:
    """A played item of synthesized motion: its segments and provenance rows (once per item)."""
    from engine.synthesis import provenance
    from engine.synthesis.walk import blend_window

    path = np.asarray(path)
    rows = provenance.rows(db, path, blend_window(db, path))
    return PlayItem(motion, title, segments_of_path(db, path), frames=path, provenance=tuple(rows))


def random_walk(db, seed: int, seconds: float) -> PlayItem:
    _, synthesis = _modules()
    frames = max(2, int(round(seconds * db.settings.fps)))
    path = synthesis.random_walk(db, frames, seed=seed)
    motion = synthesis.render_path(db, path)
    return synthesized(db, motion, f"random walk, seed {seed}", path)


def clean_feet(db, item: PlayItem):
    """The motion of a synthesized item with its foot skating cleaned up (engine.footskate), as
    saves write it; the motion as is when the item has no database frames."""
    if db is None or item.frames is None or len(item.frames) == 0 or int(np.max(item.frames)) >= db.num_frames:
        return item.motion
    from engine.footskate import clean_path

    return clean_path(db, item.frames, item.motion)[0]


@dataclass(frozen=True)
class Choice:
    """One upcoming transition in choice mode."""

    probability: float  # its share at the frame it leaves from
    reach: float  # that a random walk from now takes exactly this transition first
    clip: str
    frame: int
    root_path: np.ndarray  # (N, 2) top-down (right, forward) from the avatar at the walk's end
    frames_ahead: int
    token: Any  # the engine's Choice
    leads_to: str = ""  # what it leads to: the target's labels and where the root goes (Lee's higher layer)
    at: int = 0  # the walk's length when it was listed: `frames_ahead` counts from there


def label_names(db) -> tuple[str, ...]:
    """The labels a live request can ask for: those with frames in the graph."""
    alive = db.graph.alive
    return tuple(n for k, n in enumerate(db.label_names) if (db.labels[:, k] & alive).any())


def frame_at(db, item: PlayItem, index: int) -> int | None:
    """The database frame a synthesized item shows at `index` (from its segments)."""
    seg = item.segment_at(index)
    if seg is None or seg.clip not in db.clip_names:
        return None
    c = db.clip_names.index(seg.clip)
    return int(db.starts[c] + seg.source_frame + index - seg.start)


def shares(probabilities) -> list[int]:
    """Whole percentages of each among `probabilities`, summing to exactly 100 (the largest
    remainders round up), so the choices shown read as the chances among themselves."""
    p = np.asarray(probabilities, float)
    if len(p) == 0:
        return []
    total = float(p.sum())
    exact = 100.0 * (p / total if total > 0 else np.full(len(p), 1.0 / len(p)))
    out = np.floor(exact).astype(int)
    for i in np.argsort(-(exact - out), kind="stable")[: 100 - int(out.sum())]:
        out[i] += 1
    return [int(v) for v in out]


def request_from(db, seed: int, item: PlayItem, shown: int, label: str):
    """An action request from the frame on screen of a played item (not yet a live walk): a
    LiveWalk that starts at that frame, where the avatar stands and faces, planned to `label`.
    Returns (walk, plan), or None when the frame is not the database's;
    engine.control.actions.Unreachable says why the label cannot be reached."""
    from engine import quat

    frame = frame_at(db, item, shown)
    if frame is None:
        return None
    m = item.motion
    live = LiveWalk(db, seed, frame, m.root[shown][[0, 2]], float(quat.yaw(m.rotations[shown][0])))
    return live, live.request(label, 0)


class LiveWalk:
    """Choice mode: a walk that grows as it plays (engine.synthesis.Walker). `choices(k)`
    lists the transitions ahead of its end, `take(choice)` walks on through that one,
    `take_default()` walks on by chance for about a second."""

    WINDOW_SECONDS = 60.0  # what the player holds; the whole walk is kept for saving

    def __init__(self, db, seed: int, start: int | None = None, position=None, facing: float | None = None) -> None:
        _, synthesis = _modules()
        self.db = db
        self.seed = seed
        self.start = 0  # first frame of the played window
        self.walker = synthesis.Walker(db, seed=seed, start=start, position=position, facing=facing)
        pose = self.walker.pose()
        self.frames = [pose.frame]
        self.rotations = [pose.rotations]
        self.roots = [pose.root]
        self._extend(int(round(2 * db.settings.fps)))

    def _extend(self, n: int) -> None:
        for _ in range(n):
            pose = self.walker.step()
            self.frames.append(pose.frame)
            self.rotations.append(pose.rotations)
            self.roots.append(pose.root)

    def item(self, whole: bool = False) -> PlayItem:
        """The played window (the last WINDOW_SECONDS), or the whole walk (for saving)."""
        a = 0 if whole else self.start
        motion = self.db.skeleton_motion(np.stack(self.rotations[a:]), np.stack(self.roots[a:]))
        return synthesized(self.db, motion, f"choice mode, seed {self.seed}", np.asarray(self.frames[a:]))

    def trim(self) -> int:
        """Slide the window so playback stays cheap on a long walk; returns frames dropped."""
        excess = len(self.frames) - self.start - int(self.WINDOW_SECONDS * self.db.settings.fps)
        if excess <= 0:
            return 0
        self.start += excess
        return excess

    def _local(self, xz: np.ndarray) -> np.ndarray:
        """World ground points (N, 2: x, z) -> (right, forward) of the avatar at the walk's
        end, so each preview reads like the avatar sees it: ahead is up, right is right."""
        origin = np.asarray(self.roots[-1])[[0, 2]]
        d = np.asarray(xz, float) - origin
        yaw = float(self.walker.facing)  # forward = (sin yaw, cos yaw) in (x, z)
        s, c = np.sin(yaw), np.cos(yaw)
        forward = d[:, 0] * s + d[:, 1] * c
        right = d[:, 1] * s - d[:, 0] * c
        return np.stack([right, forward], axis=1)

    def root_path_so_far(self, seconds: float = 3.0) -> np.ndarray:
        n = int(seconds * self.db.settings.fps)
        return self._local(np.asarray(self.roots[-n:])[:, [0, 2]])

    def choices(self, k: int) -> list[Choice]:
        """The k best transitions ahead of the walk's end (engine.synthesis.walk.choices)."""
        _, synthesis = _modules()
        out = []
        for c in self.walker.choices(k, distinct=True):
            clip, f = _where(self.db, int(c.target))
            path = np.concatenate([np.asarray(self.roots[-1])[None, [0, 2]], np.asarray(c.root_path)[:, [0, 2]]])
            labels, where = synthesis.choice_group(self.db, c.path, path, self.walker.facing)
            out.append(
                Choice(
                    float(c.probability),
                    float(c.reach_probability),
                    clip,
                    f,
                    self._local(path),
                    int(c.frames_ahead),
                    c,
                    f"{labels.replace(';', ' ')} {where}".strip(),
                    len(self.frames),
                )
            )
        return out

    def still_open(self, choice: Choice) -> Choice | None:
        """`choice` as it stands now that the walk has grown since it was listed: the same
        transition, fewer frames ahead, while the walk went the way it would have (the clip on
        to the choice's source); None once the walk passed the source or went elsewhere."""
        done = len(self.frames) - choice.at
        if done == 0:
            return choice
        c = choice.token
        if done > c.frames_ahead or list(self.frames[choice.at :]) != [int(v) for v in c.path[:done]]:
            return None
        token = replace(
            c,
            frames_ahead=c.frames_ahead - done,
            path=c.path[done:],
            root_path=c.root_path[done:],
            facing=c.facing[done:],
        )
        return replace(choice, frames_ahead=token.frames_ahead, token=token, at=len(self.frames))

    def take(self, choice: Choice) -> None:
        """Walk on through `choice` (as still_open gives it now)."""
        self.walker.request(choice.token)
        self._extend(choice.frames_ahead + 1 + int(round(0.5 * self.db.settings.fps)))

    def take_default(self, follow: Choice | None = None) -> Choice | None:
        """Walk on for about a second: with `follow` (a choice on screen), along its clip up to
        its source, so the choices shown (all on that clip ahead) stay open until the walk
        reaches each; by chance after that, or without one."""
        if follow is not None:
            c = follow.token
            self.walker.request(replace(c, path=c.path[: c.frames_ahead]))  # the clip only, no jump
        self._extend(int(round(self.db.settings.fps)))
        return None

    def request(self, label: str, shown: int):
        """An action request (engine.control.actions) from the frame on screen, `shown`
        (an index into the whole walk): the walk after it is dropped and planned again to
        the label's nearest run, which it plays before walking on by chance. Returns the
        plan (its `seconds` until the label shows); engine.control.actions.Unreachable says why not."""
        from engine.control import actions

        _, synthesis = _modules()
        shown = max(0, min(int(shown), len(self.frames) - 1))
        frame = int(self.frames[shown])
        p = actions.plan(self.db, frame, label)  # (raises before anything changes)
        del self.frames[shown + 1 :], self.rotations[shown + 1 :], self.roots[shown + 1 :]
        from engine import quat

        root = np.asarray(self.roots[-1])
        self.walker = synthesis.Walker(
            self.db,
            seed=self.seed + len(self.frames),
            start=frame,
            position=root[[0, 2]],
            facing=float(quat.yaw(np.asarray(self.rotations[-1])[0])),
        )
        self.walker.follow(p.path, hold=self.db.label_mask(p.label))
        self._extend(len(p.path) + int(round(2 * self.db.settings.fps)))
        return p
