"""Real terminals for the tests: an Xvfb display, xterm or kitty on it, screenshots by xwd.

Each `Display` starts its own Xvfb on a display number of its own (`_display_number`)
and stops it on exit; terminals started on it are stopped first. Screenshots are xwd's
ZPixmap dumps, read here with numpy (no ImageMagick needed).
"""

from __future__ import annotations

import itertools
import os
import select
import shutil
import signal
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

XVFB, XTERM, KITTY, XWD, TMUX = (shutil.which(n) for n in ("Xvfb", "xterm", "kitty", "xwd", "tmux"))
APT = "sudo apt-get install -y xvfb xterm x11-apps kitty  (or: scripts/setup.sh test)"
BACKGROUND = (255, 0, 255)  # the terminals' own background: a colour the scene never has


def need(*tools: str | None) -> None:
    if not all(tools):
        pytest.skip(f"needs Xvfb, xterm, kitty and xwd: {APT}")


def read_xwd(data: bytes) -> np.ndarray:
    """An xwd screenshot (ZPixmap, TrueColor, 24 or 32 bits a pixel) -> (H, W, 3) uint8."""
    h = struct.unpack(">25I", data[:100])
    header_size, fmt, width, height = h[0], h[2], h[4], h[5]
    byte_order, bpp, bpl = h[7], h[11], h[12]
    masks, ncolors = h[14:17], h[19]
    if fmt != 2 or bpp not in (24, 32):
        raise ValueError(f"xwd: pixmap format {fmt} with {bpp} bits a pixel is not read here")
    offset = header_size + 12 * ncolors
    raw = np.frombuffer(data, np.uint8, count=height * bpl, offset=offset).reshape(height, bpl)
    raw = raw[:, : width * bpp // 8].reshape(height, width, bpp // 8).astype(np.uint32)
    if byte_order == 1:  # MSB first
        raw = raw[..., ::-1]
    px = sum(raw[..., i] << (8 * i) for i in range(bpp // 8))
    return np.stack([((px & m) >> ((m & -m).bit_length() - 1)).astype(np.uint8) for m in masks], -1)


def wait_for(predicate, seconds: float, every: float = 0.1):
    """Poll until `predicate()` gives something other than None/False (returned) or `seconds`
    pass (then its last value)."""
    deadline = time.monotonic() + seconds
    while True:
        value = predicate()
        if (value is not None and value is not False) or time.monotonic() >= deadline:
            return value
        time.sleep(every)


_displays = itertools.count()


def _display_number() -> int:
    """A display number of this test process's own: each pytest-xdist worker takes its own
    range, and never reuses a number. (With Xvfb choosing, a worker could get the number
    another worker's server had just given up, and that server, exiting, then unlinked the
    new server's socket: "Failed to open display".)"""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    base = 200 + 200 * (int(worker[2:]) if worker[2:].isdigit() else 0)
    for _ in range(200):
        n = base + next(_displays) % 200
        if not os.path.exists(f"/tmp/.X{n}-lock"):
            return n
    raise RuntimeError(f"no free X display number from :{base}")


class Display:
    """`with Display() as d:` an Xvfb of its own; `d.run_xterm(...)`, `d.screenshot()`."""

    def __init__(self, size=(1024, 700), log: Path | None = None):
        self.size = size
        self.log = log  # the terminals' output goes here (else nowhere)
        self.procs: list[subprocess.Popen] = []
        self.xvfb: subprocess.Popen | None = None
        self.name = ""

    def __enter__(self) -> Display:
        need(XVFB, XWD)
        r, w = os.pipe()
        self.xvfb = subprocess.Popen(
            [
                XVFB,
                f":{_display_number()}",
                "-displayfd",  # written once the server accepts connections
                str(w),
                "-screen",
                "0",
                f"{self.size[0]}x{self.size[1]}x24",
                "-nolisten",
                "tcp",
            ],
            pass_fds=(w,),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # its own process group: `stop` ends it and nothing else
        )
        os.close(w)
        number = b""
        try:
            while not number.endswith(b"\n"):
                ready, _, _ = select.select([r], [], [], 30)
                chunk = os.read(r, 16) if ready else b""
                if not chunk:
                    raise RuntimeError("Xvfb did not start (no display number within 30 s)")
                number += chunk
        finally:
            os.close(r)
        self.name = f":{int(number)}"
        return self

    def __exit__(self, *exc) -> None:
        for p in reversed(self.procs):
            stop(p)
        if self.xvfb is not None:
            stop(self.xvfb)

    def env(self, **extra) -> dict:
        env = {k: v for k, v in os.environ.items() if k not in ("TMUX", "KITTY_WINDOW_ID", "TERM_PROGRAM", "STY")}
        env.update(DISPLAY=self.name, COLORTERM="truecolor", PYOPENGL_PLATFORM="egl", **extra)
        return env

    def start(self, argv: list[str], **env) -> subprocess.Popen:
        out = open(self.log, "ab") if self.log else subprocess.DEVNULL  # noqa: SIM115 - the child keeps it
        try:
            p = subprocess.Popen(argv, env=self.env(**env), stdout=out, stderr=out, start_new_session=True)
        finally:
            if self.log:
                out.close()
        self.procs.append(p)
        return p

    def _logged(self, command: list[str], stderr: bool) -> list[str]:
        """The command with its stderr into the log (its stdout is the terminal). Not for
        Textual apps: they draw on stderr."""
        if not (self.log and stderr):
            return command
        return ["sh", "-c", 'exec "$@" 2>>"$0"', str(self.log), *command]

    def xterm(
        self, command: list[str], vt340: bool = True, geometry: str = "110x36+0+0", log_stderr: bool = True, **env
    ) -> subprocess.Popen:
        """xterm running `command`: VT340 mode with 256 colour registers (sixel), or a plain xterm."""
        need(XTERM)
        bg = "#{:02x}{:02x}{:02x}".format(*BACKGROUND)
        args = [XTERM, "-geometry", geometry, "-bg", bg, "-fg", bg, "+sb", "-xrm", "XTerm*cursorColor: " + bg]
        if vt340:
            args += ["-ti", "vt340", "-xrm", "XTerm*numColorRegisters: 256"]
        return self.start([*args, "-e", *self._logged(command, log_stderr)], **env)

    def kitty(
        self, command: list[str], size=(900, 640), log_stderr: bool = True, remote: Path | None = None, **env
    ) -> subprocess.Popen:
        """kitty running `command` (software OpenGL under Xvfb); `remote`: a socket for
        `kitty @ send-text` (see `kitty_keys`)."""
        need(KITTY)
        bg = "#{:02x}{:02x}{:02x}".format(*BACKGROUND)
        args = [KITTY, "--config", "NONE", "-o", f"background={bg}", "-o", f"foreground={bg}"]
        args += ["-o", "remember_window_size=no", "-o", f"initial_window_width={size[0]}"]
        args += ["-o", f"initial_window_height={size[1]}", "-o", "cursor_blink_interval=0", "-o", f"cursor={bg}"]
        args += ["-o", "window_padding_width=0", "-o", "placement_strategy=top-left"]
        if remote is not None:
            args += ["-o", "allow_remote_control=yes", "--listen-on", f"unix:{remote}"]
        for attempt in range(3):
            p = self.start([*args, *self._logged(command, log_stderr)], LIBGL_ALWAYS_SOFTWARE="1", **env)
            # GLFW opens the display first thing; once in a while (1 run in ~3 of the suite) it
            # cannot, on a server that xwd reaches at the same moment: start it again then
            wait_for(lambda p=p: p.poll() is not None, 1.0, 0.05)
            if p.poll() is None or "Failed to open display" not in self.log_tail() or attempt == 2:
                return p
            self.procs.remove(p)
        raise AssertionError("unreachable")

    def log_tail(self, n: int = 2000) -> str:
        if not self.log or not self.log.is_file():
            return ""
        return self.log.read_bytes()[-n:].decode(errors="replace")

    def kitty_keys(self, remote: Path, text: str) -> None:
        """Type `text` into the kitty listening on `remote`."""
        subprocess.run(
            [KITTY, "@", "--to", f"unix:{remote}", "send-text", text], env=self.env(), check=True, timeout=30
        )

    def screenshot(self) -> np.ndarray:
        out = subprocess.run([XWD, "-root", "-silent", "-display", self.name], capture_output=True, timeout=30)
        if out.returncode != 0:
            raise RuntimeError(f"xwd failed: {out.stderr.decode(errors='replace')}")
        return read_xwd(out.stdout)


def stop(p: subprocess.Popen) -> None:
    """End a process we started (its session: the terminal and what runs in it)."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except (ProcessLookupError, PermissionError):
            p.terminate()
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                p.kill()
            p.wait(5)


def save_png(image: np.ndarray, path: Path) -> None:
    from PIL import Image

    Image.fromarray(image).save(path)
