"""A scrub-able timeline: position, transition marks, click or drag to seek; and the spans
row over it: a script's segments, each label's name over its frames."""

from __future__ import annotations

from rich.text import Text
from textual import events
from textual.message import Message
from textual.widget import Widget


class Timeline(Widget, can_focus=False):
    DEFAULT_CSS = """
    Timeline { height: 1; width: 1fr; }
    """

    class Seek(Message):
        def __init__(self, frame: int) -> None:
            super().__init__()
            self.frame = frame

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.num_frames = 1
        self.frame = 0
        self.marks: tuple[int, ...] = ()

    def set_state(self, frame: int, num_frames: int, marks: tuple[int, ...] | None = None) -> None:
        """Repaints only when what it shows changes (the marker's column, the marks)."""
        width = max(1, self.size.width)
        before = (self._column(self.frame, width), self.num_frames, self.marks)
        self.frame, self.num_frames = frame, max(1, num_frames)
        if marks is not None:
            self.marks = marks
        if (self._column(self.frame, width), self.num_frames, self.marks) != before:
            self.refresh()

    def _column(self, frame: int, width: int) -> int:
        return min(width - 1, int(frame * width / self.num_frames))

    def render(self) -> Text:
        width = max(1, self.size.width)
        cells = ["─"] * width
        for m in self.marks:
            cells[self._column(m, width)] = "┼"
        at = self._column(self.frame, width)
        text = Text()
        text.append("".join(cells[:at]), style="bold #6fb3ff")
        text.append("●", style="bold #ffd36f")
        text.append("".join(cells[at + 1 :]), style="#5a6070")
        return text

    def _seek_to(self, x: int) -> None:
        width = max(1, self.size.width)
        self.post_message(self.Seek(int(max(0, min(width - 1, x)) * self.num_frames / width)))

    def on_click(self, event: events.Click) -> None:
        self._seek_to(event.x)

    def on_mouse_move(self, event: events.MouseMove) -> None:
        if event.button:
            self._seek_to(event.x)


class Spans(Widget, can_focus=False):
    """One line over the timeline: each span's name (escaped: names are data) where it starts, cut at the next."""

    DEFAULT_CSS = """
    Spans { height: 1; width: 1fr; color: $text-muted; }
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.spans: tuple[tuple[int, int, str], ...] = ()
        self.num_frames = 1

    def set_spans(self, spans: tuple[tuple[int, int, str], ...], num_frames: int) -> None:
        self.spans, self.num_frames = spans, max(1, num_frames)
        self.display = bool(spans)
        self.refresh()

    def render(self) -> Text:
        from engine.text import printable

        width = max(1, self.size.width)
        text = Text(no_wrap=True, overflow="crop")
        at = 0
        for a, b, name in self.spans:
            col = min(width, int(a * width / self.num_frames))
            end = min(width, max(col + 1, int(b * width / self.num_frames)))
            if col < at:
                continue
            text.append(" " * (col - at))
            cell = ("▏" + printable(name))[: end - col].ljust(end - col)
            text.append(cell, style="bold")
            at = end
        return text
