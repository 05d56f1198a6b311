"""The suite's own copy of the bundled sample: the files the repository ships, whatever the user
dropped into the live archive/ (as the README invites) or left there (.avatar/, index.html)."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from conftest import LIVE_ARCHIVE, ROOT, SAMPLE_ARCHIVE, SAMPLE_METADATA


def shipped() -> dict[str, str]:
    lines = (SAMPLE_ARCHIVE / "SHA256SUMS").read_text(encoding="utf-8").splitlines()
    return {rel: digest for digest, rel in (ln.split(None, 1) for ln in lines if ln.strip())}


def files(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


def test_the_suite_reads_a_copy_holding_only_what_the_repository_ships():
    assert SAMPLE_ARCHIVE.resolve() != LIVE_ARCHIVE.resolve()
    assert not SAMPLE_ARCHIVE.resolve().is_relative_to(ROOT)
    sums = shipped()
    assert len(sums) == 23 and files(SAMPLE_ARCHIVE) == set(sums) | set(SAMPLE_METADATA)
    for rel, digest in sums.items():
        assert hashlib.sha256((SAMPLE_ARCHIVE / rel).read_bytes()).hexdigest() == digest, rel
    # xdist's workers and the tests' subprocesses share the session's one copy
    assert os.environ["AVATAR_TEST_SAMPLE_ARCHIVE"] == str(SAMPLE_ARCHIVE)


def _import_conftest(repo: Path) -> subprocess.CompletedProcess:
    code = (
        "import json, conftest\n"
        "s = conftest.SAMPLE_ARCHIVE\n"
        "print(json.dumps([str(s), sorted(p.relative_to(s).as_posix() for p in s.rglob('*') if p.is_file())]))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "AVATAR_TEST_SAMPLE_ARCHIVE"}
    return subprocess.run(
        [sys.executable, "-c", code], cwd=repo / "tests", env=env, capture_output=True, text=True, timeout=120
    )


def test_files_dropped_into_the_live_archive_stay_out_of_the_copy(tmp_path):
    # a scratch checkout: the suite's conftest beside an archive the user has been using
    repo = tmp_path / "repo"
    shutil.copytree(SAMPLE_ARCHIVE, repo / "archive")
    (repo / "tests").mkdir()
    shutil.copy(ROOT / "tests" / "conftest.py", repo / "tests")
    walk = repo / "archive" / "walk"
    text = (walk / "walk_02_01.bvh").read_bytes()
    (walk / "my_truncated.bvh").write_bytes(text[: len(text) // 3])
    shutil.copy(walk / "walk_07_01.bvh", walk / "walk_07_01 copy.bvh")
    (repo / "archive" / ".avatar").mkdir()
    (repo / "archive" / ".avatar" / "index.sqlite").write_bytes(b"the daemon's")
    (repo / "archive" / "index.html").write_text("<html></html>")
    r = _import_conftest(repo)
    assert r.returncode == 0, r.stderr
    copy, listed = json.loads(r.stdout)
    assert set(listed) == set(shipped()) | set(SAMPLE_METADATA)
    assert not Path(copy).exists()  # removed when the session that made it ends
    assert (walk / "my_truncated.bvh").is_file()  # the user's files are left as they were


def test_a_changed_sample_file_is_refused_by_name_when_git_cannot_restore_it(tmp_path):
    repo = tmp_path / "repo"  # not a git checkout: nothing to restore the original from
    shutil.copytree(SAMPLE_ARCHIVE, repo / "archive")
    (repo / "tests").mkdir()
    shutil.copy(ROOT / "tests" / "conftest.py", repo / "tests")
    with open(repo / "archive" / "run" / "run_09_01.bvh", "ab") as fh:
        fh.write(b"0 0 0\n")
    r = _import_conftest(repo)
    assert r.returncode != 0
    assert "run/run_09_01.bvh: the bundled sample file is missing or changed and git cannot restore it" in r.stderr


def test_a_changed_sample_file_is_copied_as_git_holds_it(tmp_path):
    repo = tmp_path / "repo"
    shutil.copytree(SAMPLE_ARCHIVE, repo / "archive")
    (repo / "tests").mkdir()
    shutil.copy(ROOT / "tests" / "conftest.py", repo / "tests")
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(repo)]
    for args in (["init", "-q"], ["add", "archive"], ["commit", "-q", "-m", "sample"]):
        subprocess.run([*git, *args], check=True, capture_output=True)
    with open(repo / "archive" / "run" / "run_09_01.bvh", "ab") as fh:
        fh.write(b"0 0 0\n")
    r = _import_conftest(repo)
    assert r.returncode == 0, r.stderr
    assert set(json.loads(r.stdout)[1]) == set(shipped()) | set(SAMPLE_METADATA)
