"""The archive online from the TUI: `avatar serve ARCHIVE` started as a process (the TUI never
imports the command line or the server), its URL and `ssh -L` line read from what it
prints. Stopped when the TUI quits, if the TUI started it."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

PORT = 8000
_URL = re.compile(r" at (http://\S+/)")
_SSH = re.compile(r"from another machine: (ssh .*?)  then")


@dataclass
class WebServer:
    proc: subprocess.Popen
    url: str
    ssh: str

    def running(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _start(root: Path, port: int) -> tuple[subprocess.Popen, str, str]:
    log = root / ".avatar" / "serve.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "ab") as err:  # the child keeps its own copy of the descriptor
        proc = subprocess.Popen(
            [sys.executable, "-m", "avatar", "serve", str(root), "--port", str(port)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=err,
            start_new_session=True,
            cwd=str(root.parent),
            text=True,
        )
    first = proc.stdout.readline() if proc.stdout else ""
    second = proc.stdout.readline() if proc.stdout and first else ""
    url, ssh = _URL.search(first), _SSH.search(second)
    return proc, url.group(1) if url else "", ssh.group(1) if ssh else ""


def start_web_server(root: Path, port: int = PORT) -> WebServer:
    """Start the server on `port` (any free port when that one is taken). Blocks until it
    says where it listens (well under a second): call it from a worker thread.
    Raises RuntimeError with the server's own words when it cannot start."""
    proc, url, ssh = _start(root, port)
    if not url and port:
        proc.wait(timeout=5)
        proc, url, ssh = _start(root, 0)
    if not url:
        time.sleep(0.1)
        proc.kill()
        proc.wait()
        log = root / ".avatar" / "serve.log"
        last = log.read_text(errors="replace").strip().splitlines()[-1:] if log.is_file() else []
        raise RuntimeError(last[0] if last else "avatar serve did not start")
    return WebServer(proc, url, ssh)
