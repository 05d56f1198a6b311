"""daemon/stability.py and the HTML debouncer, driven by an injected clock; candidate names."""

from __future__ import annotations

import pytest

from daemon import html, ingest, stability


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t

    def sleep(self, dt):
        self.t += dt


def test_a_file_settles_only_after_a_quiet_period_without_changes(tmp_path):
    clock = Clock()
    f = tmp_path / "a.bvh"
    f.write_bytes(b"HIER")
    t = stability.StabilityTracker(quiet=0.5, clock=clock)
    t.touch(str(f))
    clock.t += 0.4
    assert t.pop_settled() == []
    with open(f, "ab") as fh:  # still being written: the quiet period starts again
        fh.write(b"ARCHY\n")
    clock.t += 0.4
    assert t.pop_settled() == []
    assert t.next_deadline() == pytest.approx(clock.t + 0.5)
    clock.t += 0.49
    assert t.pop_settled() == []
    clock.t += 0.02
    assert t.pop_settled() == [str(f)]
    assert len(t) == 0 and t.next_deadline() is None


def test_a_vanished_file_settles_too_so_its_entry_can_go(tmp_path):
    clock = Clock()
    f = tmp_path / "a.bvh"
    f.write_bytes(b"x")
    t = stability.StabilityTracker(quiet=0.1, clock=clock)
    t.touch(str(f))
    f.unlink()
    clock.t += 0.2
    assert t.pop_settled() == []  # the change (gone) restarts the period
    clock.t += 0.2
    assert t.pop_settled() == [str(f)]


def test_wait_until_stable_with_a_fake_clock(tmp_path):
    clock = Clock()
    f = tmp_path / "a.bvh"
    f.write_bytes(b"abc")
    sig = stability.wait_until_stable(str(f), quiet=1.0, clock=clock, sleep=clock.sleep)
    assert sig == stability.Signature(3, f.stat().st_mtime_ns)
    assert clock.t >= 101.0
    assert stability.wait_until_stable(str(tmp_path / "none.bvh"), quiet=0.1, clock=clock, sleep=clock.sleep) is None


def test_debouncer_waits_for_a_pause_but_not_forever():
    clock = Clock()
    d = html.Debouncer(quiet=0.1, longest=1.0, clock=clock)
    assert not d.due()
    for _ in range(12):  # a burst of changes every 0.09 s
        d.changed()
        clock.t += 0.09
        if d.due():
            break
    assert d.due() and clock.t - 100.0 >= 1.0  # forced by `longest`
    d.done()
    d.changed()
    clock.t += 0.05
    assert not d.due()
    clock.t += 0.06
    assert d.due()


@pytest.mark.parametrize(
    "name, ok",
    [
        (b"walk/a.bvh", True),
        (b"A.BVH", True),
        (b"a.bvh.part", False),
        (b"a.bvh~", False),
        (b".a.bvh", False),
        (b".avatar/converted/x.bvh", False),
        (b"walk/.hidden/a.bvh", False),
        (b"a.txt", False),
        (b"index.html", False),
        (b"\xff\xfe.bvh", True),
    ],
)
def test_candidate_names(name, ok):
    assert ingest.is_candidate(name) is ok


def test_a_file_a_scan_finds_at_rest_is_settled_at_once(tmp_path):
    import os

    clock = Clock()
    wall = 1_800_000_000.0
    old, new = tmp_path / "old.bvh", tmp_path / "new.bvh"
    old.write_bytes(b"HIER")
    new.write_bytes(b"HIER")
    os.utime(old, (wall - 0.6, wall - 0.6))  # unchanged for longer than the quiet period
    os.utime(new, (wall - 0.2, wall - 0.2))  # written a moment ago: it may still be growing
    t = stability.StabilityTracker(quiet=0.5, clock=clock, wall=lambda: wall)
    t.found(str(old))
    t.found(str(new))
    t.found(str(tmp_path / "gone.bvh"))  # an entry whose file was deleted: nothing to wait for
    assert sorted(t.pop_settled()) == [str(tmp_path / "gone.bvh"), str(old)]
    clock.t += 0.49
    assert t.pop_settled() == []
    clock.t += 0.02
    assert t.pop_settled() == [str(new)]
    # an event (not a scan) always waits: the writer may not be done, whatever the mtime says
    t.touch(str(old))
    assert t.pop_settled() == []
