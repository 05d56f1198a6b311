"""One bad file stops nothing: `db create`, `db add` and `experiment` build from the readable
files, name each one left out with its reason and line, and say how many went in; --strict
refuses instead. `avatar experiment walk` takes a category of the archive it runs in."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from avatar.cli import main
from engine import archive
from engine.graph import avdb
from tests.conftest import SAMPLE_ARCHIVE

CHAIN = (  # reads as BVH, but no biped: the build cannot convert it
    "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "JOINT b\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n}\n"
    "MOTION\nFrames: 3\nFrame Time: 0.033333\n" + "0 0 0 0 0 0 0 0 0\n" * 3
)


@pytest.fixture
def walk(tmp_path, monkeypatch) -> Path:
    """An archive's walk/ folder: three sample walks and a copy of one cut off mid-row, at line 448."""
    monkeypatch.chdir(tmp_path)
    d = tmp_path / "archive" / "walk"
    d.mkdir(parents=True)
    for name in ("walk_02_01.bvh", "walk_02_02.bvh", "walk_07_01.bvh"):
        shutil.copy(SAMPLE_ARCHIVE / "walk" / name, d / name)
    text = (SAMPLE_ARCHIVE / "walk" / "walk_05_01.bvh").read_bytes()
    (d / "walk_cut.bvh").write_bytes(text[:200_000])
    return d


def files(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d.parents[1])) for p in d.glob("*.bvh"))


TRUNCATED = "left out archive/walk/walk_cut.bvh: line 448: motion row is truncated: 74 values"


def test_db_create_builds_from_the_readable_files_and_names_the_truncated_one(walk, capsys):
    assert main(["db", "create", "my.avdb", "--base", *files(walk), "-q"]) == 0
    out, err = capsys.readouterr()
    assert f"avatar db create: {TRUNCATED}" in err and err.count("left out") == 1
    assert "created with 3 files" in out and "  built from 3 of 4 files" in out
    db = avdb.load_database("my.avdb")
    assert sorted(db.clip_names) == [f for f in files(walk) if "cut" not in f]


def test_strict_refuses_and_writes_nothing(walk, capsys):
    assert main(["db", "create", "my.avdb", "--base", *files(walk), "-q", "--strict"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("avatar db create: archive/walk/walk_cut.bvh:448: motion row is truncated")
    assert err.endswith("(--strict: nothing was built)") and len(err.splitlines()) == 1
    assert not Path("my.avdb").exists() and not list(Path().glob(".*partial*"))


def test_a_clip_that_cannot_be_converted_is_left_out_too(walk, capsys):
    (walk / "chain.bvh").write_text(CHAIN)
    assert main(["db", "create", "my.avdb", "--base", *files(walk), "-q"]) == 0
    out, err = capsys.readouterr()
    assert "left out archive/walk/chain.bvh: cannot add this clip: no recognisable biped" in err
    assert TRUNCATED in err and "  built from 3 of 5 files" in out
    assert main(["db", "create", "strict.avdb", "--base", "archive/walk/chain.bvh", *files(walk)[:1], "--strict"]) == 1
    assert "archive/walk/chain.bvh: cannot add this clip: no recognisable biped" in capsys.readouterr().err


def test_db_add_adds_the_readable_files(walk, capsys):
    good = [f for f in files(walk) if "cut" not in f]
    assert main(["db", "create", "my.avdb", "--base", good[0], "-q"]) == 0
    capsys.readouterr()
    assert main(["db", "add", "my.avdb", *good[1:], "archive/walk/walk_cut.bvh", "-q"]) == 0
    out, err = capsys.readouterr()
    assert f"avatar db add: {TRUNCATED}" in err and "added 2 files" in out and "built from 2 of 3 files" in out
    assert len(avdb.load_database("my.avdb").clip_names) == 3
    before = Path("my.avdb").read_bytes()
    assert main(["db", "add", "my.avdb", "archive/walk/walk_cut.bvh", good[0], "--strict", "-q"]) == 1
    assert Path("my.avdb").read_bytes() == before


def test_no_readable_file_fails_and_names_each(walk, capsys):
    (walk / "notes.bvh").write_text("my notes\n")
    assert main(["db", "create", "my.avdb", "--base", "archive/walk/walk_cut.bvh", "archive/walk/notes.bvh"]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith(f"avatar db create: {TRUNCATED}")
    assert err[1].startswith("avatar db create: left out archive/walk/notes.bvh: line 1: ")
    assert err[2] == "avatar db create: none of the 2 files could be read (each is named above); nothing was built"
    assert not Path("my.avdb").exists()


def test_experiment_takes_a_category_inside_an_archive_or_with_archive(walk, tmp_path, monkeypatch, capsys):
    root = walk.parent
    archive.open_index(root).close()  # what `avatar daemon` or `archive init` leaves: an archive
    monkeypatch.chdir(root / "walk")  # inside it, in another category's folder
    (root / "run").mkdir()
    args = ["--walk-frames", "300", "-q", "-o", str(tmp_path / "r")]
    assert main(["experiment", "walk", *args]) == 0
    out, err = capsys.readouterr()
    assert "avatar experiment: left out" in err and "walk_cut.bvh: line 448: motion row is truncated" in err
    assert "avatar experiment: 3 clips, 1 settings" in err and "  built from 3 of 4 files" in out
    res = json.loads((tmp_path / "r" / "results.json").read_text())
    assert len(res["clips"]) == 3 and [Path(n).name for n, _ in res["left_out"]] == ["walk_cut.bvh"]
    assert "walk_cut.bvh: line 448" in (tmp_path / "r" / "index.html").read_text()
    monkeypatch.chdir(tmp_path.parent)  # elsewhere: --archive
    assert main(["experiment", "walk", "--archive", str(root), "--strict", *args]) == 1
    assert "walk_cut.bvh:448: motion row is truncated" in capsys.readouterr().err
    assert main(["experiment", "wlk", "--archive", str(root), *args]) == 2
    err = capsys.readouterr().err
    assert "wlk: no such file, folder or category (the categories of" in err and "run, walk; or give --archive" in err
