"""Run `avatar synth` in a subprocess. Standard library only (no bpy), so it is testable anywhere.

The add-on never imports the engine: Blender's Python has no numpy/scipy, and the
`avatar` command of the user's own environment is the one that knows the database.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
from dataclasses import dataclass

STDERR_LINES = 6  # how much of the command's complaint reaches Blender's status bar


class SynthError(RuntimeError):
    """Synthesis could not run or failed; the message is for a person."""


@dataclass(frozen=True)
class SynthOptions:
    database: str
    frames: int
    seed: int
    output: str
    start: int | None = None  # database frame to start from; None: chosen by the seed
    min_dwell: int | None = None  # frames to follow a clip after a jump; None: synth's default
    extra: str = ""  # further `avatar synth` options, shell words
    onto: str = ""  # a rig (BVH) to write the motion on; empty: the maximal skeleton
    cleanup: bool = True  # footskate cleanup (planted feet pinned); False adds --no-cleanup


def find_avatar_command(configured: str = "", fallback: str = "") -> list[str]:
    """The argv prefix that runs `avatar`.

    configured: the add-on preference: a path to the executable, or a command line
    (e.g. "/opt/venv/bin/python -m avatar"); empty: look for `avatar` on PATH, then
    `fallback` (the command recorded when the add-on zip was built).
    """
    configured = configured.strip()
    if configured:
        path = os.path.expanduser(configured)
        if os.path.isfile(path):
            if not os.access(path, os.X_OK):
                raise SynthError(f"avatar command {path!r} is not executable")
            return [path]
        try:
            words = shlex.split(configured)
        except ValueError as exc:
            raise SynthError(f"cannot read the avatar command {configured!r}: {exc}") from None
        exe = shutil.which(os.path.expanduser(words[0])) if words else None
        if exe is None:
            raise SynthError(f"avatar command {configured!r} not found; fix it in the add-on's preferences")
        return [exe, *words[1:]]
    exe = shutil.which("avatar")
    if exe:
        return [exe]
    if fallback and os.path.isfile(fallback) and os.access(fallback, os.X_OK):
        return [fallback]
    raise SynthError("`avatar` is not on PATH; set its path in the add-on's preferences (Edit > Preferences > Add-ons)")


def synth_command(avatar: list[str], opts: SynthOptions) -> list[str]:
    """`avatar synth DB --frames N --seed S [--start F] [--min-dwell D] [--onto RIG.bvh] [--no-cleanup]
    -o OUT.bvh [extra...]`."""
    if opts.frames < 1:
        raise SynthError(f"frames must be at least 1, not {opts.frames}")
    more = []
    if opts.start is not None:
        more += ["--start", str(opts.start)]
    if opts.min_dwell is not None:
        more += ["--min-dwell", str(opts.min_dwell)]
    if opts.onto:
        more += ["--onto", opts.onto]
    if not opts.cleanup:
        more += ["--no-cleanup"]
    try:
        extra = shlex.split(opts.extra)
    except ValueError as exc:
        raise SynthError(f"cannot read the extra synthesis options {opts.extra!r}: {exc}") from None
    return [
        *avatar,
        "synth",
        opts.database,
        "--frames",
        str(opts.frames),
        "--seed",
        str(opts.seed),
        *more,
        "-o",
        opts.output,
        *extra,
    ]


def run_synth(avatar: list[str], opts: SynthOptions, timeout: float | None = None) -> str:
    """Synthesize into opts.output; return what the command said (its last line).
    Raises SynthError with the command's own words."""
    if not os.path.isfile(opts.database):
        raise SynthError(f"no motion database at {opts.database!r}")
    cmd = synth_command(avatar, opts)
    os.makedirs(os.path.dirname(os.path.abspath(opts.output)), exist_ok=True)
    try:
        os.remove(opts.output)  # never import a stale result
    except FileNotFoundError:
        pass
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise SynthError(f"`avatar synth` took longer than {timeout:g} s; try fewer frames") from None
    except OSError as exc:
        raise SynthError(f"cannot run {cmd[0]!r}: {exc.strerror or exc}") from None
    if proc.returncode != 0:
        said = [ln for ln in (proc.stderr or proc.stdout or "").strip().splitlines() if ln.strip()]
        tail = " | ".join(said[-STDERR_LINES:]) or "no message"
        raise SynthError(f"`avatar synth` failed (exit {proc.returncode}): {tail}")
    if not os.path.isfile(opts.output) or os.path.getsize(opts.output) == 0:
        raise SynthError(f"`avatar synth` exited 0 but wrote no BVH at {opts.output!r}")
    said = [ln.strip() for ln in (proc.stdout or "").splitlines() if ln.strip()]
    return said[-1] if said else ""
