"""Databases screen: the current motion database, its statistics and clips; create,
load, save, add clips; the settings form; builds show progress and can be cancelled."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import DataTable, Header, ProgressBar, Static

from engine.text import printable

from .. import graph
from ..messages import DatabaseReady, Progress
from ..widgets.footer import KeysFooter
from .dialogs import AskDialog
from .settings import SettingsScreen

if TYPE_CHECKING:
    from ..session import DatabaseSession


def shown_path(path: Path) -> str:
    """A path as the user would type it here: relative to the working folder when inside it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


class DatabasesScreen(Screen):
    BINDINGS = [
        Binding("n", "new", "New"),
        Binding("e", "settings", "Settings"),
        Binding("b", "rebuild", "Rebuild", show=False),
        Binding("o", "load", "Load"),
        Binding("w", "save", "Save"),
        Binding("i", "add", "Add clip", show=False),
        Binding("x", "experiment", "Experiment", show=False),
        Binding("escape", "cancel", "Cancel build", show=False),
    ]

    def __init__(self, view_args: dict | None = None, **kwargs) -> None:
        super().__init__(**kwargs)

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            with Vertical(id="db-main"):
                yield Static(id="db-title", markup=False)
                yield ProgressBar(total=1.0, id="db-progress", show_eta=False)
                yield Static(id="db-job", markup=False)
                yield Static(id="db-warnings", markup=False)
                yield DataTable(id="db-stats", cursor_type="row", show_header=True)
            with Vertical(id="db-side"):
                yield Static(id="db-settings", markup=False)
                yield Static(id="db-clips", markup=False)
        yield KeysFooter()

    def on_mount(self) -> None:
        self.sub_title = "Databases"
        table = self.query_one("#db-stats", DataTable)
        table.add_columns("statistic", "value")
        self.refresh_view()
        if self.session.history:  # what happened before this screen was first shown
            self.on_progress(self.session.history[-1])

    @property
    def session(self) -> DatabaseSession:
        return self.app.session  # type: ignore[attr-defined]  # Screen.app is App[Any], ours is an AvatarApp

    def refresh_view(self) -> None:
        s = self.session
        title = Text()
        if s.database is None:
            title.append("No database yet.", style="bold")
            problem = graph.available()
            if problem:
                title.append("\n" + printable(problem), style="red")
            else:
                title.append("  n: new from the selected archive clip, o: load a .avdb")
        else:
            title.append(printable(shown_path(s.path) if s.path else "(unsaved)"), style="bold")
        self.query_one("#db-title", Static).update(title)
        table = self.query_one("#db-stats", DataTable)
        table.clear()
        if s.database is not None:
            for k, v in graph.stats(s.database):
                table.add_row(Text(k), Text(v, justify="right"))
        warnings: list[str] = graph.warnings(s.database) if s.database is not None else []
        self.query_one("#db-warnings", Static).update(
            # one line each, cut with … where narrow (the whole text: avatar db info)
            Text(
                "\n".join(f"warning: {printable(w)}" for w in warnings),
                style="yellow",
                no_wrap=True,
                overflow="ellipsis",
            )
        )
        self.query_one("#db-warnings", Static).display = bool(warnings)
        st = Text("settings\n", style="bold")
        for k, v in s.settings.items():
            st.append(f"  {k} = {printable(v)}\n")
        self.query_one("#db-settings", Static).update(st)
        self.query_one("#db-clips", Static).update(coverage_text(graph.coverage(s.database) if s.database else []))

    # ---- messages from the session's workers -----------------------------------------
    def on_progress(self, message: Progress) -> None:
        bar = self.query_one("#db-progress", ProgressBar)
        bar.update(progress=message.fraction if not message.done or not message.error else 0.0)
        if message.done:
            bar.update(progress=1.0 if not message.error else 0.0)
            text = f"{message.job}: {message.error or 'done'}"
            if message.job == "experiment" and not message.error and self.session.last_report is not None:
                text += f": report in {printable(str(self.session.last_report))}"
        else:
            text = f"{message.job}: {message.text} ({message.fraction:.0%})  Esc cancels"
        job = self.query_one("#db-job", Static)
        job.update(Text(text, style="red" if message.error else ""))

    def on_database_ready(self, message: DatabaseReady) -> None:
        self.refresh_view()

    # ---- actions --------------------------------------------------------------------------
    def _archive_selection(self):
        if self.app.is_screen_installed("archive"):
            return self.app.get_screen("archive").selected()  # type: ignore[attr-defined]  # an ArchiveScreen
        return None

    def action_new(self) -> None:
        row = self._archive_selection()
        rows = [row] if row is not None else self.session.default_rows()
        if rows:
            self.session.build(rows, self.session.settings, job="build")
        else:
            self.app.notify("Select a clip on the Archive screen first.", severity="warning")

    def action_settings(self) -> None:
        def done(values: dict | None) -> None:
            if values is not None:
                self.session.settings = values
                self.refresh_view()
                self.session.rebuild(values)

        self.app.push_screen(SettingsScreen(self.session.settings), done)

    def action_rebuild(self) -> None:
        self.session.rebuild(self.session.settings)

    def action_load(self) -> None:
        def done(path: str | None) -> None:
            if path:
                self.session.load(Path(path))

        default = str(self.session.path or self.session.default_path)
        self.app.push_screen(
            AskDialog(
                "Load a motion database (.avdb):",
                default,
                validate=lambda v: "" if Path(v).is_file() else "no such file",
            ),
            done,
        )

    def action_save(self) -> None:
        def done(path: str | None) -> None:
            if path:
                self.session.save(Path(path))

        default = str(self.session.path or self.session.default_path)
        self.app.push_screen(
            AskDialog(
                "Save the motion database as:",
                default,
                validate=lambda v: "" if v.endswith(".avdb") else "the name must end in .avdb",
            ),
            done,
        )

    def action_add(self) -> None:
        row = self._archive_selection()
        if row is None:
            self.app.notify("Select a clip on the Archive screen first.", severity="warning")
            return
        self.session.add(row)

    def action_experiment(self) -> None:
        """Sweep the threshold and the metric over the database's clips (or the walks and runs)."""
        rows = self.session.clips or self.session.default_rows()
        if not rows:
            self.app.notify("No clips to experiment on: build a database first.", severity="warning")
            return
        out = self.app.archive_root / ".avatar" / "experiment"  # type: ignore[attr-defined]  # Screen.app is App[Any]
        if self.session.experiment(rows, out, graph.EXPERIMENT_SWEEPS):
            self.app.notify(f"Experiment on {len(rows)} clips: {', '.join(graph.EXPERIMENT_SWEEPS)}")

    def action_cancel(self) -> None:
        if self.session.cancel():
            self.app.notify("Cancelling…")


def coverage_text(rows: list[dict]) -> Text:
    """The clips with how many of their frames are in the graph; those with few or none in red,
    with the reason (engine.graph.coverage)."""
    out = Text("\nclips: frames in the graph\n", style="bold")
    for r in rows:
        style = "red" if r["reason"] else ""
        out.append(f"  {printable(r['name'])}: {r['frames_in_graph']}/{r['frames']}\n", style=style)
    for r in rows:
        if r["reason"]:
            out.append(f"\n{printable(r['name'])}: {printable(r['reason'])}\n", style="red")
    return out
