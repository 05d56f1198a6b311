"""The online archive (`avatar serve`): from a file dropped into the archive to its row on
an open page, and what a poll costs the server.

A real `avatar daemon` (default settings, --no-thumbnails) and a real ArchiveServer on a
temporary copy of 6 sample clips, and a real headless Chromium with the live page open.
Latency: 10 drops of distinct content (a walk clip and i + 1 trailing newlines), one at a
time; the clock runs from the rename that lands the file until (a) its entry is in the
index (the baseline, the daemon's own part, measured in the same run) and (b) its row is
in the page's DOM. Target: (b) within 2 s. Poll cost: 500 polls of /api/archive.json with
If-None-Match (304, nothing changed) against 500 full GETs (200), one client, keep-alive.
"""

from __future__ import annotations

import http.client
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from browser_support import Browser  # noqa: E402

from engine import archive  # noqa: E402
from web.server import ArchiveServer  # noqa: E402

SAMPLE = ROOT / "archive"
CLIPS = [
    "walk/walk_02_01.bvh",
    "walk/walk_05_01.bvh",
    "run/run_09_01.bvh",
    "jump/jump_balance_02_04.bvh",
    "dance/dance_arms_high_05_12.bvh",
    "idle/stand_wash_self_02_10.bvh",
]
TRIALS = 10
POLLS = 500


def paths_in_index(root: Path) -> set[str]:
    try:
        conn = archive.open_index(root, readonly=True)
    except archive.ArchiveError:
        return set()
    try:
        return {e.path for e in archive.list_entries(conn) if e.status in ("ok", "error")}
    finally:
        conn.close()


def polls(server: ArchiveServer) -> tuple[float, float, int, int]:
    c = http.client.HTTPConnection(*server.server_address[:2], timeout=20)
    c.request("GET", "/api/archive.json")
    r = c.getresponse()
    full = len(r.read())
    etag = r.getheader("ETag") or ""
    t0 = time.perf_counter()
    for _ in range(POLLS):
        c.request("GET", "/api/archive.json", headers={"If-None-Match": etag})
        r = c.getresponse()
        r.read()
        assert r.status == 304
    t304 = (time.perf_counter() - t0) / POLLS
    t0 = time.perf_counter()
    for _ in range(POLLS):
        c.request("GET", "/api/archive.json")
        r = c.getresponse()
        r.read()
    t200 = (time.perf_counter() - t0) / POLLS
    c.close()
    return t304, t200, full, 0


def main() -> int:
    work = Path(tempfile.mkdtemp(prefix="avatar-bench-web-"))
    root = work / "archive"
    for rel in CLIPS:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLE / rel, root / rel)
    log = open(work / "daemon.log", "w")  # noqa: SIM115
    daemon = subprocess.Popen(
        [sys.executable, "-m", "avatar", "daemon", str(root), "--no-thumbnails"], cwd=ROOT, stderr=log
    )
    server = ArchiveServer(root, "127.0.0.1", 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    browser = Browser(work)
    try:
        while len(paths_in_index(root)) < len(CLIPS):
            time.sleep(0.05)
        page = browser.new_page()
        page.navigate(server.url)
        page.wait_for(f"document.querySelectorAll('#clips tbody tr').length === {len(CLIPS)}", 20)
        data = (SAMPLE / "walk" / "walk_02_01.bvh").read_bytes()
        index_s, page_s, first_s = [], [], []
        for i in range(TRIALS):
            rel = f"walk/dropped_{i}.bvh"
            tmp = root / "walk" / f".dropped_{i}.part"
            tmp.write_bytes(data + b"\n" * (i + 1))  # distinct content: never a duplicate
            t0 = time.monotonic()
            os.replace(tmp, root / rel)
            got_index = got_page = got_first = None
            while got_index is None or got_page is None:
                now = time.monotonic() - t0
                if got_index is None and rel in paths_in_index(root):
                    got_index = now
                status = page.evaluate(
                    f"[...document.querySelectorAll('#clips tbody tr')].find(tr => tr.dataset.path === '{rel}')"
                    "?.dataset.status"
                )
                if status and got_first is None:
                    got_first = now
                if status == "ok":
                    got_page = now
                if now > 30:
                    raise TimeoutError(rel)
                time.sleep(0.01)
            index_s.append(got_index)
            page_s.append(got_page)
            first_s.append(got_first)
            time.sleep(0.5)
        t304, t200, full, _ = polls(server)
    finally:
        browser.close()
        server.shutdown()
        server.server_close()
        daemon.terminate()
        daemon.wait(timeout=20)
        log.close()
        shutil.rmtree(work, ignore_errors=True)

    def stats(xs):
        xs = sorted(xs)
        return statistics.median(xs), xs[int(0.9 * (len(xs) - 1))], xs[-1]

    mi, pi, wi = stats(index_s)
    mp, pp, wp = stats(page_s)
    mf, pf, wf = stats(first_s)
    print(f"drop -> ok in the index (baseline: the daemon): median {mi:.3f} s, p90 {pi:.3f} s, worst {wi:.3f} s")
    print(f"drop -> its row on the open page (pending):    median {mf:.3f} s, p90 {pf:.3f} s, worst {wf:.3f} s")
    print(f"drop -> its row ok on the open page:           median {mp:.3f} s, p90 {pp:.3f} s, worst {wp:.3f} s")
    print(
        f"  the page's own part (median): {mp - mi:.3f} s; ratio page/index {mp / mi:.2f}x; target <= 2 s: "
        f"{'met' if wp <= 2.0 else 'NOT met'} (worst {wp:.2f} s)"
    )
    print(
        f"poll, nothing changed (304): {t304 * 1e3:.2f} ms; full JSON (200, {full} bytes, "
        f"{len(CLIPS) + TRIALS} clips): {t200 * 1e3:.2f} ms; ratio {t304 / t200:.2f}x"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
