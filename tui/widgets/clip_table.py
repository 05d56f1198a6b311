"""The archive's clips, grouped by category: a virtual table that draws only the rows on
screen, so thousands of clips cost what the visible ones cost. New rows from the archive
are merged in (rows that did not change keep their drawn lines), and a filter narrows the
list by name, category and status. Cells are built from data as plain Segments, so a file
called "[red]x" shows as exactly that (names are data, never markup)."""

from __future__ import annotations

from rich.segment import Segment
from rich.style import Style
from textual import events
from textual.binding import Binding
from textual.geometry import Size
from textual.message import Message
from textual.scroll_view import ScrollView
from textual.strip import Strip

from engine.text import printable

STATUS_STYLE = {
    "ok": "green",
    "error": "bold red",
    "failed": "bold red",
    "pending": "yellow",
    "duplicate": "magenta",
    "unindexed": "cyan",
}
# column, the longest it gets (longer values end in …), right-aligned
COLUMNS = (
    ("category", 16, False),
    ("clip", 40, False),
    ("status", 9, False),
    ("frames", 7, True),
    ("fps", 4, True),
    ("sec", 6, True),
)
CLIP_MIN = 12  # the clip column gives way down to this when the panel is narrow,
DROPPED_FIRST = (4, 3)  # then fps, then frames, make room (seconds stay)
GAP = 2
_STATUS_RICH = {k: Style.parse(v) for k, v in STATUS_STYLE.items()}


def cells(row) -> tuple[str, str, str, str, str, str]:
    """A row's cell texts (the category cell is blanked for all but a category's first row)."""
    return (
        printable(row.category),
        printable(row.name),
        row.status,
        str(row.frames or ""),
        f"{row.fps:.0f}" if row.fps else "",
        f"{row.duration:.1f}" if row.duration else "",
    )


def haystack(row) -> str:
    return f"{row.name}\0{row.category}\0{row.status}".lower()


def matches(row, terms: list[str]) -> bool:
    """Every term is part of the clip's name, category or status (case-insensitive)."""
    hay = haystack(row)
    return all(t in hay for t in terms)


def _fit(text: str, width: int, right: bool) -> str:
    if len(text) > width:
        return text[: max(0, width - 1)] + "…"
    return text.rjust(width) if right else text.ljust(width)


class ClipTable(ScrollView, can_focus=True):
    DEFAULT_CSS = """
    ClipTable { height: 1fr; }
    ClipTable > .clip-table--header { text-style: bold; color: $text-accent; }
    ClipTable > .clip-table--cursor { background: $block-cursor-background; color: $block-cursor-foreground; }
    ClipTable:blur > .clip-table--cursor { background: $block-cursor-blurred-background; }
    ClipTable > .clip-table--category { text-style: bold; }
    """
    COMPONENT_CLASSES = {"clip-table--header", "clip-table--cursor", "clip-table--category"}
    BINDINGS = [
        Binding("up", "cursor(-1)", "Up", show=False),
        Binding("down", "cursor(1)", "Down", show=False),
        Binding("pageup", "page(-1)", "Page up", show=False),
        Binding("pagedown", "page(1)", "Page down", show=False),
        Binding("home", "to(0)", "First", show=False),
        Binding("end", "to(-1)", "Last", show=False),
        Binding("enter", "select", "Preview"),
    ]

    class RowHighlighted(Message):
        def __init__(self, row) -> None:
            super().__init__()
            self.row = row

    class RowSelected(Message):
        def __init__(self, row) -> None:
            super().__init__()
            self.row = row

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.rows: list = []  # every row, in order (category, path)
        self.shown: list = []  # the rows that pass the filter
        self.terms: list[str] = []
        self.cursor_row = 0
        self.widths = [len(name) for name, _, _ in COLUMNS]
        self._wanted = list(self.widths)  # the widths the content asks for (fitted to the panel: widths)
        self._lines: dict[tuple, Strip] = {}  # drawn rows: (row, category shown, cursor, width) -> Strip
        self.rows_drawn = 0  # rows drawn since start (a table that redraws everything shows here)
        self._hay: dict = {}  # row -> its lowercased name, category and status, for the filter

    # ---- data in -------------------------------------------------------------------
    def show_rows(self, rows: list) -> None:
        """The archive's rows now. The cursor stays on the same clip; rows that did not
        change keep their drawn lines; only the rows on screen are drawn."""
        current = self.selected_row()
        self.rows = list(rows)
        # the columns fit the longest category and name (up to their limits); the others have fixed widths
        widths = [len(name) for name, _, _ in COLUMNS]
        if self.rows:
            widths[0] = max(widths[0], max(len(r.category) for r in self.rows))
            widths[1] = max(widths[1], max(len(r.name) for r in self.rows))
        widths[2:] = [limit for _, limit, _ in COLUMNS[2:]]
        self._wanted = [min(w, limit) for w, (_, limit, _) in zip(widths, COLUMNS, strict=True)]
        self._fit_widths()
        if len(self._lines) > 4 * max(1, len(self.rows)) + 1000:
            self._lines.clear()
        if len(self._hay) > 2 * len(self.rows) + 1000:
            self._hay.clear()
        self._apply_filter(current)

    def set_filter(self, text: str) -> None:
        """Narrow the list to clips whose name, category or status hold every word of `text`."""
        terms = text.lower().split()
        if terms != self.terms:
            self.terms = terms
            self._apply_filter(self.selected_row())

    def _apply_filter(self, keep=None) -> None:
        if self.terms:
            terms, hay = self.terms, self._hay
            self.shown = []
            for r in self.rows:
                h = hay.get(r)
                if h is None:
                    h = hay[r] = haystack(r)
                if all(t in h for t in terms):
                    self.shown.append(r)
        else:
            self.shown = self.rows
        index = 0
        if keep is not None:
            for i, r in enumerate(self.shown):
                if r.path == keep.path:
                    index = i
                    break
        self.cursor_row = max(0, min(index, len(self.shown) - 1))
        self.virtual_size = Size(self._line_width(), len(self.shown) + 1)
        self._scroll_cursor_into_view()
        self.refresh()
        self.post_message(self.RowHighlighted(self.selected_row()))

    # ---- the cursor ------------------------------------------------------------------
    def selected_row(self):
        if 0 <= self.cursor_row < len(self.shown):
            return self.shown[self.cursor_row]
        return None

    def move_cursor(self, row: int) -> None:
        self._move_to(row)

    def select_path(self, path: str) -> bool:
        for i, r in enumerate(self.shown):
            if r.path == path:
                self._move_to(i)
                return True
        return False

    def _move_to(self, index: int) -> None:
        if not self.shown:
            return
        index = max(0, min(len(self.shown) - 1, index))
        if index != self.cursor_row:
            self.cursor_row = index
            self.refresh()
            self.post_message(self.RowHighlighted(self.selected_row()))
        self._scroll_cursor_into_view()

    def _scroll_cursor_into_view(self) -> None:
        rows_visible = max(1, self.size.height - 1)
        top = int(self.scroll_offset.y)
        if self.cursor_row < top:
            self.scroll_to(y=self.cursor_row, animate=False)
        elif self.cursor_row >= top + rows_visible:
            self.scroll_to(y=self.cursor_row - rows_visible + 1, animate=False)

    def action_cursor(self, step: int) -> None:
        self._move_to(self.cursor_row + step)

    def action_page(self, direction: int) -> None:
        self._move_to(self.cursor_row + direction * max(1, self.size.height - 2))

    def action_to(self, where: int) -> None:
        self._move_to(len(self.shown) - 1 if where < 0 else where)

    def action_select(self) -> None:
        row = self.selected_row()
        if row is not None:
            self.post_message(self.RowSelected(row))

    def on_click(self, event: events.Click) -> None:
        if event.y < 1:
            return
        index = int(self.scroll_offset.y) + event.y - 1
        if 0 <= index < len(self.shown):
            self._move_to(index)
            if event.chain >= 2:
                self.action_select()

    def on_resize(self) -> None:
        if self._fit_widths():
            self.virtual_size = Size(self._line_width(), len(self.shown) + 1)
            self.refresh()
        self._scroll_cursor_into_view()

    def _fit_widths(self) -> bool:
        """The columns as wide as their content wants, the clip column narrowed (its names end
        in …) so the whole row fits the panel: every column shows. True when they changed."""
        widths = list(self._wanted)
        room = self.size.width - self.scrollbar_size_vertical
        if room > 0:
            for drop in (None, *DROPPED_FIRST):
                if drop is not None:
                    widths[drop] = 0
                widths[1] = self._wanted[1]
                shown = [w for w in widths if w]
                excess = sum(shown) + GAP * (len(shown) - 1) + 1 - room
                widths[1] = max(CLIP_MIN, self._wanted[1] - max(0, excess))
                if excess <= self._wanted[1] - CLIP_MIN:
                    break
        if widths == self.widths:
            return False
        self.widths = widths
        self._lines.clear()
        return True

    # ---- drawing: only the rows on screen --------------------------------------------
    def _line_width(self) -> int:
        shown = [w for w in self.widths if w]  # a width of 0: a column dropped to make room
        return sum(shown) + GAP * (len(shown) - 1) + 1

    def _text(self, values) -> str:
        return " " + (" " * GAP).join(
            _fit(v, w, right) for v, w, (_, _, right) in zip(values, self.widths, COLUMNS, strict=True) if w
        )

    def render_line(self, y: int) -> Strip:
        width = self.size.width
        scroll_x = int(self.scroll_offset.x)
        if y == 0:
            style = self.get_component_rich_style("clip-table--header")
            line = Strip([Segment(self._text([name for name, _, _ in COLUMNS]), style)])
            return line.crop_extend(scroll_x, scroll_x + width, self.rich_style)
        index = int(self.scroll_offset.y) + y - 1
        if not 0 <= index < len(self.shown):
            return Strip.blank(width, self.rich_style)
        row = self.shown[index]
        first = index == 0 or self.shown[index - 1].category != row.category
        cursor = index == self.cursor_row
        key = (row, first, cursor, self.has_focus and cursor, width, scroll_x)
        line = self._lines.get(key)
        if line is None:
            line = self._draw(row, first, cursor).crop_extend(scroll_x, scroll_x + width, self.rich_style)
            self._lines[key] = line
            self.rows_drawn += 1
        return line

    def _draw(self, row, first: bool, cursor: bool) -> Strip:
        values = list(cells(row))
        if not first:
            values[0] = ""
        base = self.get_component_rich_style("clip-table--cursor") if cursor else self.rich_style
        segments = [Segment(" ", base)]
        for v, w, (name, _, right) in zip(values, self.widths, COLUMNS, strict=True):
            if not w:
                continue
            if len(segments) > 1:
                segments.append(Segment(" " * GAP, base))
            style = base
            if not cursor:
                if name == "category":
                    style = self.get_component_rich_style("clip-table--category")
                elif name == "status":
                    style = base + _STATUS_RICH[v] if v in _STATUS_RICH else base
            segments.append(Segment(_fit(v, w, right), style))
        return Strip(segments)

    def on_focus(self) -> None:
        self.refresh()

    def on_blur(self) -> None:
        self.refresh()
