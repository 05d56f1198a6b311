"""Real headless Chromium (Debian's `chromium`), driven over the DevTools protocol on a
websocket: pages, JavaScript, console errors, screenshots. One browser per test module:

    with Browser(tmp_path) as browser:
        page = browser.new_page()
        page.navigate("http://127.0.0.1:PORT/")
        page.evaluate("document.title"); page.screenshot(); page.errors()

WebGL runs on SwiftShader (the CPU), as on a machine without a GPU.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium")
FLAGS = [
    "--headless",
    "--no-sandbox",  # the tests run as root here
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-extensions",
    "--disable-sync",
    "--disable-breakpad",
    "--mute-audio",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-renderer-backgrounding",
    "--disable-background-timer-throttling",
    "--window-size=720,540",
    "--remote-debugging-address=127.0.0.1",
    "--remote-debugging-port=0",
]


def need_chromium() -> None:
    if CHROMIUM is None:
        pytest.skip("needs Debian's chromium (scripts/setup.sh test installs it)")
    try:
        import websocket  # noqa: F401
    except ImportError:
        pytest.skip("needs websocket-client (pip install -e '.[test]')")


class Page:
    def __init__(self, ws_url: str) -> None:
        import websocket

        self.ws = websocket.create_connection(ws_url, timeout=60, suppress_origin=True)
        self.next_id = 0
        self.events: list[dict] = []
        for domain in ("Page", "Runtime", "Log"):
            self.send(f"{domain}.enable")

    def send(self, method: str, **params):
        self.next_id += 1
        mid = self.next_id
        self.ws.send(json.dumps({"id": mid, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == mid:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)

    def _drain(self, seconds: float) -> None:
        """Read events for `seconds` (console messages, page loads)."""
        import websocket

        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.ws.settimeout(left)
            try:
                msg = json.loads(self.ws.recv())
            except websocket.WebSocketTimeoutException:
                break
            if "method" in msg:
                self.events.append(msg)
        self.ws.settimeout(60)

    def navigate(self, url: str, timeout: float = 90) -> None:
        seen = len(self.events)
        self.send("Page.navigate", url=url)
        end = time.monotonic() + timeout
        while not any(e["method"] == "Page.loadEventFired" for e in self.events[seen:]):
            if time.monotonic() > end:
                raise TimeoutError(f"{url} did not load in {timeout} s")
            self._drain(0.1)

    def evaluate(self, expression: str):
        got = self.send("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in got:
            raise RuntimeError(f"{expression!r}: {got['exceptionDetails']}")
        return got["result"].get("value")

    def wait_for(self, expression: str, timeout: float, interval: float = 0.05):
        """Poll `expression` until it is truthy; returns (value, seconds it took)."""
        start = time.monotonic()
        while True:
            value = self.evaluate(expression)
            if value:
                return value, time.monotonic() - start
            if time.monotonic() - start > timeout:
                raise TimeoutError(f"{expression!r} still false after {timeout} s; console: {self.errors()}")
            self._drain(interval)

    def screenshot(self, path: Path | None = None) -> bytes:
        png = base64.b64decode(self.send("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            Path(path).write_bytes(png)
        return png

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and failed loads the page reported."""
        out = []
        for e in self.events:
            m, p = e["method"], e.get("params", {})
            if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console: " + " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"]))
            elif m == "Runtime.exceptionThrown":
                d = p["exceptionDetails"]
                out.append("exception: " + str(d.get("exception", {}).get("description", d.get("text"))))
            elif m == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append("log: " + p["entry"].get("text", "") + " " + p["entry"].get("url", ""))
        return out

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:
            pass


class Browser:
    def __init__(self, folder: Path) -> None:
        need_chromium()
        self.folder = Path(folder)
        self.log = self.folder / "chromium.log"
        self.fh = open(self.log, "w")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen(
            [CHROMIUM, *FLAGS, f"--user-data-dir={self.folder / 'profile'}", "about:blank"],
            stdin=subprocess.DEVNULL,
            stdout=self.fh,
            stderr=self.fh,
        )
        self.port = self._port()
        self.pages: list[Page] = []

    def _port(self) -> int:
        end = time.monotonic() + 60
        while time.monotonic() < end:
            m = re.search(r"DevTools listening on ws://127\.0\.0\.1:(\d+)/", self.log.read_text(errors="replace"))
            if m:
                return int(m.group(1))
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        self.close()
        raise RuntimeError(f"chromium did not start: {self.log.read_text(errors='replace')[-2000:]}")

    def new_page(self) -> Page:
        req = urllib.request.Request(f"http://127.0.0.1:{self.port}/json/new?about:blank", method="PUT")
        with urllib.request.urlopen(req, timeout=30) as r:
            target = json.load(r)
        page = Page(target["webSocketDebuggerUrl"])
        self.pages.append(page)
        return page

    def close(self) -> None:
        for p in getattr(self, "pages", []):
            p.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.fh.close()

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def figure_pixels(png: bytes) -> int:
    """Pixels of the avatar's warm bone and joint colours (engine/render/spec.py's Style: bone
    (226, 200, 160), joint (236, 120, 72)) against the cool background, grid and shadow."""
    import io

    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, b = a[..., 0], a[..., 2]
    return int(((r > 120) & (r > b + 40)).sum())
