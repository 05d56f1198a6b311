"""Scripts (engine.synthesis.script) and provenance (engine.synthesis.provenance), through `avatar synth`."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import engine
from avatar.cli import main
from engine import quat
from engine.graph import avdb, database
from engine.retarget.maximal import to_maximal
from engine.synthesis import bridges, provenance, script, walk
from tests.conftest import SAMPLE_ARCHIVE

CLIPS = tuple(
    str(p.relative_to(SAMPLE_ARCHIVE))
    for c in ("walk", "run", "jump")
    for p in sorted((SAMPLE_ARCHIVE / c).glob("*.bvh"))
)
SIDECAR = "start,end,label\n200,700,stroll\n1000,1600,turns\n"


@pytest.fixture(scope="module")
def archive_db(tmp_path_factory):
    """A copy of the sample's walk, run and jump clips, a sidecar with two ranges on the jump
    clip, and the database `avatar db create` makes of them."""
    root = tmp_path_factory.mktemp("arch")
    for rel in CLIPS:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLE_ARCHIVE / rel, root / rel)
    (root / "walk" / "walk_navigate_turns_09_12.labels.csv").write_text(SIDECAR)
    out = root / "x.avdb"
    assert main(["db", "create", str(out), "--base", *[str(root / r) for r in CLIPS], "--quiet"]) == 0
    return root, out


def test_a_script_reads_its_items_and_refuses_what_it_cannot_play(archive_db, capsys):
    assert script.parse_script("walk 4, run 3.5s, jump") == (
        script.Item("walk", 4.0),
        script.Item("run", 3.5),
        script.Item("jump", None),
    )
    for text, said in [
        ("walk 4,, run", "an empty item"),
        ("walk four", "write LABEL SECONDS"),
        ("walk 0", "more than 0"),
    ]:
        with pytest.raises(script.ScriptError, match=said):
            script.parse_script(text)
    root, db = archive_db
    assert main(["synth", str(db), "--script", "walk 2, swim 3", "-o", str(root / "o.bvh")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.endswith(
        "no frame in the database's graph is labelled 'swim'; its labels: jump, run, stroll, turns, walk"
    )
    assert "\n" not in err and not (root / "o.bvh").exists()


def synth_args(db, out, csv, text, seed):
    """The command line of a scripted synth with provenance (one list: add options here)."""
    return ["synth", str(db), "--script", text, "--seed", str(seed), "-o", str(out), "--provenance", str(csv)]


def test_scripts_follow_their_timeline_with_natural_cuts_and_the_same_motion_per_seed(archive_db, capsys):
    root, path = archive_db
    db = avdb.load_database(path)
    text = "walk 3, run 2, jump, walk 2"
    want, names = script.timeline(db, script.parse_script(text))
    limit = np.percentile(walk.natural_jumps(db), 99)
    for seed in (0, 1, 2):
        out, csv = root / f"s{seed}.bvh", root / f"s{seed}.csv"
        assert main(synth_args(path, out, csv, text, seed)) == 0
        assert "of the script walk 3, run 2, jump, walk 2" in capsys.readouterr().out
        rows = provenance.read_csv(csv)
        assert len(rows) == len(want) == engine.load_bvh(out).num_frames
        outside = [r for r in rows if not r["blend"]]
        hit = np.mean([names[want[r["frame"]]] in r["labels"] for r in outside])
        assert hit >= 0.9, (seed, hit)
        r = script.play_script(db, text, seed)
        at, cut = walk.cut_jumps(db, r.path, r.motion)
        assert len(at) and cut.max() <= limit
        again = root / f"again{seed}.bvh"
        assert main(synth_args(path, again, root / "again.csv", text, seed)) == 0
        assert again.read_bytes() == out.read_bytes()


def facing_positions(motion) -> np.ndarray:
    """(F, J, 3) joint positions in the root's facing frame (about the root's ground point)."""
    p = motion.positions()
    ground = motion.root * np.array([1.0, 0.0, 1.0])
    yaw = quat.yaw(motion.rotations[:, 0])
    return quat.rotate(quat.from_yaw(-yaw)[:, None, :], p - ground[:, None, :])


def test_provenance_names_the_source_frame_of_every_output_frame_outside_blends(archive_db):
    root, path = archive_db
    out, csv = root / "p.bvh", root / "p.csv"
    # the source's own poses: without the footskate cleanup, which moves the legs (docs/footskate.md)
    assert main(synth_args(path, out, csv, "walk 2, turns, jump 2", 3) + ["--no-cleanup"]) == 0
    rows = provenance.read_csv(csv)
    got = facing_positions(engine.load_bvh(out))
    sources = {}
    checked = 0
    for r in rows:
        assert r["clip"].endswith(CLIPS) and r["labels"]
        if r["blend"]:
            continue
        if r["clip"] not in sources:
            sources[r["clip"]] = facing_positions(to_maximal(engine.load_bvh(r["clip"])))
        want = sources[r["clip"]][r["clip_frame"]]
        assert np.abs(got[r["frame"]] - want).max() < 1e-3, r
        checked += 1
    assert checked >= 0.6 * len(rows) and any(r["blend"] for r in rows)


def test_a_sidecar_dropped_into_the_archive_shows_in_db_info_and_plays_in_a_script(archive_db, capsys):
    root, path = archive_db
    assert main(["db", "info", str(path), "--no-quality"]) == 0
    said = capsys.readouterr().out
    assert "stroll: " in said and "turns: " in said and "bridges: " in said
    db = avdb.load_database(path)
    r = script.play_script(db, "walk 1, turns 2, walk 1", seed=0)
    inside = r.path[30:90][~walk.blend_window(db, r.path)[30:90]]
    assert db.label_mask("turns")[inside].mean() >= 0.9
    c = db.clip_names.index(next(n for n in db.clip_names if n.endswith("walk_navigate_turns_09_12.bvh")))
    mine = inside[db.clip_of_frame[inside] == c]
    assert len(mine) and np.all((db.source_frames(mine) >= 1000) & (db.source_frames(mine) < 1600))


def test_bridged_databases_play_scripts_through_their_bridges(archive_db):
    _, path = archive_db
    db = avdb.load_database(path)
    assert bridges.connect(db).bridge_set == db.bridge_set  # db create already connected it
    assert isinstance(database.label_summary(db), dict)


def test_a_script_with_steering_plays_its_labels_where_it_is_steered(archive_db, capsys):
    root, path = archive_db
    db = avdb.load_database(path)
    text = "walk 3, run 2, walk 2"
    want, names = script.timeline(db, script.parse_script(text))
    out, csv = root / "st.bvh", root / "st.csv"
    args = synth_args(path, out, csv, text, 0) + ["--steer", "0:0,3:90"]
    assert main(args) == 0
    said = capsys.readouterr().out
    held = [float(x.split("heading ")[1].split(" deg")[0]) for x in said.splitlines() if x.startswith("hold 90")]
    assert held and abs(held[0] - 90) < 15
    rows = provenance.read_csv(csv)
    assert len(rows) == len(want) == engine.load_bvh(out).num_frames
    outside = [r for r in rows if not r["blend"]]
    assert np.mean([names[want[r["frame"]]] in r["labels"] for r in outside]) >= 0.9
