"""Archive screen: the clips by category, live from the archive's index (a file dropped
into the folder appears without a restart; a failed one shows its error)."""

from __future__ import annotations

from pathlib import Path

from rich.console import Group
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Header, Input, Static

from engine.text import printable

from ..messages import ClipAction
from ..widgets.clip_table import ClipTable
from ..widgets.footer import KeysFooter
from .dialogs import AskDialog


class ArchiveScreen(Screen):
    BINDINGS = [
        Binding("enter", "preview", "Preview"),
        Binding("v", "convert", "Convert"),
        Binding("b", "base", "New DB from clip", show=False),
        Binding("i", "add", "Add to DB", show=False),
        Binding("h", "hierarchy", "Skeleton"),
        Binding("slash", "filter", "Filter"),
        Binding("o", "online", "Online", show=False),
    ]

    def __init__(self, root: Path, **kwargs) -> None:
        super().__init__(**kwargs)
        self.root = root
        self.rows: list = []
        self.source = ""
        self.online = ""  # the URL of `avatar serve`, once started (o)

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            with Vertical(id="clip-main"):
                yield Input(placeholder="filter: name, category, status (/)", id="filter", compact=True)
                yield ClipTable(id="clips")
            with Vertical(id="clip-side"):
                yield Static(id="summary", markup=False)
                yield Static(id="detail", markup=False)
        yield KeysFooter()

    def on_mount(self) -> None:
        self.sub_title = "Archive"
        self._render_rows()
        self.query_one(ClipTable).focus()

    def show_rows(self, rows: list, source: str = "") -> None:
        """Attributes down: the app hands over the current entries (the same list again: nothing to do)."""
        if rows is self.rows and source == self.source:
            return
        self.rows, self.source = rows, source
        if self.is_mounted:
            self._render_rows()

    def _render_rows(self) -> None:
        self.query_one(ClipTable).show_rows(self.rows)
        self._show_summary()
        self._show_detail()

    def _show_summary(self) -> None:
        rows, source = self.rows, self.source
        counts: dict[str, int] = {}
        for r in rows:
            counts[r.status] = counts.get(r.status, 0) + 1
        try:
            shown = self.root.relative_to(Path.cwd()) if self.root != Path.cwd() else Path(".")
        except ValueError:
            shown = self.root
        text = Text(f"{printable(str(shown))}\n", style="bold", no_wrap=True, overflow="ellipsis")
        text.append(f"{len(rows)} clips  " + "  ".join(f"{k} {v}" for k, v in sorted(counts.items())))
        table = self.query_one(ClipTable)
        if table.terms:
            text.append(f"\n{len(table.shown)} shown by the filter")
        if source:
            text.append(f"\nfrom the {source}")
        if self.online:
            text.append(f"\nonline at {printable(self.online)}", style="bold")
        self.query_one("#summary", Static).update(text)

    def on_clip_table_row_selected(self, event: ClipTable.RowSelected) -> None:
        event.stop()
        self.action_preview()

    def on_clip_table_row_highlighted(self, event: ClipTable.RowHighlighted) -> None:
        event.stop()
        self._show_detail()

    # ---- the filter: narrows the list as you type ---------------------------------------
    def action_filter(self) -> None:
        self.query_one("#filter", Input).focus()

    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id == "filter":
            event.stop()
            self.query_one(ClipTable).set_filter(event.value)
            self._show_summary()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        if event.input.id == "filter":
            event.stop()
            self.query_one(ClipTable).focus()

    def on_key(self, event) -> None:
        if event.key == "escape" and self.focused is self.query_one("#filter", Input):
            event.stop()
            self.query_one("#filter", Input).value = ""
            self.query_one(ClipTable).focus()

    def _show_detail(self) -> None:
        row = self.query_one(ClipTable).selected_row()
        detail = self.query_one("#detail", Static)
        if row is None:
            detail.update(Text("No clips yet: drop BVH files into the archive folder.", style="italic"))
            return
        # names on lines of their own, cut with … when too long: never wrapped mid-word
        t = Text("\n", no_wrap=True, overflow="ellipsis")
        t.append(printable(row.name) + "\n", style="bold")
        t.append(f"in {printable(str(Path(row.path).parent))}\n")
        t.append(f"status {row.status}\n")
        if row.frames:
            t.append(f"{row.frames} frames at {row.fps:.0f} fps, {row.duration:.1f} s\n")
        if row.converted_path:
            t.append(f"converted {printable(row.converted_path)}\n")
        if row.error:
            detail.update(Group(t, Text(printable(row.error), style="bold red")))
        else:
            detail.update(t)

    def action_online(self) -> None:
        self.app.serve_web()  # type: ignore[attr-defined]  # the AvatarApp

    def show_online(self, url: str) -> None:
        self.online = url
        if self.is_mounted:
            self._show_summary()

    def selected(self):
        return self.query_one(ClipTable).selected_row()

    def action_preview(self) -> None:
        row = self.selected()
        if row is not None:
            self.post_message(ClipAction(row, "preview"))

    def action_hierarchy(self) -> None:
        row = self.selected()
        if row is not None:
            self.post_message(ClipAction(row, "hierarchy"))

    def action_base(self) -> None:
        row = self.selected()
        if row is not None:
            self.post_message(ClipAction(row, "base"))

    def action_add(self) -> None:
        row = self.selected()
        if row is not None:
            self.post_message(ClipAction(row, "add"))

    def action_convert(self) -> None:
        row = self.selected()
        if row is None:
            return
        default = str(Path.cwd() / f"{row.name}.maximal.bvh")

        def done(target: str | None) -> None:
            if target:
                self.post_message(ClipAction(row, "convert", target))

        self.app.push_screen(
            AskDialog(
                f"Convert {printable(row.path)} to the maximal skeleton; write to:",
                default,
                validate=lambda v: "" if v.endswith(".bvh") else "the output must end in .bvh",
            ),
            done,
        )
