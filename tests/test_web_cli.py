"""`avatar serve` from the command line and from the TUI, and `avatar synth --publish`: real
processes on a small real archive (indexed by `avatar daemon --once`), asked over HTTP."""

from __future__ import annotations

import asyncio
import json
import re
import shutil
import signal
import socket
import subprocess
import sys
import urllib.request

import pytest
from conftest import ROOT, SAMPLE_ARCHIVE
from pilot_support import until

from engine import archive
from tui.app import AvatarApp
from tui.clock import ManualClock
from tui.screenshot import screen_text


def avatar(*args, check=True, timeout=300):
    out = subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )
    if check:
        assert out.returncode == 0, out.stderr
    return out


@pytest.fixture(scope="module")
def indexed(tmp_path_factory):
    root = tmp_path_factory.mktemp("web-cli") / "archive"
    (root / "walk").mkdir(parents=True)
    shutil.copy(SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh", root / "walk")
    avatar("daemon", root, "--once", "--no-thumbnails")
    return root


def _serve(*args):
    return subprocess.Popen(
        [sys.executable, "-m", "avatar", "serve", *map(str, args)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _stop(proc) -> tuple[str, str]:
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=20)
    return out, err


def _json(url: str) -> dict:
    with urllib.request.urlopen(url + "api/archive.json", timeout=20) as r:
        return json.load(r)


def test_serve_prints_its_url_and_the_ssh_line_and_stops_on_ctrl_c(indexed):
    proc = _serve(indexed, "--port", "0")
    first, second = proc.stdout.readline(), proc.stdout.readline()
    m = re.search(r"at (http://127\.0\.0\.1:(\d+)/)", first)
    assert m, first
    url, port = m.group(1), m.group(2)
    assert f"ssh -N -L {port}:127.0.0.1:{port} " in second and f"open http://127.0.0.1:{port}/" in second
    clips = _json(url)["clips"]
    assert [c["path"] for c in clips] == ["walk/walk_02_01.bvh"] and clips[0]["status"] == "ok"
    out, err = _stop(proc)
    assert proc.returncode == 0 and "warning" not in err and "stopped" in err


def test_serve_on_every_interface_warns(indexed):
    proc = _serve(indexed, "--host", "0.0.0.0", "--port", "0")
    assert " at http://" in proc.stdout.readline()
    _, err = _stop(proc)
    assert "warning: --host 0.0.0.0 listens beyond this machine" in err and "anyone" in err


def test_serve_refuses_a_missing_archive_and_a_busy_port_in_one_line(indexed, tmp_path):
    out = avatar("serve", tmp_path / "nowhere", check=False)
    assert out.returncode == 1 and "no archive folder" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        out = avatar("serve", indexed, "--port", port, check=False, timeout=60)
    assert out.returncode == 1 and f"port {port}" in out.stderr and "--port" in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_synth_publish_keeps_a_copy_the_server_lists(indexed, tmp_path):
    db = tmp_path / "walk.avdb"
    avatar("db", "create", db, "--fps", 30, "--base", SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh")
    out = avatar("synth", db, "--frames", 60, "--seed", 3, "-o", tmp_path / "w3.bvh", "--publish", indexed)
    published = archive.synth_dir(indexed) / "w3.bvh"
    assert published.read_bytes() == (tmp_path / "w3.bvh").read_bytes()
    assert f"published {published}" in out.stdout
    bad = avatar("synth", db, "-o", tmp_path / "w.bvh", "--publish", tmp_path / "nowhere", check=False)
    assert bad.returncode == 1 and "no archive folder" in bad.stderr and not (tmp_path / "w.bvh").exists()
    proc = _serve(indexed, "--port", "0")
    url = re.search(r"at (http://\S+/)", proc.stdout.readline()).group(1)
    try:
        synth = _json(url)["synth"]
        assert [s["name"] for s in synth] == ["w3.bvh"]
        with urllib.request.urlopen(url.rstrip("/") + synth[0]["url"], timeout=20) as r:
            assert r.read() == published.read_bytes()
    finally:
        _stop(proc)


def test_the_tui_starts_the_server_and_shows_its_url(indexed):
    async def run():
        app = AvatarApp(indexed, start_daemon=False, default_database=False, renderer="sketch", clock=ManualClock())
        async with app.run_test(size=(120, 30)) as pilot:
            assert await until(pilot, lambda: len(app.entries) == 1)
            await pilot.press("o")
            assert await until(pilot, lambda: app.web is not None and app.web.url)
            url = app.web.url
            assert await until(pilot, lambda: url in screen_text(app))
            assert _json(url)["clips"][0]["path"] == "walk/walk_02_01.bvh"
            proc = app.web.proc
        assert proc.wait(timeout=10) is not None  # stopped with the TUI

    asyncio.run(run())


def test_the_ssh_line_names_the_server_you_logged_in_to():
    import getpass

    from avatar.commands.serve import ssh_line

    user = getpass.getuser()
    env = {"SSH_CONNECTION": "203.0.113.7 51234 198.51.100.20 22"}  # documentation addresses
    assert ssh_line(8000, "127.0.0.1", env) == f"ssh -N -L 8000:127.0.0.1:8000 {user}@198.51.100.20"
    assert ssh_line(8001, "::1", {"SSH_CONNECTION": "2001:db8::7 5 2001:db8::20 22"}) == (
        f"ssh -N -L 8001:[::1]:8001 {user}@[2001:db8::20]"
    )
