"""A real `avatar daemon` process on a temporary archive: drops, crashes, restarts, --once."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import ROOT, corpus_files, sample_files

import engine
from engine import archive

HAVE_RETARGET = importlib.util.find_spec("engine.retarget.maximal") is not None
FINAL = ("ok", "error", "duplicate")


# --------------------------------------------------------------------------- helpers


class Daemon:
    def __init__(self, root: Path, *extra: str):
        self.root = root
        self.log = root.parent / f"daemon-{time.monotonic_ns()}.log"
        self.fh = open(self.log, "w")  # noqa: SIM115 (the daemon writes to it until stop() closes it)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "avatar", "daemon", str(root), "--rescan", "3", *extra],
            cwd=ROOT,
            stdout=self.fh,
            stderr=subprocess.STDOUT,
        )
        wait_for(lambda: "watching" in self.log.read_text() or self.proc.poll() is not None, 40, self.text)
        assert self.proc.poll() is None, self.text()

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def stop(self, sig=signal.SIGTERM) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        code = self.proc.wait(20)
        self.fh.close()
        return code


@pytest.fixture()
def daemons():
    started: list[Daemon] = []

    def start(root, *extra):
        started.append(Daemon(root, *extra))
        return started[-1]

    yield start
    for d in started:
        if d.proc.poll() is None:
            d.proc.kill()
            d.proc.wait()


def wait_for(cond, timeout: float, why=lambda: "", interval: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s\n{why()}")


def entries(root) -> dict[str, archive.Entry]:
    try:
        conn = archive.open_index(root, readonly=True)
    except archive.ArchiveError:
        return {}
    try:
        return {e.path: e for e in archive.list_entries(conn)}
    finally:
        conn.close()


def settled(root, expected: set[str]) -> bool:
    es = entries(root)
    return set(es) == expected and all(e.status in FINAL for e in es.values())


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def real_sources() -> list[tuple[str, bytes]]:
    """Every readable real BVH (corpus, sample archive) as (archive name, content), smallest first."""
    out = []
    for f in corpus_files():
        try:
            engine.load_bvh(f)
        except engine.BvhError:
            continue
        out.append((f"corpus/{f.parent.name}__{f.name}", f.read_bytes()))
    out += [(f"{f.parent.name}/{f.name}", f.read_bytes()) for f in sample_files()]
    return sorted(out, key=lambda nd: len(nd[1]))


def good_sources(n: int, real: int = 24) -> list[tuple[str, bytes]]:
    """n distinct contents: the `real` smallest real files, then padded copies of the smallest
    (trailing newlines change the hash, not the motion) to keep the test quick."""
    out = real_sources()[:real]
    i = 0
    while len(out) < n:
        name, data = out[i % len(out)]
        out.append((name.replace(".bvh", f"_copy{i}.bvh"), data + b"\n" * (i + 1)))
        i += 1
    return out[:n]


def corrupt_sources() -> list[tuple[str, bytes]]:
    good = sample_files()[0].read_bytes()
    lines = good.split(b"\n")
    mi = next(i for i, ln in enumerate(lines) if ln.strip().startswith(b"MOTION"))
    row = lines[mi + 3]
    made = {
        "empty": b"",
        "binary": bytes(range(256)) * 8,
        "text": b"this is not a motion capture file\n",
        "truncated": good[: len(good) // 50],
        "no_motion": b"\n".join(lines[:mi]) + b"\n",
        "letters_in_data": b"\n".join(lines[: mi + 3] + [row.replace(b" ", b" abc ", 1)] + lines[mi + 4 :]),
        "nan_in_data": b"\n".join(lines[: mi + 3] + [b"nan " + row] + lines[mi + 4 :]),
        "unbalanced": good.replace(b"}", b"", 3),
        "bad_channels": good.replace(b"CHANNELS 6", b"CHANNELS 9", 1),
        "utf16": good[:2000].decode().encode("utf-16"),
    }
    for data in made.values():  # self-check: each really is unreadable
        with pytest.raises(engine.BvhError):
            engine.parse_bvh(data)
    return [(f"broken/{name}.bvh", data) for name, data in made.items()]


def expected_result(data: bytes):
    """What the engine itself says about the content: (status, frames, joints)."""
    m = engine.parse_bvh(data)
    status = "ok"
    if HAVE_RETARGET:
        from engine.retarget import maximal as retarget

        try:
            retarget.convert(m)
        except ValueError:
            status = "error"
    return status, m.num_frames, m.num_joints


def check_good_entry(e: archive.Entry, data: bytes, root: Path) -> None:
    status, frames, joints = expected_result(data)
    assert (e.status, e.frames, e.joints, e.sha256) == (status, frames, joints, hashlib.sha256(data).hexdigest()), e
    if status == "error":
        assert e.error.startswith("a valid BVH"), e.error
    elif HAVE_RETARGET:
        assert e.convention and (root / e.converted_path).is_file()


def check_consistent(root: Path) -> None:
    """No half-written rows: every row complete for its status; the file itself is sound."""
    conn = archive.open_index(root, readonly=True)
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    for e in archive.list_entries(conn):
        assert e.status in archive.STATUSES and e.sha256 and len(e.sha256) == 64
        if e.status == "ok":
            assert e.error is None and e.frames and e.joints
            assert e.converted_path is None or (root / e.converted_path).is_file()
        if e.status == "error":
            assert e.error
    conn.close()


# --------------------------------------------------------------------------- tests


def test_fifty_files_dropped_at_once(tmp_path, daemons):
    root = tmp_path / "archive"
    root.mkdir()
    d = daemons(root)
    good = good_sources(39)
    slow, renamed, rest = good[:3], good[3:5], good[5:]
    dup_name = "dup/" + Path(rest[0][0]).name
    plan = {name: data for name, data in good + corrupt_sources()}
    plan[dup_name] = rest[0][1]
    assert len(plan) == 50
    before = {name: hashlib.sha256(data).hexdigest() for name, data in plan.items()}

    def write_slowly(path: Path, data: bytes):
        with open(path, "wb") as fh:
            for k in range(10):
                fh.write(data[k * len(data) // 10 : (k + 1) * len(data) // 10])
                fh.flush()
                time.sleep(0.2)

    writers = []
    for name, data in plan.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if (name, data) in slow:
            writers.append(threading.Thread(target=write_slowly, args=(path, data)))
            writers[-1].start()
        elif (name, data) in renamed:
            temp = path.with_name(("." if len(writers) % 2 else "") + path.name + ".part")
            temp.write_bytes(data)
            os.rename(temp, path)
        else:
            path.write_bytes(data)
    for w in writers:
        w.join()

    wait_for(lambda: settled(root, set(plan)), 90, lambda: d.text()[-3000:])
    assert d.proc.poll() is None, "the daemon died"
    out = subprocess.run(
        [sys.executable, "-m", "avatar", "archive", "ls", str(root), "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    listed = {o["path"]: o for o in json.loads(out.stdout)}
    assert set(listed) == set(plan)
    assert {"path", "category", "status", "error", "frames", "joints", "sha256"} <= set(next(iter(listed.values())))
    es = entries(root)
    first_name = rest[0][0]  # dropped together with its duplicate: whichever was read first holds it
    holder, dup = (first_name, dup_name) if es[dup_name].status == "duplicate" else (dup_name, first_name)
    assert es[dup].status == "duplicate" and es[dup].duplicate_of == holder, (es[dup], es[holder])
    assert es[dup].sha256 == es[holder].sha256 and es[dup].frames == es[holder].frames
    for name, data in good:
        check_good_entry(es[holder if name == first_name else name], data, root)
        assert listed[name]["category"] == name.split("/")[0]
    for name, _ in corrupt_sources():
        assert es[name].status == "error" and es[name].error.startswith("line "), es[name]
        assert "Traceback" not in es[name].error and listed[name]["error"] == es[name].error
    holders = [e.sha256 for e in es.values() if e.status in ("ok", "error") and e.frames]
    assert len(holders) == len(set(holders)) == len(good), "a good file indexed twice or not at all"
    assert not any(".part" in p for p in es)
    assert {name: sha(root / name) for name in plan} == before, "an original changed"
    html = (root / "index.html").read_text()
    assert all(Path(name).name.replace("&", "&amp;") in html for name in plan)
    assert len(d.text().splitlines()) >= 50  # one log line per ingest (and a few more)
    assert d.stop() == 0 and not archive.daemon_running(root)


def test_kill_9_during_an_ingest_then_restart_catches_up(tmp_path, daemons):
    root = tmp_path / "archive"
    (root / "clips").mkdir(parents=True)
    d = daemons(root, "--no-thumbnails")
    first = real_sources()[-20:-15]  # mid-sized clips: each ingest takes a moment
    for name, data in first:
        (root / "clips" / Path(name).name).write_bytes(data)

    def busy():
        es = entries(root)
        return any(e.status == "pending" for e in es.values()) and any(e.status in FINAL for e in es.values())

    wait_for(busy, 40, d.text, interval=0.005)
    d.proc.kill()
    d.proc.wait()
    check_consistent(root)
    assert not archive.daemon_running(root)
    late = [("late/a.bvh", sample_files()[0].read_bytes()), ("late/b.bvh", corrupt_sources()[2][1])]
    for name, data in late:  # dropped while the daemon is down
        (root / name).parent.mkdir(exist_ok=True)
        (root / name).write_bytes(data)
    (root / "clips" / Path(first[0][0]).name).unlink()  # and one removed while down
    expected = {"clips/" + Path(n).name for n, _ in first[1:]} | {n for n, _ in late}

    d2 = daemons(root, "--no-thumbnails")
    assert archive.daemon_pid(root) == d2.proc.pid
    wait_for(lambda: settled(root, expected), 60, d2.text)
    check_consistent(root)
    es = entries(root)
    for name, data in first[1:]:
        check_good_entry(es["clips/" + Path(name).name], data, root)
    assert es["late/b.bvh"].status == "error"
    assert d2.stop(signal.SIGINT) == 0


def _clips_at_rest(root: Path, n: int) -> set[str]:
    """n small clips (60 frames, each its own content) last changed two hours ago."""
    m = engine.load_bvh(sample_files()[0]).slice(0, 60)
    (root / "many").mkdir(parents=True)
    when = time.time() - 7200
    for i in range(n):
        p = root / "many" / f"{i:02d}.bvh"
        engine.save_bvh(m.replace(root=m.root + [0.01 * i, 0, 0]), p)
        os.utime(p, (when, when))
    return {f"many/{i:02d}.bvh" for i in range(n)}


def test_files_at_rest_go_in_at_once_in_once_mode_and_at_start_up(tmp_path, daemons):
    """A file unchanged for longer than the quiet period is stable already: with an hour's quiet
    period, --once (through the pool) and a starting daemon's scan still ingest them all now."""
    root = tmp_path / "once"
    expected = _clips_at_rest(root, 6)
    once = subprocess.run(
        [sys.executable, "-m", "avatar", "daemon", str(root), "--once", "--quiet", "3600", "--no-thumbnails"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=240,  # generous for a loaded machine, and far below the hour a wait would take
    )
    assert once.returncode == 0, once.stderr
    assert "6 file(s) checked, 0 with errors" in once.stderr
    assert settled(root, expected) and {e.status for e in entries(root).values()} == {"ok"}
    check_consistent(root)
    live = tmp_path / "live"
    expected = _clips_at_rest(live, 6)
    d = daemons(live, "--quiet", "3600", "--no-thumbnails")
    wait_for(lambda: settled(live, expected), 240, d.text)
    assert d.stop() == 0


def test_a_second_daemon_refuses_and_once_mode_indexes_files_dropped_while_stopped(tmp_path, daemons):
    root = tmp_path / "archive"
    (root / "walk").mkdir(parents=True)
    src = sample_files()[0]
    shutil.copy(src, root / "walk" / "a.bvh")
    (root / "top.bvh").write_bytes(b"HIERARCHY\n")
    once = subprocess.run(
        [sys.executable, "-m", "avatar", "daemon", str(root), "--once", "--quiet", "0.05"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert once.returncode == 0, once.stderr
    es = entries(root)
    assert es["walk/a.bvh"].status == "ok" and es["top.bvh"].status == "error"
    assert es["top.bvh"].category == archive.UNCATEGORIZED and (root / "index.html").is_file()
    assert not archive.daemon_running(root)
    # the thumbnail hook: a PNG on the page, or (no renderer here) a logged reason; never a failed ingest
    thumb = es["walk/a.bvh"].thumbnail_path
    if thumb is not None:
        assert (root / thumb).read_bytes()[:4] == b"\x89PNG" and thumb in (root / "index.html").read_text()
    else:
        assert "no thumbnail for walk/a.bvh" in once.stderr, once.stderr

    d = daemons(root)
    second = subprocess.run(
        [sys.executable, "-m", "avatar", "daemon", str(root)], cwd=ROOT, capture_output=True, text=True, timeout=30
    )
    assert second.returncode == 1 and str(d.proc.pid) in second.stderr
    assert d.stop() == 0
    shutil.copy(sample_files()[1], root / "walk" / "b.bvh")  # dropped while stopped
    (root / "top.bvh").unlink()
    d = daemons(root)
    wait_for(lambda: settled(root, {"walk/a.bvh", "walk/b.bvh"}), 40, d.text)
    wait_for(
        lambda: (
            "walk/b.bvh" in (root / "index.html").read_text() and "top.bvh" not in (root / "index.html").read_text()
        ),
        5,
        d.text,
    )
