"""Hostile input, end to end: small files that ask for huge work, device files, database bombs,
forged and damaged databases, absurd frame times, degenerate skeletons, broken daemon limits.

Each case is generated here (never committed) and run as a real `avatar` command in a
subprocess under RLIMIT_AS = 2 GB with a 90 s deadline (hostile_support.run_avatar). Each must
end in one clean line on stderr (no traceback) or in a correct result avatar reads back.
"""

from __future__ import annotations

import json
import os
import sqlite3

import hostile_support as hs
import numpy as np
import pytest

import engine

pytestmark = pytest.mark.filterwarnings("ignore::ResourceWarning")


@pytest.fixture(scope="module")
def base_db(tmp_path_factory):
    from engine.graph import avdb, database

    d = tmp_path_factory.mktemp("hostile")
    db = database.create_database([(p.name, engine.load_bvh(p)) for p in hs.XIA])
    avdb.save_database(db, d / "base.avdb")
    return d / "base.avdb"


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("hostile_work")


def _clean(run, *words):
    hs.assert_clean_error(run, *words)
    assert run.peak_rss_mb < 2048


# ---- small BVH files that ask for huge work --------------------------------------------------------
def test_wide_and_long_bvh_is_refused_before_allocating(work):
    f = hs.wide_long_bvh(work / "wide.bvh")
    assert f.stat().st_size < 500_000
    run = hs.run_avatar("inspect", f)
    _clean(run, "wide.bvh", "joints", "MAX_JOINT_FRAMES")
    assert run.peak_rss_mb < 500  # refused from the arithmetic, not after trying


@pytest.mark.parametrize("frame_time", ["86400", "1e308", "1e-320", "4e-7", "0.0", "-1", "nan", "3600.5"])
def test_absurd_frame_times_are_refused_by_the_reader(tmp_path, frame_time):
    with pytest.raises(engine.BvhError, match="Frame Time") as info:
        engine.load_bvh(hs.with_frame_time(tmp_path / "ft.bvh", frame_time))
    assert info.value.line is not None


@pytest.mark.parametrize("command", ["inspect-json", "convert", "db-create", "render", "play", "db-create-strict"])
def test_absurd_frame_times_are_one_line_in_every_command(work, command):
    f = hs.with_frame_time(work / "ft_1e308.bvh", "1e308")
    out = work / f"ft_out_{command}"
    args = {
        "inspect-json": ["inspect", "--json", f],
        "convert": ["convert", f, f"{out}.bvh", "--fps", "30"],
        "db-create": ["db", "create", f"{out}.avdb", "--base", f],
        "render": ["render", f, "-o", f"{out}.gif"],
        "play": ["play", f, "--graphics", "halfblock", "--seconds", "1"],
        "db-create-strict": ["db", "create", f"{out}.avdb", "--base", hs.XIA[0], f, "--strict"],
    }[command]
    _clean(hs.run_avatar(*args), "ft_1e308.bvh", "Frame Time")
    assert not any(work.glob(f"{out.name}*"))


def test_a_file_with_an_absurd_frame_time_is_left_out_of_a_database_by_name(work):
    f = hs.with_frame_time(work / "ft_1e308.bvh", "1e308")
    run = hs.run_avatar("db", "create", work / "two.avdb", "--base", hs.XIA[0], f, "-q")
    assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
    (line,) = run.stderr.splitlines()
    assert line.startswith(f"avatar db create: left out {f}: line ") and "Frame Time 1e308 s is outside" in line
    assert "built from 1 of 2 files" in run.stdout and (work / "two.avdb").is_file()


def test_long_frame_time_resampled_is_refused_by_its_length(work, base_db, tmp_path):
    # one frame an hour is inside the reader's range, but at 30 fps it is 1.5 million frames
    f = hs.with_frame_time(work / "hourly.bvh", "3600")
    _clean(hs.run_avatar("convert", f, tmp_path / "out.bvh", "--fps", "30"), "frames", "AVATAR_MAX")
    _clean(hs.run_avatar("db", "create", tmp_path / "h.avdb", "--base", f), "frames", "AVATAR_MAX")
    db = tmp_path / "add.avdb"
    db.write_bytes(base_db.read_bytes())
    _clean(hs.run_avatar("db", "add", db, f), "frames", "AVATAR_MAX")
    assert db.read_bytes() == base_db.read_bytes()  # the database is untouched


def test_synth_of_a_million_frames_is_refused(base_db, tmp_path):
    _clean(hs.run_avatar("synth", base_db, "--frames", "1000000", "-o", tmp_path / "s.bvh"), "frames", "AVATAR_MAX")
    assert not (tmp_path / "s.bvh").exists()


def test_a_million_point_follow_path_works_in_bounded_memory(base_db, work, tmp_path):
    path = work / "long_path.json"
    if not path.exists():
        hs.long_path(path)
    run = hs.run_avatar("synth", base_db, "--frames", "60", "--follow", path, "-o", tmp_path / "f.bvh")
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.peak_rss_mb < 2048
    assert engine.load_bvh(tmp_path / "f.bvh").num_frames == 60


def test_huge_gif_is_refused_by_its_pixel_budget(tmp_path):
    run = hs.run_avatar("render", hs.WALK, "-o", tmp_path / "big.gif", "--size", "3000x3000")
    _clean(run, "pixels", "AVATAR_MAX_GIF_PIXELS")
    assert not (tmp_path / "big.gif").exists()


def test_a_long_ordinary_file_reads_in_little_memory(tmp_path):
    # the reader asks for the bytes that are there, never for its 1 GiB cap at once
    head, _, rest = hs.WALK.read_text().partition("MOTION")
    lines = rest.strip().split("\n")
    f = tmp_path / "long.bvh"
    f.write_text(head + f"MOTION\nFrames: {14 * 300}\n{lines[1]}\n" + "\n".join(lines[2:] * 300) + "\n")
    run = hs.run_avatar("inspect", "--json", f, address_space=700 << 20)
    assert run.returncode == 0, run.stderr[-2000:]
    assert json.loads(run.stdout)["frames"] == 4200


def test_path_distances_are_exact_without_frames_x_points_work():
    from engine.control.paths import path_distances, path_from_points

    rng = np.random.default_rng(7)
    for n in (2, 3, 40, 2000):
        pts = np.cumsum(rng.normal(size=(n, 2)), axis=0)
        pts[n // 2] *= 40.0  # one very long segment: the slow, exact fallback
        path = path_from_points(pts)
        q = rng.normal(size=(300, 2)) * 10.0
        a, b = path.points[:-1], path.points[1:]
        ab = b - a
        t = np.clip(((q[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
        brute = np.linalg.norm(a + t[..., None] * ab - q[:, None], axis=-1).min(axis=1)
        assert np.allclose(path_distances(path, q), brute, rtol=0, atol=1e-12)


def test_worker_limits_that_fail_everything_are_refused():
    from daemon.worker import Limits
    from engine.limits import LimitError

    for bad in ({"seconds": 0}, {"seconds": float("nan")}, {"seconds": -1}, {"memory_bytes": 0}, {"memory_bytes": -5}):
        with pytest.raises(LimitError):
            Limits(**bad)
    assert Limits(seconds=0.5, memory_bytes=64 << 20).seconds == 0.5


# ---- device files and FIFOs -----------------------------------------------------------------------
@pytest.mark.parametrize("command", ["inspect", "db-info", "follow"])
def test_device_files_and_fifos_are_refused(base_db, tmp_path, command):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for dev in ("/dev/zero", fifo):
        args = {
            "inspect": ["inspect", dev],
            "db-info": ["db", "info", dev],
            "follow": ["synth", base_db, "--frames", "10", "--follow", dev, "-o", tmp_path / "x.bvh"],
        }[command]
        _clean(hs.run_avatar(*args), "regular file")


# ---- degenerate skeletons ---------------------------------------------------------------------------
def test_all_zero_offsets_is_an_error_that_says_so(tmp_path):
    f = hs.zero_offsets(tmp_path / "zero.bvh")
    _clean(hs.run_avatar("convert", f, tmp_path / "zero_out.bvh"), "OFFSET", "zero")
    assert not (tmp_path / "zero_out.bvh").exists()


def test_the_daemon_indexes_a_zero_size_skeleton_as_an_error_that_says_so(tmp_path):
    arch = tmp_path / "arch"
    arch.mkdir()
    hs.zero_offsets(arch / "zero.bvh")
    run = hs.run_avatar("daemon", arch, "--once", "--no-thumbnails")
    assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
    conn = sqlite3.connect(arch / ".avatar" / "index.sqlite")
    status, error, converted = conn.execute("SELECT status, error, converted_path FROM entries").fetchone()
    conn.close()
    assert status == "error" and "OFFSET" in error and "zero" in error and converted is None
    assert not list((arch / ".avatar" / "converted").glob("*.bvh"))


# ---- databases ----------------------------------------------------------------------------------------
def test_inflation_bomb_is_refused_before_inflating(base_db, work):
    bomb = hs.inflate_bomb(base_db, work / "bomb.avdb", gib=5)
    assert bomb.stat().st_size < 30 << 20
    run = hs.run_avatar("db", "info", bomb, "--no-quality")
    _clean(run, "bomb.avdb", "inflates")
    assert run.peak_rss_mb < 500


def test_inflation_bomb_with_a_lying_size_stops_at_the_declared_size(base_db, work):
    run = hs.run_avatar("db", "info", hs.inflate_bomb(base_db, work / "liar.avdb", gib=3, lie=True), "--no-quality")
    _clean(run, "liar.avdb", "rotations")
    assert run.peak_rss_mb < 500


@pytest.mark.parametrize("stored", [False, True])
def test_padded_metadata_is_refused(base_db, work, stored):
    pad = (1 << 20) if stored else (2 << 30)
    f = hs.padded_meta(base_db, work / f"padded_{stored}.avdb", pad=pad, stored=stored)
    _clean(hs.run_avatar("db", "info", f, "--no-quality"), "metadata" if stored else "inflates")


@pytest.mark.parametrize("what", hs.DAMAGES)
def test_damaged_members_give_one_database_error(base_db, tmp_path, what):
    from engine.graph import avdb, database

    f = hs.damaged(base_db, tmp_path / f"{what}.avdb", what)
    with pytest.raises(database.DatabaseError) as info:
        avdb.load_database(f)
    assert str(f) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("what", hs.FORGERIES)
def test_consistent_forgeries_with_values_out_of_range_are_refused(base_db, tmp_path, what):
    from engine.graph import avdb, database

    f = hs.forged(base_db, tmp_path / f"{what}.avdb", what)
    with pytest.raises(database.DatabaseError, match="inconsistent|setting") as info:
        avdb.load_database(f)
    assert str(f) in str(info.value)


def test_damaged_and_forged_databases_are_one_line_in_the_commands(base_db, tmp_path):
    for what in ("npy_header_token", "deep_json", "bare_pickle", "encryption_flag"):
        f = hs.damaged(base_db, tmp_path / f"{what}.avdb", what)
        _clean(hs.run_avatar("db", "info", f, "--no-quality"), f"{what}.avdb")
    f = hs.forged(base_db, tmp_path / "root.avdb", "root_1e300")
    _clean(hs.run_avatar("synth", f, "--frames", "10", "-o", tmp_path / "out.bvh"), "root.avdb", "root position")
    assert not (tmp_path / "out.bvh").exists()


# ---- the archive and the daemon --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "limit", [["--time-limit", "0"], ["--time-limit", "nan"], ["--memory-limit", "0"], ["--memory-limit", "-5"]]
)
def test_daemon_refuses_limits_that_fail_everything(tmp_path, limit):
    (tmp_path / "a").mkdir()
    run = hs.run_avatar("daemon", tmp_path / "a", "--once", "--no-thumbnails", *limit)
    _clean(run, limit[0].lstrip("-").replace("-", " ").split()[0])
    assert not (tmp_path / "a" / ".avatar").exists()


def _entry(arch):
    conn = sqlite3.connect(arch / ".avatar" / "index.sqlite")
    try:
        return conn.execute("SELECT status, error FROM entries").fetchone()
    finally:
        conn.close()


@pytest.mark.parametrize("limit", [{"args": ["--time-limit", "0.001"]}, {"env": {"AVATAR_MAX_JOINT_FRAMES": "10"}}])
def test_a_failure_from_a_limit_is_tried_again_on_the_next_run(tmp_path, limit):
    arch = tmp_path / "arch"
    (arch / "walk").mkdir(parents=True)
    (arch / "walk" / "w.bvh").write_bytes(hs.WALK.read_bytes())
    run = hs.run_avatar("daemon", arch, "--once", "--no-thumbnails", *limit.get("args", ()), env=limit.get("env"))
    assert run.returncode == 0, run.stderr
    status, error = _entry(arch)
    assert status == "error" and error.startswith("limit: ")
    run = hs.run_avatar("daemon", arch, "--once", "--no-thumbnails")
    assert run.returncode == 0 and "1 file(s) checked, 0 with errors" in run.stderr, run.stderr
    assert _entry(arch) == ("ok", None)
    run = hs.run_avatar("daemon", arch, "--once", "--no-thumbnails")
    assert "0 file(s) checked" in run.stderr, run.stderr


def test_a_directory_where_the_index_should_be(tmp_path):
    (tmp_path / "a" / ".avatar" / "index.sqlite").mkdir(parents=True)
    _clean(hs.run_avatar("daemon", tmp_path / "a", "--once", "--no-thumbnails"), "index.sqlite", "directory")
    _clean(hs.run_avatar("archive", "ls", tmp_path / "a"), "index.sqlite", "directory")


def test_a_fifo_in_the_addon_source_does_not_hang(tmp_path):
    import shutil

    src = tmp_path / "avatar_addon"
    shutil.copytree(hs.ROOT / "blender" / "avatar_addon", src, ignore=shutil.ignore_patterns("__pycache__"))
    os.mkfifo(src / "stuck.py")
    run = hs.run_avatar("blender-addon", "--source", src, "-o", tmp_path / "a.zip", timeout=60)
    _clean(run, "stuck.py", "FIFO")
    assert not (tmp_path / "a.zip").exists()
