"""avatar tui [ARCHIVE] [--graphics auto|sixel|kitty|halfblock] [--no-daemon]"""

from __future__ import annotations

import os
import sys

from avatar.options import value
from engine import validate


def add_parser(sub) -> None:
    p = sub.add_parser("tui", help="the terminal UI: archive, databases, synthesis, playback (the default command)")
    p.add_argument("archive", nargs="?", default="archive", help="the archive folder (default ./archive)")
    p.add_argument(
        "--graphics",
        choices=("auto", "sixel", "kitty", "halfblock"),
        default=None,
        help="how to draw the avatar: terminal graphics, or coloured half-blocks (works everywhere, "
        "also under tmux and SSH); auto (the default) asks the terminal; a mode named here is remembered "
        "for this terminal and used instead of auto next time, --graphics auto forgets it",
    )
    p.add_argument(
        "--fps",
        type=value(validate.DISPLAY_FPS),
        default=30.0,
        help="at most this many pictures a second (default 30; lower it on a slow SSH link: "
        "a half-block frame is ~25 KB)",
    )
    p.add_argument("--no-daemon", action="store_true", help="do not start the archive daemon")
    p.add_argument(
        "--screen",
        choices=("auto", "archive", "databases", "player", "synthesis", "steering"),
        default="auto",
        help="the first screen; auto: synthesis when the archive has walk or run clips (the default "
        "database is built from them at first start), else the archive",
    )
    p.add_argument(
        "--renderer",
        choices=("auto", "sketch"),
        default="auto",
        help="auto: the OpenGL renderer when it works, else a stick figure; sketch: always the stick figure",
    )
    p.set_defaults(run=run)


def run(args) -> int:
    from pathlib import Path

    from avatar.commands.archive import require_archive

    if os.path.lexists(args.archive) or not (sys.stdin.isatty() and sys.stdout.isatty()):
        require_archive(args.archive)  # a missing folder on a terminal: the TUI asks whether to create it
    os.environ.setdefault("COLORTERM", "truecolor")  # before Textual starts: else 256 colours
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    root = Path(args.archive)
    from engine.render.terminal import detect_graphics
    from tui.preferences import graphics_choice

    choice, note = graphics_choice(args.graphics)
    if note:
        print(f"avatar: {note}", file=sys.stderr)
    detected = detect_graphics(choice)  # asks the terminal (before textual-image and Textual read stdin)
    graphics = detected.mode
    if graphics != "halfblock":
        import textual_image.renderable  # noqa: F401  its cell size query: before App.run()

        if graphics == "sixel":
            from tui.widgets.terminal_picture import use_registers

            use_registers(detected.sixel_colors)
    from tui.app import AvatarApp
    from tui.widgets.viewport import resolve_graphics

    screen = args.screen
    if screen == "auto":
        has_clips = any(any((root / c).glob("*.bvh")) for c in ("walk", "run"))
        screen = "synthesis" if has_clips or (root / ".avatar" / "default.avdb").is_file() else "archive"
    app = AvatarApp(
        root,
        graphics=resolve_graphics(graphics),
        start_daemon=not args.no_daemon,
        renderer=args.renderer,
        start_screen=screen,
        fps=args.fps,
    )
    # A dropped SSH connection (SIGHUP) or a kill (SIGTERM) exits like `q` does, so the
    # daemon this TUI started is stopped. When the terminal vanishes mid-exit, Textual's
    # input and writer threads can be left running (spinning on the dead pty) and would keep
    # the process alive: so after the app returns, or 5 s after a signal, the process ends
    # with os._exit once the daemon is stopped.
    import signal
    import threading

    from tui import archive_feed

    def finish(code: int) -> None:
        archive_feed.stop_daemon(app.daemon_process)
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except Exception:
            pass
        os._exit(code)

    def on_signal(signum, _frame) -> None:
        app.exit(return_code=128 + signum)
        timer = threading.Timer(5.0, finish, args=(128 + signum,))
        timer.daemon = True
        timer.start()

    for sig in (signal.SIGHUP, signal.SIGTERM):
        signal.signal(sig, on_signal)
    try:
        app.run()
    finally:
        finish(app.return_code or 0)
    return 0
