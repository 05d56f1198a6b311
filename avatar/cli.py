"""`avatar` entry point. Each subcommand lives in avatar/commands/<name>.py and
exposes ``add_parser(subparsers)`` which registers itself with ``set_defaults(run=...)``.
Subcommand modules import their heavy dependencies inside ``run`` so that
`avatar --help` stays fast and the engine never pulls in the TUI.
"""

from __future__ import annotations

import argparse
import atexit
import gc
import importlib
import os
import sys

import engine
from avatar.options import Parser

COMMANDS = [
    "inspect",
    "convert",
    "daemon",
    "serve",
    "archive",
    "db",
    "synth",
    "render",
    "play",
    "tui",
    "blender_addon",
    "experiment",
]


def build_parser() -> Parser:
    parser = Parser(
        prog="avatar",
        description="Turn an archive of motion-capture files into new avatar motion. "
        "With no command, opens the TUI on ./archive.",
    )
    parser.add_argument("--version", action="version", version=f"avatar {engine.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"avatar.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"avatar.commands.{name}":
                continue  # not built yet
            raise
        mod.add_parser(sub)
    return parser


def _skip_the_last_collection() -> None:
    """At exit, gc.freeze(): the interpreter's final collections then skip everything alive,
    which, with pyrender, trimesh and scipy loaded, took 0.2 s of every command's exit."""
    global _frozen_at_exit
    if not _frozen_at_exit:
        atexit.register(gc.freeze)
        _frozen_at_exit = True


_frozen_at_exit = False


def main(argv: list[str] | None = None) -> int:
    _skip_the_last_collection()
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    commands: dict[str, argparse.ArgumentParser] = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr, assignment]
    if (
        not argv
        or (argv[0].startswith("--graphics") or argv[0] == "--no-daemon")
        or (argv[0] not in commands and not argv[0].startswith("-") and os.path.isdir(argv[0]))
    ):
        # `avatar` alone (or `avatar FOLDER`) opens the TUI
        if "tui" in commands:
            argv = ["tui", *argv]
        else:
            parser.print_help()
            return 0
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (already said, one line)
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    if not getattr(args, "run", None):
        parser.print_help()
        return 2
    return run_command(args)


REPORT = "avatar: this is a bug in avatar; please report it, with the command and the lines below:"


def run_command(args) -> int:
    """The error boundary: a command's typed errors, OS errors and bad values become one line
    on stderr (exit 1 for a failed run, 2 for bad usage); anything else is a bug, shown with
    its traceback under a request to report it."""
    from avatar.errors import UsageError, describe
    from engine.errors import AvatarError

    prog = "avatar " + " ".join(
        str(getattr(args, k)) for k in ("command", "db_command", "archive_command") if getattr(args, k, None)
    )
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # `avatar ... | head`: the reader went away; say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except UsageError as exc:
        print(f"{prog}: {describe(exc)}", file=sys.stderr)
        return 2
    except (AvatarError, OSError, MemoryError) as exc:
        print(f"{prog}: {describe(exc)}", file=sys.stderr)
        return 1
    except Exception:
        import traceback

        print(REPORT, file=sys.stderr)
        traceback.print_exc()
        return 1
