"""Small modal dialogs: ask for a path or a value. Esc closes them (returns None)."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label, Static


class AskDialog(ModalScreen[str | None]):
    DEFAULT_CSS = """
    AskDialog { align: center middle; }
    AskDialog > Vertical { width: 70; max-width: 100%; height: auto; border: thick $accent; background: $surface;
                           padding: 1 2; }
    AskDialog #question { width: 100%; }
    AskDialog #error { color: $error; height: auto; }
    """
    BINDINGS = [Binding("escape", "dismiss_none", "Cancel")]

    def __init__(self, title: str, value: str = "", hint: str = "", validate=None, as_you_type: bool = False) -> None:
        super().__init__()
        self.title_text, self.value, self.hint, self.validate_value = title, value, hint, validate
        self.as_you_type = as_you_type  # validate on each change, not only on Enter

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(self.title_text, markup=False, id="question")  # wrapped: the whole question shows
            yield Input(self.value, id="answer")
            yield Static(self.hint or "Enter to confirm, Esc to cancel", markup=False, classes="hint")
            yield Static("", id="error", markup=False)

    def on_input_changed(self, event: Input.Changed) -> None:
        if self.as_you_type and self.validate_value is not None:
            self.query_one("#error", Static).update(self.validate_value(event.value.strip()))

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


class ConfirmDialog(ModalScreen[bool]):
    """A yes/no question: `y` or Enter answers yes, `n` or Esc no."""

    DEFAULT_CSS = """
    ConfirmDialog { align: center middle; }
    ConfirmDialog > Vertical { width: 70; max-width: 100%; height: auto; border: thick $accent;
                               background: $surface; padding: 1 2; }
    ConfirmDialog Horizontal { height: auto; margin: 1 0 0 0; }
    ConfirmDialog Button { margin: 0 2 0 0; }
    """
    BINDINGS = [
        Binding("y,enter", "answer(True)", "Yes"),
        Binding("n,escape", "answer(False)", "No"),
    ]

    def __init__(self, question: str, yes: str = "Yes", no: str = "No") -> None:
        super().__init__()
        self.question, self.yes, self.no = question, yes, no

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Static(self.question, markup=False)
            with Horizontal():
                yield Button(f"{self.yes} (y)", id="yes", variant="primary", compact=True)
                yield Button(f"{self.no} (n)", id="no", compact=True)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(event.button.id == "yes")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)
