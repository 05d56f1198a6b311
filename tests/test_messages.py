"""What the commands say, in plain words: a confident unit is information, not a warning; an
ASF given where the motion belongs says to give the AMC; a flipping joint says what it means;
`make run` and the README say where the `avatar` command is."""

from __future__ import annotations

import subprocess
import sys

from conftest import ROOT, SAMPLE_ARCHIVE, corpus_file

from engine.graph import database


def _avatar(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=120
    )


def test_a_cmu_file_says_its_unit_as_information(tmp_path):
    r = _avatar("convert", SAMPLE_ARCHIVE / "run" / "run_09_01.bvh", tmp_path / "r.bvh")
    assert r.returncode == 0, r.stderr
    assert "units look like" not in r.stdout + r.stderr
    assert "joints mapped (cmu; units: cmu, 0.05644 m each)" in r.stdout
    assert not [ln for ln in r.stdout.splitlines() if ln.strip().startswith("warning:") and "unit" in ln]


def test_an_asf_given_to_convert_or_inspect_says_to_give_the_amc(tmp_path):
    asf = corpus_file("cmu_asf_amc/01.asf")
    for args in (("convert", asf, tmp_path / "x.bvh"), ("inspect", asf)):
        r = _avatar(*args)
        assert r.returncode == 1 and "Traceback" not in r.stderr
        assert r.stderr.strip().endswith(
            "01.asf: an ASF file is a skeleton and holds no motion: give the motion's .amc file instead "
            "(with --asf 01.asf when this skeleton is not beside it)"
        ), r.stderr
        assert "not a BVH file" not in r.stderr
    assert not (tmp_path / "x.bvh").exists()


def test_a_flipping_joint_says_what_happened_and_what_it_means():
    note = database.flip_note("LeftHandThumb1")
    assert note.startswith("joint LeftHandThumb1 jumps by more than 90 degrees from one frame to the next")
    assert "left out of the frame comparison" in note and "still shows it as captured" in note
    assert "weight 0" not in note


def test_make_run_and_the_readme_say_where_the_avatar_command_is():
    said = subprocess.run(["make", "-n", "run"], cwd=ROOT, capture_output=True, text=True, timeout=60).stdout
    assert "the avatar command is .venv/bin/avatar (or first: . .venv/bin/activate, then just avatar)" in said
    readme = (ROOT / "README.md").read_text()
    first_use = readme.index("\navatar ")  # the first command line a reader is shown to type
    assert "`.venv/bin/avatar`" in readme[:first_use] and "`. .venv/bin/activate`" in readme[:first_use]
