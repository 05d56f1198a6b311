"""The avatar App: thin. It owns the services (archive feed, daemon it started, render
thread, the current database, clock), the screen registry and the global bindings.
Screens get what they show as attributes and report back by message."""

from __future__ import annotations

import importlib
import subprocess
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from textual import work
from textual.app import App, SystemCommand
from textual.binding import Binding
from textual.screen import Screen

from engine.text import printable

from . import archive_feed
from .clock import Clock, real_clock
from .messages import ClipAction, PlayItem
from .render_thread import RenderThread

if TYPE_CHECKING:
    from engine.retarget.maximal import MappingReport

    from .session import DatabaseSession

# The screen registry: name -> "module:Class" (imported when first shown). A
# registered module that fails to import makes its key say so instead of failing.
SCREENS_BY_NAME: dict[str, str] = {
    "archive": "tui.screens.archive:ArchiveScreen",
    "databases": "tui.screens.databases:DatabasesScreen",
    "player": "tui.screens.player:PlayerScreen",
    "synthesis": "tui.screens.synthesis:SynthesisScreen",
    "steering": "tui.screens.steering:SteeringScreen",
}

POLL_SECONDS = 0.5
PREPARE_SECONDS = 1.0  # after start, the Archive screen is made in the background


class AvatarApp(App):
    TITLE = "avatar"
    CSS_PATH = "app.tcss"
    HORIZONTAL_BREAKPOINTS = [(0, "-narrow"), (100, "-wide")]  # screen classes by terminal width
    BINDINGS = [
        Binding("a", "show('archive')", "Archive"),
        Binding("d", "show('databases')", "Databases"),
        Binding("p", "show('player')", "Player"),
        Binding("s", "show('synthesis')", "Synthesis"),
        Binding("g", "show('steering')", "Steering", show=False),
        Binding("question_mark,f1", "help", "Help"),
        Binding("q", "quit", "Quit"),
    ]

    def __init__(
        self,
        archive_root: str | Path = "archive",
        graphics: str = "halfblock",
        clock: Clock = real_clock,
        start_daemon: bool = True,
        renderer: str = "auto",
        default_database: bool = True,
        start_screen: str = "archive",
        fps: float = 30.0,
    ) -> None:
        super().__init__()
        self.archive_root = Path(archive_root).resolve()
        self.graphics = graphics
        self.clock = clock
        self.want_daemon = start_daemon
        self.want_default_database = default_database
        self.start_screen = start_screen
        self.fps = fps
        self.feed = archive_feed.ArchiveFeed(self.archive_root)
        self.entries: list = []
        self._polling = False
        self.render_thread = RenderThread(prefer=renderer)
        self.daemon_process: subprocess.Popen | None = None
        # created on mount (it needs the running app); nothing reads it before
        self.session: DatabaseSession = None  # type: ignore[assignment]
        self.last_conversion: tuple[str, MappingReport] | None = None  # (path written, report)
        self.preview_row: Any = None  # the archive clip last previewed (the player's `h` shows its file's skeleton)
        self.sub_title = printable(str(self.archive_root))

    # ---- lifecycle ---------------------------------------------------------------
    def on_mount(self) -> None:
        self.render_thread.start()
        from .session import DatabaseSession

        self.session = DatabaseSession(self)
        self.action_show(self.start_screen)
        if self.archive_root.is_dir():
            self.start_archive()
        else:  # never made silently: ask
            from .screens.dialogs import ConfirmDialog

            question = f"There is no archive folder {printable(str(self.archive_root))}. Create it?"
            self.push_screen(ConfirmDialog(question, yes="Create it", no="Quit"), self._create_archive)

    def _create_archive(self, create: bool | None) -> None:
        if not create:
            self.exit(return_code=1, message=f"avatar: no archive folder {self.archive_root}; nothing was created")
            return
        try:
            self.archive_root.mkdir(parents=True)
        except OSError as exc:
            self.exit(return_code=1, message=f"avatar: cannot create {self.archive_root}: {exc.strerror}")
            return
        self.notify(printable(f"Created the archive folder {self.archive_root}: drop BVH files into it."))
        self.start_archive()

    def start_archive(self) -> None:
        """The archive's services: its daemon, the polls of its index, the default database."""
        if self.want_daemon:
            self.daemon_process = archive_feed.start_daemon(self.archive_root)
        self.poll_archive()
        self.set_interval(POLL_SECONDS, self.poll_archive)
        if self.want_default_database:
            self.session.open_default()
        self.set_timer(PREPARE_SECONDS, self._prepare_archive_screen)

    def _prepare_archive_screen(self) -> None:
        """Make the Archive screen in the background, once the first screen is up: making its
        widgets and applying their CSS takes a few hundred ms, after which `a` opens it at once."""
        screen = self.get_named_screen("archive")
        if screen is not None and not screen.is_running:
            screen.show_rows(self.entries, self.feed.source)  # type: ignore[attr-defined]  # the ArchiveScreen
            self._get_screen("archive")  # registers it: composed and mounted, not shown

    def on_unmount(self) -> None:
        self.render_thread.stop()
        archive_feed.stop_daemon(self.daemon_process)  # only one this app started

    # ---- screens -----------------------------------------------------------------
    def view_args(self) -> dict:
        return {"render": self.render_thread, "clock": self.clock, "graphics": self.graphics, "fps": self.fps}

    def make_screen(self, name: str) -> Screen | None:
        module, _, cls = SCREENS_BY_NAME[name].partition(":")
        try:
            factory = getattr(importlib.import_module(module), cls)
        except ModuleNotFoundError as exc:
            if exc.name == module:
                return None
            raise
        if name == "archive":
            return factory(self.archive_root)
        return factory(self.view_args())

    def get_named_screen(self, name: str) -> Screen | None:
        if not self.is_screen_installed(name):
            screen = self.make_screen(name)
            if screen is None:
                return None
            self.install_screen(screen, name)
        return self.get_screen(name)

    def action_show(self, name: str) -> None:
        screen = self.get_named_screen(name)
        if screen is None:
            self.notify(f"The {name} screen is not built yet.", severity="warning")
            return
        if name == "archive":
            screen.show_rows(self.entries, self.feed.source)  # type: ignore[attr-defined]  # an ArchiveScreen
        from textual.screen import ModalScreen

        while isinstance(self.screen, ModalScreen):
            self.pop_screen()
        if self.screen is screen:
            return
        if len(self.screen_stack) <= 1:
            self.push_screen(screen)
        else:
            self.switch_screen(screen)

    def action_help(self) -> None:
        from .screens.help import HelpScreen

        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen())

    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        yield from super().get_system_commands(screen)
        yield SystemCommand("Archive", "Clips by category (a)", lambda: self.action_show("archive"))
        yield SystemCommand(
            "Databases", "Motion databases and their settings (d)", lambda: self.action_show("databases")
        )
        yield SystemCommand("Player", "The player (p)", lambda: self.action_show("player"))
        yield SystemCommand("Synthesis", "Random walks and choice mode (s)", lambda: self.action_show("synthesis"))
        yield SystemCommand("Steering", "Steer the avatar (g)", lambda: self.action_show("steering"))
        yield SystemCommand(
            "Convert a file",
            "Convert the selected archive clip to the maximal skeleton and write a BVH",
            self.command_convert,
        )
        yield SystemCommand(
            "Build the default database",
            "walk + run clips at 30 fps into .avatar/default.avdb",
            lambda: self.session.open_default(rebuild=True),
        )
        yield SystemCommand(
            "Database settings",
            "Edit the settings and rebuild (d, e)",
            lambda: self._on_screen("databases", "action_settings"),
        )
        yield SystemCommand(
            "Load a database", "Open a .avdb file (d, o)", lambda: self._on_screen("databases", "action_load")
        )
        yield SystemCommand(
            "Save the database",
            "Write the current database as .avdb (d, w)",
            lambda: self._on_screen("databases", "action_save"),
        )
        yield SystemCommand(
            "Save the synthesized motion",
            "Write the generated motion as BVH (s, w)",
            lambda: self._on_screen("synthesis", "action_save"),
        )
        yield SystemCommand("Help", "Keys of every screen (?)", self.action_help)

    def _on_screen(self, name: str, action: str) -> None:
        self.action_show(name)
        screen = self.get_named_screen(name)
        if screen is not None:
            self.call_after_refresh(getattr(screen, action))

    def command_convert(self) -> None:
        screen = self.get_named_screen("archive")
        self.action_show("archive")
        if screen is not None:
            screen.action_convert()  # type: ignore[attr-defined]  # an ArchiveScreen

    # ---- the archive ---------------------------------------------------------------
    def poll_archive(self) -> None:
        """Every POLL_SECONDS: read the index in a thread; skip a tick while one still runs."""
        if not self._polling:
            self._polling = True
            self._poll_worker()

    @work(thread=True, group="archive-poll")
    def _poll_worker(self) -> None:
        try:
            rows = self.feed.poll()
        finally:
            self._polling = False
        if rows is not None:
            self.call_from_thread(self._entries_arrived, rows)

    def _entries_arrived(self, rows: list) -> None:
        self.entries = rows
        if self.is_screen_installed("archive"):
            self.get_screen("archive").show_rows(rows, self.feed.source)  # type: ignore[attr-defined]

    def on_clip_action(self, message: ClipAction) -> None:
        row = message.row
        if message.action == "preview":
            self.notify(f"Loading {printable(row.name)}…", timeout=2)
            self.preview_row = row
            self.load_and_play(row)
        elif message.action == "hierarchy":
            self.show_hierarchy(row)
        elif message.action == "convert":
            self.convert_clip(row, message.target)
        elif message.action in ("base", "add"):
            self.session.clip_action(row, message.action)

    @work(thread=True, exclusive=True, group="load-clip")
    def load_and_play(self, row) -> None:
        try:
            motion = archive_feed.load_clip_motion(row)
        except Exception as exc:
            self.call_from_thread(self.notify, printable(str(exc)), title="Cannot load", severity="error")
            return
        self.call_from_thread(self.play, PlayItem(motion, row.path))

    @work(thread=True, exclusive=True, group="hierarchy")
    def show_hierarchy(self, row) -> None:
        """The Skeleton screen for an archive clip: its original file, read and mapped."""
        from .screens.skeleton import load_hierarchy

        try:
            h = load_hierarchy(row.file, row.path)
        except Exception as exc:
            self.call_from_thread(self.notify, printable(str(exc)), title="Cannot read", severity="error")
            return
        self.call_from_thread(self._push_hierarchy, h)

    def show_item_hierarchy(self, item: PlayItem) -> None:
        """From the player: the clip's own file when it came from the archive, else the motion."""
        row = getattr(self, "preview_row", None)
        if row is not None and row.path == item.title:
            self.show_hierarchy(row)
            return
        from .screens.skeleton import hierarchy_of

        self._push_hierarchy(hierarchy_of(item.motion, item.title))

    def _push_hierarchy(self, h) -> None:
        from .screens.skeleton import SkeletonScreen

        screen = SkeletonScreen(self.view_args())
        screen.show_hierarchy(h)
        self.push_screen(screen)

    def play(self, item: PlayItem) -> None:
        screen = self.get_named_screen("player")
        if screen is not None:
            screen.play(item)  # type: ignore[attr-defined]  # a PlayerScreen
        self.action_show("player")

    @work(thread=True, group="convert")
    def convert_clip(self, row, target: str) -> None:
        import engine

        try:
            from engine.retarget import maximal as retarget

            motion, report = retarget.convert(engine.load_motion(row.file))
            engine.save_bvh(motion, target)
        except Exception as exc:
            self.call_from_thread(
                self.notify, printable(f"{type(exc).__name__}: {exc}"), title="Convert failed", severity="error"
            )
            return
        text = f"{getattr(report, 'convention', '?')} skeleton, {len(getattr(report, 'mapping', {}))} joints mapped"
        self.last_conversion = (target, report)
        self.call_from_thread(self.notify, printable(f"wrote {target}: {text}"), title="Converted")
