"""A second process that renders for this one, so that a long GIF uses both cores.

EGL allows one renderer per process, and one llvmpipe renderer keeps only about 1.3 of
two cores busy: its own thread makes the draw calls while the rasterizer threads wait,
then they rasterize while it waits. So a GIF of a few hundred frames goes faster when a
second process draws and encodes some of its frames.

`render_helper()` is this process's one helper: `python -m engine.render.helper`, a fresh
interpreter (nothing of this process's OpenGL state or threads is inherited, and the
caller's own script is not run again, as multiprocessing's spawn would), warmed up once
(imports, EGL, shaders) and kept for the life of the process, like `render_service()`.
`submit_run(jobs, delays, palette)` has it draw and encode a run of GIF frames
(gif_writer.encode_run) on its main thread, which owns its Renderer.

Requests and replies are data, never code: each message is a JSON header (the skeleton,
camera, style and size as plain fields, the delays, the palette's colours) and raw bytes
(the run's points as float64, or the run's GIF bytes), over the helper's standard input
and output, in order. A helper that fails (it could not start OpenGL, or its process
ended) is not used again; the caller does that work itself.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import queue
import signal
import struct
import subprocess
import sys
import threading
from concurrent.futures import Future, InvalidStateError
from pathlib import Path
from typing import IO, Any

import numpy as np

from .camera import Camera
from .gif_writer import encode_run
from .renderer import Renderer, RenderError, RenderJob
from .spec import Skeleton, Style

_LENGTHS = struct.Struct("<QQ")  # the header's bytes, the payload's bytes


def _send(fp: IO[bytes], header: dict, payload: bytes = b"") -> None:
    head = json.dumps(header).encode()
    fp.write(_LENGTHS.pack(len(head), len(payload)) + head + payload)
    fp.flush()


def _receive(fp: IO[bytes]) -> tuple[dict, bytes] | None:
    """The next (header, payload), or None at the end of the stream."""
    lengths = fp.read(_LENGTHS.size)
    if len(lengths) < _LENGTHS.size:
        return None
    n_head, n_payload = _LENGTHS.unpack(lengths)
    head, payload = fp.read(n_head), fp.read(n_payload)
    if len(head) < n_head or len(payload) < n_payload:
        return None
    return json.loads(head), payload


def _rebuilt(cls, fields: dict):
    """cls(**fields) from JSON, lists back to the tuples the frozen dataclasses hold."""
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})


def run_request(jobs: list[RenderJob], delays: list[int], palette) -> tuple[dict, bytes]:
    """The message asking for a run: frames `jobs` (one skeleton, camera, size, style and
    floor, as a GIF's jobs are), with their `delays`, mapped to `palette` (a mode-P image)."""
    first = jobs[0]
    header = {
        "skeleton": dataclasses.asdict(first.skeleton),
        "camera": dataclasses.asdict(first.camera),
        "size": list(first.size),
        "style": dataclasses.asdict(first.style),
        "floor": first.floor,
        "antialias": first.antialias,
        "points": [len(jobs), *np.shape(first.points)],
        "delays": [int(d) for d in delays],
        "palette": palette.getpalette(),
    }
    points = np.stack([np.asarray(j.points, np.float64) for j in jobs])
    return header, points.tobytes()


def run_jobs(header: dict, payload: bytes) -> tuple[list[RenderJob], list[int], Any]:
    """A run's request read back: (jobs, delays, palette)."""
    from PIL import Image

    skeleton = _rebuilt(Skeleton, header["skeleton"])
    camera, style = _rebuilt(Camera, header["camera"]), _rebuilt(Style, header["style"])
    points = np.frombuffer(payload, np.float64).reshape(header["points"])
    size = (int(header["size"][0]), int(header["size"][1]))
    jobs = [
        RenderJob(skeleton, p, camera, size, style, float(header["floor"]), antialias=bool(header["antialias"]))
        for p in points
    ]
    palette = Image.new("P", (1, 1))
    palette.putpalette(header["palette"])
    return jobs, [int(d) for d in header["delays"]], palette


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class RenderHelper:
    """One warmed-up helper process. `ready` is done (with the helper's pid) once it can
    render, or fails with the reason it cannot; `submit_run(jobs, delays, palette)` returns
    the Future of that run's (GIF bytes, frame count). `failed()` stops it. `answered`
    counts the runs it has answered."""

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
        if first is None or "ready" not in first[0]:
            why = "it ended before it could render" if first is None else first[0].get("error")
            self.ready.set_exception(RenderError(f"the render helper could not start: {why}"))
        else:
            self.ready.set_result(first[0]["ready"])
            while (reply := _receive(self._proc.stdout)) is not None:
                header, payload = reply
                with self._lock:
                    fut = self._waiting.popleft()
                    self.answered += 1
                try:
                    if "error" in header:
                        fut.set_exception(RenderError(f"the render helper: {header['error']}"))
                    else:
                        fut.set_result((payload, int(header["frames"])))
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

    def submit_run(self, jobs: list[RenderJob], delays: list[int], palette) -> Future:
        header, payload = run_request(jobs, delays, palette)
        fut: Future = Future()
        with self._lock:
            if self._failed:
                fut.set_exception(RenderError("the render helper has stopped"))
                return fut
            self._waiting.append(fut)
            try:
                assert self._proc.stdin is not None  # made with stdin=PIPE
                _send(self._proc.stdin, header, payload)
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


def serve(inp: IO[bytes], out: IO[bytes]) -> None:
    """The helper's life: a Renderer, then each run read from `inp` drawn, encoded and
    answered on `out`, until `inp` ends. Requests are read on a thread of their own, so
    the caller's writes never wait for a frame to be drawn."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is for the caller, which stops us
    try:
        renderer = Renderer()
    except Exception as exc:
        _send(out, {"error": f"{type(exc).__name__}: {exc}"})
        return
    _send(out, {"ready": os.getpid()})
    requests: queue.Queue = queue.Queue()

    def read() -> None:
        while True:
            try:
                msg = _receive(inp)
            except ValueError as exc:  # not JSON: answered as an error
                msg = ({"bad": str(exc)}, b"")
            requests.put(msg)
            if msg is None:
                return

    threading.Thread(target=read, daemon=True).start()
    while (msg := requests.get()) is not None:
        header, payload = msg
        try:
            if "bad" in header:
                raise ValueError(header["bad"])
            data, frames = encode_run(renderer.render, *run_jobs(header, payload))
            reply: tuple[dict, bytes] = ({"frames": frames}, data)
        except Exception as exc:
            reply = ({"error": f"{type(exc).__name__}: {exc}"}, b"")
        try:
            _send(out, *reply)
        except OSError:  # the caller has gone
            return


if __name__ == "__main__":
    # the replies get standard output to themselves: anything printed goes to standard error
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    serve(sys.stdin.buffer, replies)
