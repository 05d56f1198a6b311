"""Bad invocations of every command: one clear line, the right exit status, no traceback,
and nothing an input was changed by. Real files, real `avatar` processes.

Each row: an id, the arguments (``{name}`` is a file of the `work` fixture), the exit status
(1: the run failed; 2: the command was given wrongly), words the message must hold, and
words it must not (library advice, temporary names, Python argument syntax).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import CORPUS, SAMPLE_ARCHIVE
from pty_support import run_on_a_terminal

ROOT = Path(__file__).resolve().parents[1]
NEVER = ("Traceback", "allow_pickle", ".part", ".tmp", "partial", "Errno", "skeleton='", "char 0")


def avatar(*args, cwd, env=None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **(env or {})},
        **kw,
    )


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """A folder of real inputs: clips, a database, path files, an archive, and junk."""
    d = tmp_path_factory.mktemp("cli")
    shutil.copy(SAMPLE_ARCHIVE / "run" / "run_09_01.bvh", d / "clip.bvh")
    shutil.copy(SAMPLE_ARCHIVE / "run" / "run_09_11.bvh", d / "clip2.bvh")
    (d / "notes.bvh").write_text("these are my notes, not motion capture\n")
    (d / "notes.avdb").write_text("not a database either\n")
    (d / "one.json").write_text(json.dumps([[0, 0]]))
    (d / "path.json").write_text(json.dumps([[0, 0], [2, 0], [2, 2]]))
    (d / "archive" / "walk").mkdir(parents=True)
    shutil.copy(SAMPLE_ARCHIVE / "run" / "run_09_01.bvh", d / "archive" / "walk" / "a.bvh")
    (d / "out").mkdir()
    r = avatar("db", "create", "db.avdb", "--base", "clip.bvh", "clip2.bvh", "--quiet", cwd=d)
    assert r.returncode == 0, r.stderr
    return d


def _digests(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir()) if p.is_file()}


U, F = 2, 1  # bad usage, failed run
CASES = [
    # inspect
    ("inspect-missing", ["inspect", "nope.bvh"], F, ["avatar inspect", "nope.bvh", "No such file"]),
    ("inspect-folder", ["inspect", "out"], F, ["avatar inspect", "out", "directory"]),
    ("inspect-not-bvh", ["inspect", "notes.bvh"], F, ["notes.bvh:1", "HIERARCHY"]),
    ("inspect-no-file", ["inspect"], U, ["avatar inspect", "required", "--help"]),
    # convert
    ("convert-over-input", ["convert", "clip.bvh", "clip.bvh"], U, ["clip.bvh", "also an input"]),
    ("convert-over-input-dot", ["convert", "clip.bvh", "./out/../clip.bvh"], U, ["also an input"]),
    ("convert-npz-over-bvh", ["convert", "clip.bvh", "x.npz", "--npz"], U, ["x.npz", "same file"]),
    ("convert-into-over-input", ["convert", "clip.bvh", "--into", "."], U, ["clip.bvh", "also an input"]),
    ("convert-missing-folder", ["convert", "clip.bvh", "missing/x.bvh"], F, ["cannot write missing/x.bvh", "mkdir"]),
    ("convert-fps-huge", ["convert", "clip.bvh", "x.bvh", "--fps", "1e9"], U, ["--fps", "1000", "1e9"]),
    ("convert-fps-nan", ["convert", "clip.bvh", "x.bvh", "--fps", "nan"], U, ["--fps", "frame rate"]),
    ("convert-fps-zero", ["convert", "clip.bvh", "x.bvh", "--fps", "0"], U, ["--fps", "above 0"]),
    ("convert-one-arg", ["convert", "clip.bvh"], U, ["IN.bvh OUT.bvh", "--into"]),
    ("convert-into-missing", ["convert", "clip.bvh", "clip2.bvh", "--into", "nowhere"], U, ["--into nowhere", "mkdir"]),
    ("convert-skeleton", ["convert", "clip.bvh", "x.bvh", "--skeleton", "octopus"], F, ["octopus"]),
    ("convert-not-bvh", ["convert", "notes.bvh", "x.bvh"], F, ["notes.bvh:1"]),
    ("convert-to-folder", ["convert", "clip.bvh", "out"], F, ["cannot write out", "folder"]),
    # render
    (
        "render-missing-folder-png",
        ["render", "clip.bvh", "-o", "no/dir/x.png"],
        F,
        ["cannot write no/dir/x.png", "mkdir"],
    ),
    (
        "render-missing-folder-gif",
        ["render", "clip.bvh", "-o", "no/dir/x.gif"],
        F,
        ["cannot write no/dir/x.gif", "mkdir"],
    ),
    ("render-size-huge", ["render", "clip.bvh", "-o", "x.png", "--size", "99999x99999"], U, ["--size", "99999"]),
    ("render-size-word", ["render", "clip.bvh", "-o", "x.png", "--size", "big"], U, ["--size", "320x240"]),
    ("render-fov-zero", ["render", "clip.bvh", "-o", "x.png", "--camera", "fov=0"], U, ["--camera", "field of view"]),
    ("render-yaw-nan", ["render", "clip.bvh", "-o", "x.png", "--camera", "yaw=nan"], U, ["--camera", "yaw", "nan"]),
    ("render-camera-key", ["render", "clip.bvh", "-o", "x.png", "--camera", "zoom=2"], U, ["unknown camera setting"]),
    ("render-stride-huge", ["render", "clip.bvh", "-o", "x.gif", "--stride", str(10**12)], U, ["--stride", "100000"]),
    ("render-mpu-zero", ["render", "clip.bvh", "-o", "x.png", "--metres-per-unit", "0"], U, ["--metres-per-unit"]),
    ("render-mpu-inf", ["render", "clip.bvh", "-o", "x.png", "--metres-per-unit", "inf"], U, ["--metres-per-unit"]),
    ("render-frames-word", ["render", "clip.bvh", "-o", "x.png", "--frames", "abc"], U, ["--frames", "0:300"]),
    ("render-frames-empty", ["render", "clip.bvh", "-o", "x.gif", "--frames", "5000:"], U, ["--frames", "no frames"]),
    ("render-kind", ["render", "clip.bvh", "-o", "x.jpg"], U, ["-o x.jpg", ".png or .gif"]),
    # synth
    ("synth-start-huge", ["synth", "db.avdb", "--start", "99999", "-o", "s.bvh"], U, ["--start 99999", "frames 0 to"]),
    ("synth-start-negative", ["synth", "db.avdb", "--start", "-1", "-o", "s.bvh"], U, ["--start", "at least 0"]),
    ("synth-over-db", ["synth", "db.avdb", "-o", "db.avdb"], U, ["-o db.avdb", "also an input"]),
    ("synth-frames-zero", ["synth", "db.avdb", "--frames", "0", "-o", "s.bvh"], U, ["--frames", "from 1"]),
    ("synth-frames-huge", ["synth", "db.avdb", "--frames", "3000000", "-o", "s.bvh"], U, ["--frames"]),
    ("synth-seed-negative", ["synth", "db.avdb", "--seed", "-3", "-o", "s.bvh"], U, ["--seed"]),
    ("synth-steer-empty", ["synth", "db.avdb", "--steer", "", "-o", "s.bvh"], U, ["--steer", "0:0,4:90"]),
    ("synth-steer-nan", ["synth", "db.avdb", "--steer", "nan:0", "-o", "s.bvh"], U, ["--steer", "nan"]),
    ("synth-steer-heading", ["synth", "db.avdb", "--steer", "0:north", "-o", "s.bvh"], U, ["--steer", "heading"]),
    ("synth-speed-zero", ["synth", "db.avdb", "--steer", "0:0", "--speed", "0", "-o", "s.bvh"], U, ["--speed"]),
    (
        "synth-follow-not-json",
        ["synth", "db.avdb", "--follow", "notes.bvh", "-o", "s.bvh"],
        F,
        ["notes.bvh", "not JSON", "[x, z]"],
    ),
    (
        "synth-follow-one-point",
        ["synth", "db.avdb", "--follow", "one.json", "-o", "s.bvh"],
        U,
        ["one.json", "two different points"],
    ),
    ("synth-follow-missing", ["synth", "db.avdb", "--follow", "nope.json", "-o", "s.bvh"], F, ["nope.json"]),
    ("synth-follow-over", ["synth", "db.avdb", "--follow", "path.json", "-o", "path.json"], U, ["also an input"]),
    ("synth-not-db", ["synth", "notes.avdb", "-o", "s.bvh"], F, ["notes.avdb", "not an avatar motion database"]),
    ("experiment-no-output", ["experiment", str(SAMPLE_ARCHIVE / "walk")], U, ["--output"]),
    ("experiment-missing", ["experiment", "nope/", "-o", "rep"], U, ["nope/", "no such file or folder"]),
    (
        "experiment-sweep-word",
        ["experiment", str(SAMPLE_ARCHIVE / "walk"), "--sweep", "threshold=abc", "-o", "rep"],
        U,
        ["--sweep", "threshold=abc"],
    ),
    (
        "experiment-sweep-key",
        ["experiment", str(SAMPLE_ARCHIVE / "walk"), "--sweep", "colour=1,2", "-o", "rep"],
        U,
        ["--sweep", "unknown setting"],
    ),
    ("synth-missing-db", ["synth", "nope.avdb", "-o", "s.bvh"], F, ["nope.avdb"]),
    ("synth-no-output", ["synth", "db.avdb"], U, ["-o/--output", "required"]),
    # db
    (
        "db-info-not-db",
        ["db", "info", "notes.bvh"],
        F,
        ["avatar db info", "notes.bvh", "not an avatar motion database"],
    ),
    ("db-info-missing", ["db", "info", "nope.avdb"], F, ["nope.avdb"]),
    ("db-create-over-base", ["db", "create", "clip.bvh", "--base", "clip.bvh"], U, ["clip.bvh", "also an input"]),
    (
        "db-create-weight",
        ["db", "create", "d.avdb", "--base", "clip.bvh", "--weight", "Nope=1"],
        U,
        ["--weight", "Nope", "LeftUpLeg", "Hips"],
    ),
    (
        "db-create-weight-value",
        ["db", "create", "d.avdb", "--base", "clip.bvh", "--weight", "LeftArm=-1"],
        U,
        ["--weight", "joint weight"],
    ),
    ("db-create-sigma-nan", ["db", "create", "d.avdb", "--base", "clip.bvh", "--sigma", "nan"], U, ["--sigma", "nan"]),
    ("db-create-nu-nan", ["db", "create", "d.avdb", "--base", "clip.bvh", "--nu", "nan"], U, ["--nu"]),
    (
        "db-create-max-per-frame",
        ["db", "create", "d.avdb", "--base", "clip.bvh", "--max-per-frame", "-1"],
        U,
        ["--max-per-frame"],
    ),
    (
        "db-create-threshold",
        ["db", "create", "d.avdb", "--base", "clip.bvh", "--threshold", "1.5"],
        U,
        ["--threshold", "below 1"],
    ),
    ("db-create-prune", ["db", "create", "d.avdb", "--base", "clip.bvh", "--prune", "all"], U, ["--prune", "scc"]),
    (
        "db-create-missing-folder",
        ["db", "create", "no/d.avdb", "--base", "clip.bvh"],
        F,
        ["cannot write no/d.avdb", "mkdir"],
    ),
    ("db-create-bad-base", ["db", "create", "d.avdb", "--base", "notes.bvh"], F, ["notes.bvh:1"]),
    ("db-add-itself", ["db", "add", "db.avdb", "db.avdb"], U, ["db.avdb", "database itself"]),
    ("db-add-not-db", ["db", "add", "notes.avdb", "clip.bvh"], F, ["notes.avdb", "not an avatar motion database"]),
    # daemon, archive, tui
    ("daemon-missing", ["daemon", "archiv", "--once"], F, ["no archive folder archiv", "avatar archive init archiv"]),
    ("daemon-time-limit", ["daemon", "archive", "--once", "--time-limit", "0"], U, ["--time-limit", "above 0"]),
    ("daemon-memory-limit", ["daemon", "archive", "--once", "--memory-limit", "-5"], U, ["--memory-limit"]),
    ("daemon-workers", ["daemon", "archive", "--once", "--workers", "0"], U, ["--workers"]),
    ("daemon-file", ["daemon", "clip.bvh", "--once"], F, ["clip.bvh", "not an archive folder"]),
    ("serve-missing", ["serve", "archiv"], F, ["no archive folder archiv", "avatar archive init archiv"]),
    ("serve-port", ["serve", "archive", "--port", "70000"], U, ["--port", "from 0 to 65535"]),
    ("serve-file", ["serve", "clip.bvh"], F, ["clip.bvh", "not an archive folder"]),
    ("archive-ls-missing", ["archive", "ls", "archiv"], F, ["no archive folder archiv", "archive init"]),
    ("archive-init-file", ["archive", "init", "clip.bvh"], F, ["clip.bvh", "not a folder"]),
    ("tui-missing", ["tui", "archiv"], F, ["no archive folder archiv", "archive init"]),
    ("tui-fps", ["tui", "archive", "--fps", "0"], U, ["--fps"]),
    ("tui-graphics", ["tui", "archive", "--graphics", "ascii"], U, ["--graphics", "halfblock"]),
    # play, blender-addon, top level
    ("play-fps", ["play", "clip.bvh", "--fps", "nan"], U, ["--fps"]),
    ("play-cells", ["play", "clip.bvh", "--cells", "1x1"], U, ["--cells"]),
    ("play-stats-over-input", ["play", "clip.bvh", "--stats", "clip.bvh"], U, ["--stats clip.bvh", "also an input"]),
    ("play-missing", ["play", "nope.bvh"], F, ["nope.bvh"]),
    ("addon-missing-folder", ["blender-addon", "-o", "no/a.zip"], F, ["cannot write no/a.zip", "mkdir"]),
    ("addon-source", ["blender-addon", "-o", "a.zip", "--source", "out"], U, ["--source out", "add-on"]),
    ("unknown-command", ["fly"], U, ["invalid choice", "fly"]),
]


@pytest.mark.parametrize("argv,code,words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_invocation_is_one_clear_line(work, argv, code, words):
    before = _digests(work)
    r = avatar(*argv, cwd=work)
    text = r.stdout + r.stderr
    assert r.returncode == code, text
    for bad in NEVER:
        assert bad not in text, (bad, text)
    if code:
        message = r.stderr.strip()
        assert "\n" not in message, message  # one line
        assert message.startswith("avatar"), message
        for w in words:
            assert w in message, (w, message)
    changed = {k for k, v in _digests(work).items() if before.get(k) not in (None, v)}
    assert not changed, f"inputs changed: {changed}"  # nothing destructive


def test_the_table_covers_every_command_with_forty_cases():
    assert len(CASES) >= 40
    from avatar.cli import COMMANDS

    covered = {c[1][0] for c in CASES}
    assert {c.replace("_", "-") for c in COMMANDS} <= covered


@pytest.mark.skipif(
    not (CORPUS / "truebones_ganimator" / "Elephant-idle1.bvh").is_file(), reason="needs ../shared/corpus"
)
def test_the_elephant_refusal_names_the_option_as_typed(tmp_path):
    r = avatar("convert", CORPUS / "truebones_ganimator" / "Elephant-idle1.bvh", tmp_path / "e.bvh", cwd=tmp_path)
    assert r.returncode == 1 and "--skeleton quadruped" in r.stderr and "skeleton='" not in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "e.bvh").exists()


def test_a_bug_still_shows_its_traceback_under_a_request_to_report_it(capsys):
    from argparse import Namespace

    from avatar.cli import REPORT, run_command

    def broken(args):
        return {}["no such key"]  # a bug, not a user's mistake

    assert run_command(Namespace(command="inspect", run=broken)) == 1
    err = capsys.readouterr().err
    assert err.startswith(REPORT) and "Traceback" in err and "KeyError" in err


def test_outputs_are_replaced_whole_and_failed_writes_leave_nothing(work, tmp_path):
    out = tmp_path / "x.bvh"
    out.write_text("an older file\n")
    r = avatar("convert", "clip.bvh", out, cwd=work)
    assert r.returncode == 0 and r.stdout.startswith("clip.bvh -> ") and "71 joints" in r.stdout, r.stderr
    import engine

    assert engine.load_bvh(out).num_joints == 71
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.bvh"]  # no temporary left beside it
    r = avatar("convert", "notes.bvh", out, cwd=work)  # fails: the older output stays as it was
    assert r.returncode == 1 and engine.load_bvh(out).num_joints == 71
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.bvh"]


def test_archive_init_starts_an_archive_that_daemon_and_ls_accept(tmp_path):
    root = tmp_path / "new" / "archive"
    r = avatar("archive", "init", root, cwd=tmp_path)
    assert r.returncode == 0 and "started an archive" in r.stdout, r.stderr
    r = avatar("archive", "ls", root, "--json", cwd=tmp_path)
    assert r.returncode == 0 and json.loads(r.stdout) == []
    r = avatar("archive", "init", root, cwd=tmp_path)
    assert r.returncode == 0 and "already an archive" in r.stdout


def test_converting_many_files_shows_a_progress_bar_on_a_terminal_only(work, tmp_path):
    into = tmp_path / "into"
    into.mkdir()
    code, _, tty = run_on_a_terminal(["convert", "clip.bvh", "clip2.bvh", "--into", into], work)
    assert code == 0 and "━" in tty and "2/2" in tty and "converted 2 of 2 files" in tty, tty  # rich's bar
    code, _, tty = run_on_a_terminal(["convert", "clip.bvh", "clip2.bvh", "--into", into, "--quiet"], work)
    assert code == 0 and "━" not in tty and "\x1b[" not in tty and "converted 2 of 2 files" in tty, tty
    r = avatar("convert", "clip.bvh", "clip2.bvh", "--into", into, cwd=work)  # not a terminal: no bar
    assert r.returncode == 0 and "\x1b" not in r.stderr and r.stderr.strip() == f"converted 2 of 2 files into {into}"
    assert len(list(into.glob("*.bvh"))) == 2


def test_an_output_that_does_not_read_back_is_never_put_in_place(tmp_path):
    from avatar.errors import OutputError
    from avatar.outputs import written

    out = tmp_path / "kept.bvh"
    out.write_text("the file as it was\n")

    def check(path):
        raise ValueError(f"{path}: not what was meant")

    with pytest.raises(OutputError) as err, written(out, check) as tmp:
        tmp.write_text("garbage\n")
    message = str(err.value)
    assert message.startswith(f"cannot write {out}") and "partial" not in message and str(tmp) not in message
    assert out.read_text() == "the file as it was\n" and sorted(p.name for p in tmp_path.iterdir()) == ["kept.bvh"]
