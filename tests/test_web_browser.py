"""The online archive in a real browser: a real `avatar daemon` and `avatar serve` on a
temporary archive, and one headless Chromium for the module (tests/browser_support.py).
The page loads with no console errors, filters and sorts; a clip and a synthesized motion
play in 3D (the avatar's pixels, and frames that change while it plays and not while
paused); files dropped into the archive appear without a reload; a hostile name is text."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest
from browser_support import Browser, figure_pixels, need_chromium
from conftest import ROOT, SAMPLE_ARCHIVE
from pilot_support import SAFETY_SECONDS

from engine import archive
from engine.text import printable

CLIPS = ("walk/walk_02_01.bvh", "run/run_09_01.bvh", "jump/jump_balance_02_04.bvh")


def _wait(cond, timeout: float, what: str):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = cond()
        if got:
            return got
        time.sleep(0.05)
    raise TimeoutError(what)


def _statuses(root: Path) -> dict[str, str]:
    try:
        conn = archive.open_index(root, readonly=True)
    except archive.ArchiveError:
        return {}
    try:
        return {e.path: e.status for e in archive.list_entries(conn)}
    finally:
        conn.close()


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    need_chromium()
    base = tmp_path_factory.mktemp("web-browser")
    root = base / "archive"
    for rel in CLIPS:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLE_ARCHIVE / rel, root / rel)
    synth = archive.synth_dir(root)
    synth.mkdir(parents=True)
    shutil.copy(SAMPLE_ARCHIVE / "walk" / "walk_05_01.bvh", synth / "synth_seed7.bvh")
    procs = []

    def start(*args: str, log: str) -> subprocess.Popen:
        fh = open(base / log, "w")  # noqa: SIM115 - the child writes to it until the end
        p = subprocess.Popen(
            [sys.executable, "-m", "avatar", *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=fh, text=True
        )
        procs.append((p, fh))
        return p

    start("daemon", str(root), "--no-thumbnails", "--rescan", "5", log="daemon.log")
    _wait(lambda: set(_statuses(root).values()) == {"ok"} and len(_statuses(root)) == 3, 120, "the daemon's first scan")
    serve = start("serve", str(root), "--port", "0", log="serve.log")
    line = serve.stdout.readline() if serve.stdout else ""
    m = re.search(r"at (http://127\.0\.0\.1:\d+/)", line)
    assert m, f"avatar serve said {line!r}; {(base / 'serve.log').read_text()}"
    browser = Browser(base)
    try:
        yield m.group(1), root, browser
    finally:
        browser.close()
        for p, fh in procs:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            fh.close()


ROWS = "[...document.querySelectorAll('#clips tbody tr')]"


def _rows(page) -> list[dict]:
    return page.evaluate(
        f"{ROWS}.map(tr => ({{path: tr.dataset.path, status: tr.dataset.status, "
        "frames: Number(tr.children[5].textContent), text: tr.children[1].textContent}))"
    )


def _set(page, selector: str, value: str) -> None:
    page.evaluate(
        f"(() => {{ const e = document.querySelector({json.dumps(selector)}); e.value = {json.dumps(value)};"
        " e.dispatchEvent(new Event('input', {bubbles: true})); })()"
    )


def test_the_page_lists_the_archive_with_no_console_errors_and_filters_and_sorts(site):
    url, root, browser = site
    page = browser.new_page()
    page.navigate(url)
    page.wait_for(f"{ROWS}.length === 3", SAFETY_SECONDS)
    assert sorted(r["path"] for r in _rows(page)) == sorted(CLIPS)
    assert "daemon is running" in page.evaluate("document.getElementById('live').textContent")
    assert page.evaluate("document.querySelectorAll('#synth tbody tr[data-name]').length") == 1

    _set(page, "#filter-name", "RUN_09")
    assert [r["path"] for r in _rows(page)] == ["run/run_09_01.bvh"]
    _set(page, "#filter-name", "")
    _set(page, "#filter-category", "jump")
    assert [r["path"] for r in _rows(page)] == ["jump/jump_balance_02_04.bvh"]
    _set(page, "#filter-category", "")
    _set(page, "#filter-status", "error")
    assert _rows(page) == []
    _set(page, "#filter-status", "ok")
    assert len(_rows(page)) == 3

    page.evaluate("document.querySelector('th[data-key=frames]').click()")
    frames = [r["frames"] for r in _rows(page)]
    assert frames == sorted(frames) and len(set(frames)) == 3
    page.evaluate("document.querySelector('th[data-key=frames]').click()")
    assert [r["frames"] for r in _rows(page)] == sorted(frames, reverse=True)
    page.evaluate("document.querySelector('th[data-key=name]').click()")
    assert [r["path"] for r in _rows(page)] == sorted(CLIPS)
    assert page.errors() == []


def _pixels(png: bytes):
    import numpy as np
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _changed(a: bytes, b: bytes) -> int:
    return int((abs(_pixels(a) - _pixels(b)).sum(axis=2) > 30).sum())


def test_a_clip_plays_in_3d_and_pauses(site, tmp_path):
    url, root, browser = site
    page = browser.new_page()
    page.navigate(url)
    page.wait_for(f"{ROWS}.length === 3", SAFETY_SECONDS)
    href = page.evaluate("document.querySelector('tr[data-path=\"walk/walk_02_01.bvh\"] a.play').getAttribute('href')")
    src = urllib.parse.parse_qs(urllib.parse.urlparse(href).query)["src"][0]
    assert src.startswith("/files/.avatar/converted/")  # the converted clip, on the maximal skeleton
    page.navigate(urllib.parse.urljoin(url, href))
    page.wait_for(
        "document.body.dataset.state === 'playing' && Number(document.body.dataset.time) > 0.3", SAFETY_SECONDS
    )
    first = page.screenshot(tmp_path / "a.png")
    time.sleep(0.5)
    second = page.screenshot(tmp_path / "b.png")
    assert figure_pixels(first) > 800 and figure_pixels(second) > 800, "no avatar in the picture"
    assert _changed(first, second) > 200, "two frames 0.5 s apart are the same while playing"

    page.evaluate("document.getElementById('play').click()")
    page.wait_for("document.body.dataset.state === 'paused'", SAFETY_SECONDS)
    time.sleep(0.3)  # the orbit's damping settles
    still = [page.screenshot(), None]
    time.sleep(0.5)
    still[1] = page.screenshot()
    assert _changed(still[0], still[1]) == 0, "the picture moves while paused"

    duration = float(page.evaluate("document.body.dataset.duration"))
    _set(page, "#scrub", "500")  # half way
    page.wait_for(f"Math.abs(Number(document.body.dataset.time) - {duration / 2}) < 0.01", SAFETY_SECONDS)
    _set(page, "#speed", "2")
    assert page.errors() == []


def test_a_synthesized_motion_is_listed_and_plays(site):
    url, root, browser = site
    page = browser.new_page()
    page.navigate(url)
    link = "document.querySelector('#synth tr[data-name=\"synth_seed7.bvh\"] a.play')"
    page.wait_for(f"!!{link}", SAFETY_SECONDS)
    href = page.evaluate(f"{link}.getAttribute('href')")
    page.navigate(urllib.parse.urljoin(url, href))
    page.wait_for(
        "document.body.dataset.state === 'playing' && Number(document.body.dataset.time) > 0.2", SAFETY_SECONDS
    )
    assert figure_pixels(page.screenshot()) > 800
    assert page.errors() == []


def _drop(path: Path, data: bytes) -> None:
    """As a copy into the folder lands: written under a temporary name, then renamed."""
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def test_files_dropped_while_the_page_is_open_appear_without_a_reload(site):
    url, root, browser = site
    page = browser.new_page()
    page.navigate(url)
    page.wait_for(f"{ROWS}.length === 3", SAFETY_SECONDS)
    page.evaluate("window.__loaded_once = 'yes'")
    good = (SAMPLE_ARCHIVE / "dance" / "dance_arms_high_05_12.bvh").read_bytes()
    dropped = time.monotonic()
    _drop(root / "walk" / "dropped.bvh", good)
    _drop(root / "walk" / "broken.bvh", good[: len(good) // 3] + b"\nnot a number here\n")
    in_index = in_dom = None
    while in_dom is None and time.monotonic() - dropped < SAFETY_SECONDS:  # when each first shows it
        now = time.monotonic()
        if in_index is None and "walk/dropped.bvh" in _statuses(root):
            in_index = now - dropped
        if page.evaluate(f"{ROWS}.some(tr => tr.dataset.path === 'walk/dropped.bvh')"):
            in_dom = now - dropped
        time.sleep(0.02)
    assert in_dom is not None, "the dropped file never showed on the page"
    # how soon, against the 2 s target, is bench/web_live.py's figure (docs/benchmarks.md): no timed assertion here
    print(f"dropped -> in the index {in_index} s, on the page {in_dom:.2f} s")
    page.wait_for(
        f"{ROWS}.some(tr => tr.dataset.path === 'walk/dropped.bvh' && tr.dataset.status === 'ok')", SAFETY_SECONDS
    )
    row = page.wait_for(
        f"{ROWS}.find(tr => tr.dataset.path === 'walk/broken.bvh' && tr.dataset.status === 'error')"
        "?.querySelector('.error').textContent",
        SAFETY_SECONDS,
    )[0]
    assert row.startswith("error: ") and "line" in row
    assert page.evaluate("window.__loaded_once") == "yes", "the page was reloaded"
    assert page.errors() == []


def test_a_hostile_file_name_shows_as_text(site):
    url, root, browser = site
    name = '<img src=x onerror="window.__pwned=1">\'"&amp;\x01\x1b[31m<script>window.__pwned=2.bvh'
    page = browser.new_page()
    page.navigate(url)
    page.wait_for(f"{ROWS}.length >= 3", SAFETY_SECONDS)
    _drop(root / "walk" / name, b"HIERARCHY\nnot really\n")
    shown = "walk/" + printable(name)
    cell = page.wait_for(
        f"{ROWS}.find(tr => tr.dataset.path === {json.dumps(shown)} && tr.dataset.status === 'error')"
        "?.children[1].textContent",
        SAFETY_SECONDS,
    )[0]
    assert cell == shown and "\\x01" in cell and "\\x1b" in cell
    assert page.evaluate("window.__pwned") is None
    assert page.evaluate("document.querySelectorAll('#clips img:not(.thumb), #clips script').length") == 0
    assert page.evaluate("document.querySelectorAll('script').length") == 1  # archive.js alone
    assert page.errors() == []
    with urllib.request.urlopen(url + "api/archive.json", timeout=10) as r:
        clip = next(c for c in json.load(r)["clips"] if c["path"] == shown)
    assert clip["original"] == "/files/walk/" + urllib.parse.quote(os.fsencode(name), safe="")
