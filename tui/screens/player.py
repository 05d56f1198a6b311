"""Player screen: the viewport fed by the render thread, transport and camera keys,
the frame number, the current clip and each transition as it happens. With a database, F2-F9
ask for its labels from the frame on screen, as on the Synthesis screen (tui.graph.request_from)."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Header, RichLog, Static

from engine.text import printable

from .. import graph
from ..messages import DatabaseReady, FrameShown, PlayItem, Segment
from ..widgets import action_keys
from ..widgets.action_keys import action_keys_text
from ..widgets.footer import KeysFooter
from ..widgets.player_view import PlayerView


class PlayerScreen(Screen):
    BINDINGS = [Binding("h", "hierarchy", "Skeleton"), *action_keys.BINDINGS]

    def __init__(self, view_args: dict, **kwargs) -> None:
        super().__init__(**kwargs)
        self.view_args = view_args
        self.item: PlayItem | None = None
        self._segment: Segment | None = None
        self._shown: tuple | None = None  # what the side panel shows now
        self.transitions_seen = 0

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            yield PlayerView(id="player-view", **self.view_args)
            with Vertical(id="player-side"):
                yield Static(
                    "Nothing to play yet: pick a clip on the Archive screen (a) and press Enter.",
                    id="now",
                    markup=False,
                )
                yield Static("", id="now-error", markup=False)
                yield Static("", id="player-actions", markup=False)
                yield RichLog(id="transitions", markup=False, max_lines=200)
        yield KeysFooter()

    def on_mount(self) -> None:
        self.sub_title = "Player"
        if self.item is not None:
            self._start(self.item)
        self.query_one(PlayerView).focus()
        self._show_actions()

    @property
    def view(self) -> PlayerView:
        return self.query_one(PlayerView)

    def play(self, item: PlayItem) -> None:
        """Attributes down: what to play."""
        self.item = item
        self._segment = None
        if self.is_mounted:
            self._start(item)

    def _start(self, item: PlayItem) -> None:
        self.view.set_item(item)
        log = self.query_one("#transitions", RichLog)
        log.clear()
        log.write(Text(f"playing {printable(item.title)}", style="bold"))
        self._show_now(0)

    def on_frame_shown(self, message: FrameShown) -> None:
        message.stop()
        self._show_now(message.frame)

    def _show_now(self, frame: int) -> None:
        """The side panel: what plays, and each transition as it happens. Redrawn only when
        that changes (the frame number is on the status line under the picture)."""
        item = self.item
        if item is None:
            return
        seg = item.segment_at(frame)
        if seg is not None and self._segment is not None and seg != self._segment:
            self.transitions_seen += 1
            self.query_one("#transitions", RichLog).write(
                Text(f"{frame:6d}  → {printable(seg.clip)}:{seg.source_frame}")
            )
        self._segment = seg
        rt = self.view.render_thread
        key = (id(item), seg, rt.renderer_name, rt.error)
        if key == self._shown:
            return
        self._shown = key
        m = item.motion
        t = Text(no_wrap=True, overflow="ellipsis")
        t.append(printable(item.title) + "\n", style="bold")
        t.append(f"{m.num_frames} frames, {m.fps:.0f} fps, {m.num_joints} joints\n")
        if seg is not None:
            t.append("clip ")
            t.append(printable(seg.clip), style="bold cyan")
            t.append(f"\nfrom its frame {seg.source_frame}\n")
        t.append(f"\ndrawn by {rt.renderer_name}", style="dim")
        self.query_one("#now", Static).update(t)
        if rt.error:
            self.query_one("#now-error", Static).update(Text(printable(rt.error), style="yellow"))

    # ---- action requests (the database's labels, F2-F9) --------------------------------
    def action_labels(self) -> tuple[str, ...]:
        db = self.app.session.database  # type: ignore[attr-defined]  # Screen.app is App[Any]
        return graph.label_names(db)[:8] if db is not None else ()

    def _show_actions(self) -> None:
        """The row of action keys; absent without a database."""
        row = self.query_one("#player-actions", Static)
        names = self.action_labels()
        row.display = bool(names)
        row.update(action_keys_text(names))

    def on_database_ready(self, message: DatabaseReady) -> None:
        self._show_actions()

    def action_request(self, index: int) -> None:
        """Ask for the index-th label from the frame on screen: the walk planned to it plays here."""
        from engine.control.actions import Unreachable

        names = self.action_labels()
        db = self.app.session.database  # type: ignore[attr-defined]  # Screen.app is App[Any]
        playback = self.view.playback
        if db is None or self.item is None or playback is None or index >= len(names):
            return
        log = self.query_one("#transitions", RichLog)
        try:
            started = graph.request_from(db, 1, self.item, int(playback.frame), names[index])
        except Unreachable as exc:
            log.write(Text(f"{printable(names[index])}: {printable(str(exc))}", style="yellow"))
            return
        if started is None:
            log.write(Text(f"{printable(names[index])}: the frame on screen is not in the database", style="yellow"))
            return
        live, plan = started
        self.play(live.item())
        if self.view.playback is not None:
            self.view.playback.loop = False
        self.query_one("#transitions", RichLog).write(
            Text(f"asked for {printable(plan.label)}: in {plan.seconds:.1f} s", style="bold")
        )

    def action_hierarchy(self) -> None:
        """The skeleton of what plays (the clip's own file when it came from the archive)."""
        if self.item is not None:
            self.app.show_item_hierarchy(self.item)  # type: ignore[attr-defined]  # Screen.app is App[Any]
