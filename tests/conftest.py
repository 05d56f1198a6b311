"""Shared test paths. Tests that need ../shared skip cleanly when it is absent.

Tests never read the live archive/: a user may have dropped files there, as the README invites.
SAMPLE_ARCHIVE is a pristine copy of the bundled sample, made once per test session.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
FIXTURES = DATA / "corpus"  # redistributable copies, always present
SHARED = Path(os.environ.get("AVATAR_SHARED", ROOT.parent / "shared"))
CORPUS = SHARED / "corpus"
LIVE_ARCHIVE = ROOT / "archive"  # the user's: tests never read it, only pristine_sample does
SAMPLE_METADATA = ("SHA256SUMS", "SOURCES.tsv", "ATTRIBUTION.txt")


class SampleError(RuntimeError):
    """The bundled sample cannot be copied as the repository holds it."""


def _tracked_content(archive: Path, rel: str) -> bytes:
    """The repository's own bytes of archive/REL: the file, unless it was edited; then git's copy."""
    data = (archive / rel).read_bytes() if (archive / rel).is_file() else None
    return data if data is not None else _from_git(archive, rel)


def _from_git(archive: Path, rel: str) -> bytes:
    r = subprocess.run(
        ["git", "show", f"HEAD:./{archive.name}/{rel}"], cwd=archive.parent, capture_output=True, timeout=60
    )
    if r.returncode != 0:
        raise SampleError(f"{archive / rel}: the bundled sample file is missing or changed and git cannot restore it")
    return r.stdout


def pristine_sample(archive: Path, dest: Path) -> Path:
    """Copy to DEST only what the repository ships in ARCHIVE: the files SHA256SUMS lists, each checked
    against its hash (from git's HEAD when the working copy was changed), and the sample's metadata.
    Whatever else is there (the user's own clips, truncated files, .avatar/, index.html) stays out."""
    sums = archive / "SHA256SUMS"
    listed = [ln.split(None, 1) for ln in sums.read_text(encoding="utf-8").splitlines() if ln.strip()]
    tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=dest.parent))
    try:
        for digest, rel in listed:
            rel = rel.strip().lstrip("*")
            data = _tracked_content(archive, rel)
            if hashlib.sha256(data).hexdigest() != digest:
                data = _from_git(archive, rel)
                if hashlib.sha256(data).hexdigest() != digest:
                    raise SampleError(f"{archive / rel}: does not match archive/SHA256SUMS")
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_bytes(data)
        for name in SAMPLE_METADATA:
            (tmp / name).write_bytes(_tracked_content(archive, name))
        os.rename(tmp, dest)  # whole or not at all
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dest


def _session_sample() -> Path:
    """The session's copy: made by the first process that imports this (pytest, or its xdist controller)
    and named in the environment, which xdist's workers and the tests' subprocesses inherit."""
    given = os.environ.get("AVATAR_TEST_SAMPLE_ARCHIVE")
    if given and (Path(given) / "SHA256SUMS").is_file():
        return Path(given)
    base = Path(tempfile.mkdtemp(prefix="avatar-test-sample-"))
    owner = os.getpid()
    atexit.register(lambda: os.getpid() == owner and shutil.rmtree(base, ignore_errors=True))
    sample = pristine_sample(LIVE_ARCHIVE, base / "archive")
    os.environ["AVATAR_TEST_SAMPLE_ARCHIVE"] = str(sample)
    return sample


SAMPLE_ARCHIVE = _session_sample()

# `avatar play/tui --graphics X` remembers X in the user's settings: never the real ones in tests
if "AVATAR_CONFIG_DIR" not in os.environ:
    import tempfile

    os.environ["AVATAR_CONFIG_DIR"] = tempfile.mkdtemp(prefix="avatar-test-config-")


def corpus_files() -> list[Path]:
    """Every BVH in ../shared/corpus, or the committed fixtures when it is absent."""
    base = CORPUS if CORPUS.is_dir() else FIXTURES
    return sorted(base.rglob("*.bvh"))


def corpus_file(rel: str) -> Path:
    """A file of the corpus by its relative path: the shared copy, else the fixture, else skip."""
    for base in (CORPUS, FIXTURES):
        p = base / rel
        if p.is_file():
            return p
    pytest.skip(f"{rel} needs ../shared/corpus (not redistributable, so not in tests/data)")


def sample_files() -> list[Path]:
    return sorted(p for p in SAMPLE_ARCHIVE.rglob("*.bvh") if ".avatar" not in p.parts)
