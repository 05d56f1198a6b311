"""Small modal dialogs: ask for a path or a value. Esc closes them (returns None)."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Label, Static


class AskDialog(ModalScreen[str | None]):
    DEFAULT_CSS = """
    AskDialog { align: center middle; }
    AskDialog > Vertical { width: 70; height: auto; border: thick $accent; background: $surface; padding: 1 2; }
    AskDialog #error { color: $error; height: auto; }
    """
    BINDINGS = [Binding("escape", "dismiss_none", "Cancel")]

    def __init__(self, title: str, value: str = "", hint: str = "", validate=None) -> None:
        super().__init__()
        self.title_text, self.value, self.hint, self.validate_value = title, value, hint, validate

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(self.title_text, markup=False)
            yield Input(self.value, id="answer")
            yield Static(self.hint or "Enter to confirm, Esc to cancel", markup=False, classes="hint")
            yield Static("", id="error", markup=False)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        value = event.value.strip()
        if self.validate_value is not None:
            problem = self.validate_value(value)
            if problem:
                self.query_one("#error", Static).update(problem)
                return
        self.dismiss(value)

    def action_dismiss_none(self) -> None:
        self.dismiss(None)
