"""The row of action keys shared by the Player, Synthesis and Steering screens: F2 asks for the
database's first label, F3 the next... (at most eight; tui.graph.label_names gives them)."""

from __future__ import annotations

from rich.text import Text
from textual.binding import Binding

from engine.text import printable

BINDINGS = [Binding(f"f{i}", f"request({i - 2})", f"Action {i - 1}", show=False) for i in range(2, 10)]


def action_keys_text(names: tuple[str, ...]) -> Text:
    """F2 the first label, F3 the next..., names escaped (they come from files)."""
    t = Text()
    for i, name in enumerate(names):
        if i:
            t.append(" · ", style="dim")
        t.append(f"F{i + 2}", style="bold reverse")
        t.append(f" {printable(name)}")
    return t
