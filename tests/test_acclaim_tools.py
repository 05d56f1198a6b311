"""ASF/AMC through the tools: `avatar inspect` / `avatar convert` (real processes) and the
daemon's ingest (real files, real SQLite, real workers)."""

from __future__ import annotations

import os
import subprocess
import sys

from conftest import ROOT, corpus_file
from test_daemon_service import Daemon, entries, wait_for

import engine
from daemon import ingest
from engine import archive

ASF = "cmu_asf_amc/01.asf"
AMC = "cmu_asf_amc/01_01.amc"


def _avatar(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=120
    )


def _short_amc(path, frames=3):
    """The first `frames` frames of CMU's 01_01.amc (a frame is its number and 29 bone lines)."""
    lines = corpus_file(AMC).read_bytes().split(b"\n")
    path.write_bytes(b"\n".join(lines[: 4 + 30 * frames]) + b"\n")
    return path


def test_inspect_and_convert_take_an_amc_with_its_asf(tmp_path):
    r = _avatar("inspect", corpus_file(AMC), "--asf", corpus_file(ASF))
    assert r.returncode == 0, r.stderr
    assert "frames 2751" in r.stdout and "(120 fps)" in r.stdout and "lhumerus" in r.stdout
    out = tmp_path / "01_01.max.bvh"
    r = _avatar("convert", corpus_file(AMC), out, "--asf", corpus_file(ASF), "--report")
    assert r.returncode == 0, r.stderr
    assert "joints mapped (cmu-asf; units: " in r.stdout and "lhumerus -> LeftArm" in r.stdout
    m = engine.load_bvh(out)
    assert m.names[0] == "Hips" and m.num_frames == 2751


def test_the_asf_is_found_by_cmu_naming_or_named_in_the_error(tmp_path):
    amc = _short_amc(tmp_path / "01_01.amc")
    r = _avatar("inspect", amc.name, cwd=tmp_path)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "01_01.amc" in r.stderr and "looked for 01.asf" in r.stderr and "--asf" in r.stderr
    (tmp_path / "01.asf").write_bytes(corpus_file(ASF).read_bytes())
    r = _avatar("inspect", amc.name, "--json", "--amc-fps", "60", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert '"frames": 3' in r.stdout and '"fps": 60.0' in r.stdout


def test_the_daemon_ingests_an_amc_whose_asf_is_beside_it(tmp_path):
    (tmp_path / "walk").mkdir()
    _short_amc(tmp_path / "walk" / "01_01.amc")
    r = ingest.ingest_file(tmp_path / "walk" / "01_01.amc", tmp_path, quiet=0.0)
    assert r.action == "error" and "looked for 01.asf" in r.entry.error, r.entry.error
    (tmp_path / "walk" / "01.asf").write_bytes(corpus_file(ASF).read_bytes())
    conn = archive.open_index(tmp_path)
    assert ingest.paths_needing_ingest(tmp_path, conn) == [b"walk/01_01.amc"]  # the rescan picks it up again
    r = ingest.ingest_file(tmp_path / "walk" / "01_01.amc", tmp_path, quiet=0.0, conn=conn)
    assert r.action == "ok", r.entry.error
    assert (r.entry.frames, r.entry.joints, r.entry.convention) == (3, 31, "cmu-asf")
    converted = engine.load_bvh(tmp_path / r.entry.converted_path)
    assert converted.names[0] == "Hips" and converted.num_frames == 3
    # a broken ASF: the error names it, with its line
    (tmp_path / "walk" / "02.asf").write_text(":bonedata\n  begin\n     name x\n     direction 0 1\n")
    _short_amc(tmp_path / "walk" / "02_01.amc")
    r = ingest.ingest_file(tmp_path / "walk" / "02_01.amc", tmp_path, quiet=0.0)
    assert r.action == "error" and r.entry.error.startswith("02.asf: line 4:"), r.entry.error


def test_a_changed_asf_brings_its_amcs_in_again(tmp_path):
    """The daemon hands every event to ingest_file: for an ASF, the AMCs beside it that name it
    are read again (so a fixed skeleton fixes its motions, without touching them)."""
    (tmp_path / "walk").mkdir()
    _short_amc(tmp_path / "walk" / "01_01.amc")
    _short_amc(tmp_path / "walk" / "01_02.amc", frames=2)
    asf = tmp_path / "walk" / "01.asf"
    asf.write_text(corpus_file(ASF).read_text().replace("direction 0.34202 -0.939693 0  ", "direction 0.34202", 1))
    conn = archive.open_index(tmp_path)
    for name in ("01_01.amc", "01_02.amc"):
        r = ingest.ingest_file(tmp_path / "walk" / name, tmp_path, quiet=0.0, conn=conn)
        assert r.action == "error" and r.entry.error.startswith("01.asf: line "), r.entry.error
    asf.write_bytes(corpus_file(ASF).read_bytes())  # fixed
    r = ingest.ingest_file(asf, tmp_path, quiet=0.0, conn=conn)
    assert r.action == "ok", (r.action, r.entry and r.entry.error)
    assert [archive.get_entry(conn, f"walk/01_0{k}.amc".encode()).status for k in (1, 2)] == ["ok", "ok"]
    assert archive.get_entry(conn, b"walk/01_02.amc").frames == 2
    # nothing left to do for the rescan
    assert ingest.paths_needing_ingest(tmp_path, conn) == []


def test_a_running_daemon_takes_an_amc_then_its_asf(tmp_path):
    """A real `avatar daemon`: an AMC dropped alone is an error naming 01.asf; the ASF dropped
    after it turns the AMC into a converted clip."""
    root = tmp_path / "archive"
    (root / "walk").mkdir(parents=True)
    d = Daemon(root)
    try:
        _short_amc(tmp_path / "01_01.amc")
        os.replace(tmp_path / "01_01.amc", root / "walk" / "01_01.amc")
        wait_for(
            lambda: (
                entries(root).get("walk/01_01.amc", None) is not None
                and entries(root)["walk/01_01.amc"].status == "error"
            ),
            60,
            d.text,
        )
        assert "looked for 01.asf" in entries(root)["walk/01_01.amc"].error
        (tmp_path / "01.asf").write_bytes(corpus_file(ASF).read_bytes())
        os.replace(tmp_path / "01.asf", root / "walk" / "01.asf")
        wait_for(lambda: entries(root)["walk/01_01.amc"].status == "ok", 60, d.text)
        e = entries(root)["walk/01_01.amc"]
        assert e.convention == "cmu-asf" and (root / e.converted_path).is_file()
    finally:
        code = d.stop()
    assert code == 0, d.text()
