"""Labels on frames (engine.labels): categories, sidecars, the .avdb, db info, the daemon's index;
bridges between strongly connected components (engine.synthesis.bridges)."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil

import numpy as np
import pytest

import engine
from avatar.cli import main
from daemon import ingest
from engine import archive, labels
from engine.graph import avdb, database
from engine.synthesis import bridges, walk
from tests.conftest import DATA, SAMPLE_ARCHIVE

OLD = DATA / "before_labels.avdb"  # written by avatar at 1997cd5 (format 1), from walk_02_01 and run_09_01


def small_archive(tmp_path, sidecar: str | None = None):
    """A copy of two sample clips in walk/ and jump/; a sidecar on the jump clip when given."""
    for rel in ("walk/walk_02_01.bvh", "jump/jump_balance_02_04.bvh"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLE_ARCHIVE / rel, tmp_path / rel)
    if sidecar is not None:
        (tmp_path / "jump" / "jump_balance_02_04.labels.csv").write_text(sidecar)
    return tmp_path


SIDECAR = "start,end,label\n0,200,stand\n160,400,hop\n"


def test_a_sidecar_reads_its_ranges_and_refuses_what_it_cannot_use(tmp_path):
    r = labels.parse_sidecar(SIDECAR + "\n", "x.labels.csv")
    assert r == (labels.LabelRange(0, 200, "stand"), labels.LabelRange(160, 400, "hop"))
    for text, said in [
        ("begin,end,label\n0,1,a\n", "x.labels.csv:1: the first line must be the header"),
        ("start,end,label\n0,1\n", "x.labels.csv:2: write three values"),
        ("start,end,label\n5,5,a\n", "x.labels.csv:2: a range needs 0 <= start < end"),
        ("start,end,label\n0,a,b\n", "x.labels.csv:2: start and end are whole frame numbers"),
        ("start,end,label\n0,4,<b>x</b>\n", "x.labels.csv:2: label '<b>x</b>' is not a name"),
    ]:
        with pytest.raises(labels.LabelError, match=said):
            labels.parse_sidecar(text, "x.labels.csv")
    assert labels.sidecar_path("a/walk_1.bvh").name == "walk_1.labels.csv"
    assert labels.category("run/run_09_01.bvh#1") == "run" and labels.category("x.bvh") == ""


def test_frames_carry_their_category_and_the_sidecar_ranges_in_the_clips_own_numbering(tmp_path):
    root = small_archive(tmp_path)
    jump = root / "jump" / "jump_balance_02_04.bvh"
    clips = [(str(p.relative_to(root)), engine.load_bvh(p)) for p in (root / "walk/walk_02_01.bvh", jump)]
    ranges = {"jump/jump_balance_02_04.bvh": labels.parse_sidecar(SIDECAR)}
    db = database.create_database(clips, labels=ranges)
    assert db.label_names == ("hop", "jump", "stand", "walk")
    c = db.clip_names.index("jump/jump_balance_02_04.bvh")
    a, b = int(db.starts[c]), int(db.starts[c + 1])
    src = db.source_frames(np.arange(a, b))
    assert src[0] == db.clip_ranges[c, 0] and np.all(np.diff(src) == 4)  # 120 fps read at 30
    np.testing.assert_array_equal(db.label_mask("stand")[a:b], src < 200)
    np.testing.assert_array_equal(db.label_mask("hop")[a:b], (src >= 160) & (src < 400))
    assert db.label_mask("jump")[a:b].all() and not db.label_mask("walk")[a:b].any()
    both = db.label_mask("stand") & db.label_mask("hop")
    assert both.any() and set(db.frame_labels(int(np.flatnonzero(both)[0]))) == {"hop", "jump", "stand"}
    with pytest.raises(database.DatabaseError, match="the database's labels: hop, jump, stand, walk"):
        db.label_mask("swim")
    avdb.save_database(db, tmp_path / "x.avdb")
    back = avdb.load_database(tmp_path / "x.avdb")
    assert back.label_names == db.label_names
    np.testing.assert_array_equal(back.labels, db.labels)
    np.testing.assert_array_equal(
        back.source_frames(np.arange(db.num_frames)), db.source_frames(np.arange(db.num_frames))
    )


def test_a_database_written_before_labels_opens_with_its_folders_as_labels(tmp_path):
    db = avdb.load_database(OLD)
    assert db.label_names == ("run", "walk")
    for c, name in enumerate(db.clip_names):
        a, b = db.starts[c], db.starts[c + 1]
        assert db.label_mask(name.split("/")[0])[a:b].all()
    assert avdb.old_format_note(db) is None  # every clip has a folder
    out = tmp_path / "o.bvh"
    assert main(["synth", str(OLD), "--frames", "40", "-o", str(out)]) == 0
    # a clip without a folder cannot be labelled: one line says how to rebuild
    nameless = dataclasses.replace(db, labels=np.zeros((db.num_frames, 0), bool), label_names=())
    note = avdb.old_format_note(nameless)
    assert note and "rebuild it from the archive with avatar db create" in note and "\n" not in note


def test_db_create_reads_sidecars_and_db_info_shows_the_labels(tmp_path, capsys):
    root = small_archive(tmp_path / "arch", SIDECAR)
    files = [str(root / "walk/walk_02_01.bvh"), str(root / "jump/jump_balance_02_04.bvh")]
    out = tmp_path / "x.avdb"
    assert main(["db", "create", str(out), "--base", *files, "--quiet"]) == 0
    said = capsys.readouterr().out
    assert "labels: frames in the graph" in said and "hop:" in said and "stand:" in said
    assert main(["db", "info", str(out), "--json", "--no-quality"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["labels"]) == {"hop", "jump", "stand", "walk"}
    assert d["labels"]["hop"]["frames"] == 60  # source frames 160..399 at 120 fps: 60 frames at 30
    assert all(0 <= t["frames_in_graph"] <= t["frames"] for t in d["labels"].values())
    (root / "jump" / "jump_balance_02_04.labels.csv").write_text("start,end,label\n0,x,hop\n")
    assert main(["db", "create", str(tmp_path / "y.avdb"), "--base", *files, "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "jump_balance_02_04.labels.csv:2: start and end are whole frame numbers" in err
    assert "Traceback" not in err and not (tmp_path / "y.avdb").exists()


def test_the_daemon_indexes_sidecars_and_refreshes_the_clip_when_one_changes(tmp_path):
    root = small_archive(tmp_path)
    conn = archive.open_index(root)
    for rel in ingest.paths_needing_ingest(root, conn):
        ingest.ingest_file(rel, root, conn=conn, quiet=0)
    clip = b"jump/jump_balance_02_04.bvh"
    before = archive.get_entry(conn, clip)
    assert before is not None and before.status == "ok" and archive.list_sidecars(conn) == {}
    side = root / "jump" / "jump_balance_02_04.labels.csv"
    side.write_text(SIDECAR)
    todo = ingest.paths_needing_ingest(root, conn)
    assert todo == [b"jump/jump_balance_02_04.labels.csv"]
    gen = archive.generation(conn)
    r = ingest.ingest_file(todo[0], root, conn=conn, quiet=0)
    assert r.action == "ok"
    sc = archive.list_sidecars(conn)[todo[0]]
    assert sc.clip_bytes == clip and sc.labels == ((0, 200, "stand"), (160, 400, "hop")) and sc.error is None
    assert archive.generation(conn) > gen and archive.get_entry(conn, clip).updated_at > before.updated_at
    assert ingest.paths_needing_ingest(root, conn) == []
    side.write_text("start,end,label\n3,1,hop\n")
    os.utime(side, ns=(1, 10**18))
    assert ingest.ingest_file(todo[0], root, conn=conn, quiet=0).action == "error"
    assert "a range needs 0 <= start < end" in archive.list_sidecars(conn)[todo[0]].error
    side.unlink()
    assert ingest.paths_needing_ingest(root, conn) == [todo[0]]
    assert ingest.ingest_file(todo[0], root, conn=conn, quiet=0).action == "removed"
    assert archive.list_sidecars(conn) == {}
    conn.close()


@pytest.fixture(scope="module")
def apart():
    """Basketball, a walk, and a dance clip that no transition under the threshold reaches."""
    names = [
        "basketball/dribble_forward_06_02.bvh",
        "basketball/dribble_left_turns_06_10.bvh",
        "dance/dance_arms_high_05_12.bvh",
        "walk/walk_02_01.bvh",
    ]
    return database.create_database([(n, engine.load_bvh(SAMPLE_ARCHIVE / n)) for n in names])


def test_bridges_join_a_category_cut_off_from_the_graph_with_natural_cuts(apart, tmp_path):
    before = database.label_summary(apart)
    assert before["dance"]["frames_in_graph"] == 0
    db = bridges.connect(apart)
    after = database.label_summary(db)
    assert len(db.bridge_src) >= 2
    for name, t in after.items():
        assert t["frames_in_graph"] >= 0.8 * t["frames"], name
    g = db.graph
    assert db.bridge_set <= set(zip(g.src.tolist(), g.dst.tolist(), strict=True))
    q = bridges.bridge_quality(db)
    assert q["bridges"] == len(db.bridge_src)
    assert q["cut_jump_p99"] <= db.settings.bridge_quality * q["natural_velocity_jump_p99"]
    # the bridges are looser than the threshold: no transition kept there has their distance
    dmax = -db.sigma * np.log(db.settings.threshold)
    assert (db.bridge_dist > dmax).any()
    # a walk through a bridge blends longer; the blend window says so
    i, j = int(db.bridge_src[0]), int(db.bridge_dst[0])
    path = np.concatenate((np.arange(i - 5, i + 1), np.arange(j, j + 40)))
    win = walk.blend_window(db, path)
    assert win.sum() == walk.bridge_frames(db) > walk._blend_frames(db)
    avdb.save_database(db, tmp_path / "b.avdb")
    back = avdb.load_database(tmp_path / "b.avdb")
    assert back.bridge_set == db.bridge_set and int(back.graph.alive.sum()) == int(g.alive.sum())
    # adding clips drops the bridges (the graph changes); connect finds them again
    grown = database.add_clips(back, [("walk/walk_02_02.bvh", engine.load_bvh(SAMPLE_ARCHIVE / "walk/walk_02_02.bvh"))])
    assert len(grown.bridge_src) == 0 and len(bridges.connect(grown).bridge_src) >= 2


def test_no_bridges_when_the_setting_is_off(apart):
    off = dataclasses.replace(apart, settings=dataclasses.replace(apart.settings, bridges=False))
    assert bridges.connect(off) is off
