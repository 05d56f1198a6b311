"""The current motion database and its long jobs (build, rebuild, add, load, save):
thread workers that report Progress and DatabaseReady messages to the app's screens."""

from __future__ import annotations

import threading
from pathlib import Path

from textual.worker import Worker, WorkerCancelled, get_current_worker

from engine.text import printable

from . import archive_feed, graph
from .messages import DatabaseReady, Progress
from .settings_model import defaults, parse_settings

DEFAULT_NAME = "default.avdb"


class Cancelled(Exception):
    pass


class DatabaseSession:
    """Owned by the app. `database` is the engine's object (or None)."""

    def __init__(self, app) -> None:
        self.app = app
        self.database = None
        self.path: Path | None = None
        self.settings: dict[str, str] = defaults()
        self.clips: list = []  # ClipRows the database was built from
        self.worker: Worker | None = None
        self._stop = threading.Event()
        self.last_error: str | None = None
        self.history: list[Progress] = []  # the latest progress reports, oldest first
        self.last_report: Path | None = None  # the latest experiment's index.html

    @property
    def default_path(self) -> Path:
        return self.app.archive_root / ".avatar" / DEFAULT_NAME

    @property
    def busy(self) -> bool:
        return self.worker is not None and self.worker.is_running

    # ---- messages to whoever shows the session ----------------------------------------
    def _tell(self, message) -> None:
        if isinstance(message, Progress):
            self.history = self.history[-199:] + [message]
        for name in ("databases", "synthesis", "player"):
            if self.app.is_screen_installed(name):
                self.app.get_screen(name).post_message(message)
        if not isinstance(message, Progress) or message.done:
            self.app.post_message(message)

    def _progress_from_thread(self, job: str, stop: threading.Event):
        worker = get_current_worker()

        def cancelled() -> bool:
            return stop.is_set() or worker.is_cancelled

        def report(fraction: float, text: str = "") -> None:
            if cancelled():
                raise Cancelled()
            self.app.call_from_thread(self._tell, Progress(job, float(fraction), text))

        return report, cancelled

    def _run(self, job: str, fn) -> Worker | None:
        if self.busy:
            self.app.notify(
                "A database job is running; cancel it first (Esc on the Databases screen).", severity="warning"
            )
            return None
        problem = graph.available()
        if problem:
            self.last_error = problem
            self._tell(Progress(job, 0.0, problem, done=True, error=problem))
            return None

        stop = self._stop = threading.Event()

        def work():
            report, cancelled = self._progress_from_thread(job, stop)
            try:
                result = fn(report, cancelled)
            except (Cancelled, WorkerCancelled, InterruptedError):
                self.app.call_from_thread(self._tell, Progress(job, 0.0, "cancelled", done=True, error="cancelled"))
                return
            except Exception as exc:
                text = printable(f"{type(exc).__name__}: {exc}")
                self.app.call_from_thread(self._tell, Progress(job, 0.0, text, done=True, error=text))
                return
            self.app.call_from_thread(self._finished, job, result)

        self.worker = self.app.run_worker(work, thread=True, group="database", name=job, exit_on_error=False)
        return self.worker

    def _finished(self, job: str, result) -> None:
        if result is not None:
            db, path, clips = result
            self.database = db
            if path is not None:
                self.path = Path(path)
            if clips is not None:
                self.clips = clips
            if job in ("load", "default") and clips is None:
                self.settings = graph.settings_texts(db)
        self._tell(Progress(job, 1.0, "done", done=True))
        self._tell(DatabaseReady(self.database, job))

    def cancel(self) -> bool:
        """Ask the running job to stop at its next progress report. (Not Worker.cancel():
        a thread worker cancelled before it starts stays RUNNING in Textual 8.)"""
        if self.busy:
            self._stop.set()
            return True
        return False

    # ---- jobs ------------------------------------------------------------------------
    def _load_clips(self, rows, report, start: float, span: float):

        clips = []
        for i, row in enumerate(rows):
            report(start + span * i / max(1, len(rows)), f"reading {printable(row.name)}")
            clips.append((row.name, archive_feed.load_clip_motion(row)))
        return clips

    def default_rows(self) -> list:
        """The clips of every category (the sample archive: about 3 minutes at 30 fps, built in seconds)."""
        return [r for r in self.app.entries if r.status not in ("error", "failed", "duplicate")]

    def open_default(self, rebuild: bool = False) -> None:
        """Load ARCHIVE/.avatar/default.avdb, or build it from every category at 30 fps."""
        path = self.default_path
        if path.is_file() and not rebuild:
            self.load(path, job="default")
            return
        if not self.app.entries:
            # the archive is read in the background; wait for it
            self.app.set_timer(0.5, lambda: self.open_default(rebuild))
            return
        rows = self.default_rows()
        if not rows:
            self._tell(Progress("default", 0.0, "no clips in this archive", done=True, error="no clips"))
            return
        self.build(rows, defaults(), save_to=path, job="default")

    def build(
        self, rows: list, settings: dict[str, str], save_to: Path | None = None, job: str = "build"
    ) -> Worker | None:
        values, errors = parse_settings(settings)
        if errors:
            self._tell(
                Progress(
                    job,
                    0.0,
                    "settings: " + "; ".join(f"{k} {v}" for k, v in errors.items()),
                    done=True,
                    error="invalid settings",
                )
            )
            return None
        self.settings = dict(settings)
        rows = list(rows)

        def fn(report, cancelled):
            clips = self._load_clips(rows, report, 0.0, 0.2)
            labels = graph.clip_labels(rows)
            db = graph.build(clips, values, lambda f, t="": report(0.2 + 0.75 * f, t), cancelled, labels)  # type: ignore[misc]
            if save_to is not None:
                report(0.96, "saving")
                save_to.parent.mkdir(parents=True, exist_ok=True)
                graph.save(db, save_to)
            return db, save_to, rows

        return self._run(job, fn)

    def rebuild(self, settings: dict[str, str]) -> Worker | None:
        rows = self.clips or self.default_rows()
        return self.build(rows, settings, save_to=self.path, job="rebuild")

    def load(self, path: Path, job: str = "load") -> Worker | None:
        def fn(report, cancelled):
            report(0.1, f"loading {printable(str(path))}")
            return graph.load(path), path, None

        return self._run(job, fn)

    def save(self, path: Path) -> Worker | None:
        db = self.database
        if db is None:
            self.app.notify("No database to save yet.", severity="warning")
            return None

        def fn(report, cancelled):
            report(0.5, f"saving {printable(str(path))}")
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            graph.save(db, path)
            return db, path, None

        return self._run("save", fn)

    def add(self, row) -> Worker | None:
        db = self.database
        if db is None:
            return self.build([row], self.settings, job="build")

        def fn(report, cancelled):
            clips = self._load_clips([row], report, 0.0, 0.2)
            name, motion = clips[0]
            step = lambda f, t="": report(0.2 + 0.8 * f, t)  # noqa: E731
            new = graph.add_clip(db, name, motion, step, cancelled, graph.clip_labels([row]))
            return new, None, self.clips + [row]

        return self._run("add", fn)

    def experiment(self, rows: list, out_dir: Path, sweeps=None) -> Worker | None:
        """Sweep settings over rows (graph.EXPERIMENT_SWEEPS) and write a report into out_dir."""
        values, errors = parse_settings(self.settings)
        if errors:
            self._tell(Progress("experiment", 0.0, "invalid settings", done=True, error="invalid settings"))
            return None
        rows = list(rows)

        def fn(report, cancelled):
            clips = self._load_clips(rows, report, 0.0, 0.1)
            index = graph.experiment(
                clips,
                values,
                out_dir,
                lambda f, t="": report(0.1 + 0.9 * f, t),  # type: ignore[misc]  # a default argument
                cancelled,
                sweeps or graph.EXPERIMENT_SWEEPS,
            )
            self.last_report = Path(index)
            return None

        return self._run("experiment", fn)

    def clip_action(self, row, action: str) -> None:
        if action == "base":
            self.build([row], self.settings, job="build")
            self.app.action_show("databases")
        elif action == "add":
            self.add(row)
            self.app.action_show("databases")
