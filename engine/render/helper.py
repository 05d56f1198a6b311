"""A second process that renders for this one, so that a long job uses both cores.

EGL allows one renderer per process, and one llvmpipe renderer keeps only about 1.3 of
two cores busy: its own thread makes the draw calls while the rasterizer threads wait,
then they rasterize while it waits. So a GIF of a few hundred frames goes faster when a
second process renders (and encodes) some of its frames.

`render_helper()` is this process's one helper: `python -m engine.render.helper`, a fresh
interpreter (nothing of this process's OpenGL state or threads is inherited, and the
caller's own script is not run again, as multiprocessing's spawn would), warmed up once
(imports, EGL, shaders) and kept for the life of the process, like `render_service()`.
`submit(fn, *args)` runs fn(*args) there on its main thread, which owns its Renderer
(`worker_renderer()`); fn and its arguments go by pickle over the helper's stdin, the
results come back over its stdout, in order. A helper that fails (it could not start
OpenGL, or its process ended) is not used again; the caller does that work itself.
"""

from __future__ import annotations

import collections
import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import threading
from concurrent.futures import Future, InvalidStateError
from pathlib import Path
from typing import IO, Any

from .renderer import Renderer, RenderError

_HEADER = struct.Struct("<Q")


def _send(fp: IO[bytes], obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fp.write(_HEADER.pack(len(data)) + data)
    fp.flush()


def _receive(fp: IO[bytes]) -> Any:
    """The next message, or None at the end of the stream."""
    head = fp.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None
    (size,) = _HEADER.unpack(head)
    data = fp.read(size)
    if len(data) < size:
        return None
    return pickle.loads(data)


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class RenderHelper:
    """One warmed-up helper process. `ready` is done (with the helper's pid) once it can
    render, or fails with the reason it cannot; `submit(fn, *args)` returns the Future of
    fn(*args) run there (module-level functions and plain data). `failed()` stops it.
    `answered` counts the tasks it has answered."""

    def __init__(self) -> None:
        root = str(Path(__file__).resolve().parents[2])  # the folder holding this engine package
        path = os.environ.get("PYTHONPATH")
        env = dict(os.environ, PYTHONPATH=root if not path else root + os.pathsep + path)
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "engine.render.helper"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            close_fds=True,
        )
        self.ready: Future = Future()
        self._waiting: collections.deque[Future] = collections.deque()
        self._lock = threading.Lock()
        self._failed = False
        self.answered = 0
        self._reader = threading.Thread(target=self._read, name="avatar-render-helper", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self._proc.stdout is not None  # made with stdout=PIPE
        first = _receive(self._proc.stdout)
        if first is None or first[0] != "ready":
            why = "it ended before it could render" if first is None else first[1]
            self.ready.set_exception(RenderError(f"the render helper could not start: {why}"))
            self.failed()
            self._proc.wait()
            return
        self.ready.set_result(first[1])
        while (reply := _receive(self._proc.stdout)) is not None:
            with self._lock:
                fut = self._waiting.popleft()
                self.answered += 1
            try:
                if reply[0] == "ok":
                    fut.set_result(reply[1])
                else:
                    fut.set_exception(RenderError(f"the render helper: {reply[1]}"))
            except InvalidStateError:  # cancelled meanwhile: nobody wants it
                pass
        self.failed()
        self._proc.wait()

    @property
    def usable(self) -> bool:
        """Started, and nothing it did has failed."""
        return not self._failed and self.ready.done() and self.ready.exception() is None

    @property
    def alive(self) -> bool:
        return not self._failed

    def submit(self, fn, *args: Any) -> Future:
        fut: Future = Future()
        with self._lock:
            if self._failed:
                fut.set_exception(RenderError("the render helper has stopped"))
                return fut
            self._waiting.append(fut)
            try:
                assert self._proc.stdin is not None  # made with stdin=PIPE
                _send(self._proc.stdin, (fn, args))
            except OSError:  # its process has ended: the reader says so to every waiting Future
                pass
        return fut

    def failed(self) -> None:
        """Not to be used again: its process is stopped, and what waits on it fails."""
        with self._lock:
            self._failed = True
            waiting, self._waiting = list(self._waiting), collections.deque()
            try:
                if self._proc.stdin is not None:
                    self._proc.stdin.close()  # the helper ends when its input does
            except OSError:
                pass
        for fut in waiting:
            try:
                fut.set_exception(RenderError("the render helper has stopped"))
            except InvalidStateError:
                pass


_helper: RenderHelper | None = None
_helper_lock = threading.Lock()


def render_helper() -> RenderHelper | None:
    """The process's RenderHelper (started on the first call, warming up in the background),
    or None on a machine with one core to use, or with no process to be had."""
    global _helper
    if usable_cores() < 2:
        return None
    with _helper_lock:
        if _helper is None or not _helper.alive:
            try:
                _helper = RenderHelper()
            except OSError:  # e.g. a limit on processes: this one does the work
                return None
        return _helper


# ---- in the helper's process ----

_worker: Renderer | None = None


def worker_renderer() -> Renderer:
    """In the helper's process: the renderer its tasks draw with."""
    assert _worker is not None, "worker_renderer() is for tasks running in the render helper"
    return _worker


def serve(inp: IO[bytes], out: IO[bytes]) -> None:
    """The helper's life: a Renderer, then each (fn, args) read from `inp` answered on
    `out` with ("ok", result) or ("error", why), until `inp` ends. Requests are read on a
    thread of their own, so the caller's writes never wait for a frame to be drawn."""
    global _worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is for the caller, which stops us
    try:
        _worker = Renderer()
    except Exception as exc:
        _send(out, ("error", f"{type(exc).__name__}: {exc}"))
        return
    _send(out, ("ready", os.getpid()))
    requests: queue.Queue = queue.Queue()

    def read() -> None:
        while True:
            try:
                msg = _receive(inp)
            except Exception as exc:  # a request that does not unpickle: answered as an error
                msg = ("bad", exc)
            requests.put(msg)
            if msg is None:
                return

    threading.Thread(target=read, daemon=True).start()
    while (msg := requests.get()) is not None:
        try:
            if msg[0] == "bad":
                raise msg[1]
            fn, args = msg
            reply = ("ok", fn(*args))
        except Exception as exc:
            reply = ("error", f"{type(exc).__name__}: {exc}")
        try:
            _send(out, reply)
        except OSError:  # the caller has gone
            return


if __name__ == "__main__":
    # the replies get standard output to themselves: anything printed goes to standard error
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    from engine.render import helper  # this file as the module tasks import, not as __main__

    helper.serve(sys.stdin.buffer, replies)
