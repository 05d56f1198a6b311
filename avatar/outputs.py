"""Writing a command's output files safely.

* `check_outputs(outputs, inputs)` refuses, before any work, an output that is also an
  input (compared by real location, so `./a.bvh`, `a.bvh` and a symlink to it are the
  same file), an output that is a folder, and an output whose folder does not exist.
* `written(path, check)` is a context manager that yields a temporary name beside `path`;
  when the block ends, `check(temporary)` re-reads and validates what was written, and
  only then is it renamed over `path`. On any error the temporary file is removed and
  `path` is left as it was. Errors name `path`, never the temporary name.

    with written(args.output, check=check_bvh) as tmp:
        engine.save_bvh(motion, tmp)
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from avatar.errors import OutputError, UsageError, os_error_words
from engine.errors import AvatarError


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True when a and b name the same file (real paths, or the same inode)."""
    try:
        if os.path.realpath(a) == os.path.realpath(b):
            return True
        return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)
    except OSError:
        return False


def check_outputs(outputs: Iterable[tuple[str, str | os.PathLike | None]], inputs: Iterable = ()) -> None:
    """outputs: (what it is, as the command line says it: '-o', 'the output', ..., path).
    Raises UsageError for an output that is an input (or another output), and OutputError
    for one that cannot be written where it is. Call it before any work."""
    given: list[tuple[str, str | os.PathLike]] = [(label, out) for label, out in outputs if out is not None]
    inputs = [i for i in inputs if i is not None]
    seen: dict[str, str] = {}
    for label, out in given:
        for src in inputs:
            if same_file(out, src):
                raise UsageError(
                    f"{label} {out} is also an input; write to another file (avatar never overwrites its inputs)"
                )
        key = os.path.realpath(out)
        if key in seen:
            raise UsageError(f"{seen[key]} and {label} are the same file {out}; write them to different files")
        seen[key] = label
        p = Path(out)
        if p.is_dir():
            raise OutputError(out, "it is a folder; name a file to write")
        parent = p.parent
        if not parent.is_dir():
            raise OutputError(out, f"there is no folder {parent} (create it first: mkdir -p {parent})")
        if not os.access(parent, os.W_OK):
            raise OutputError(out, f"the folder {parent} is not writable")


@contextmanager
def written(path: str | os.PathLike, check: Callable[[Path], object] | None = None) -> Iterator[Path]:
    """A temporary file beside `path` (same suffix) to write into; checked, then renamed
    over `path` when the block ends without an error."""
    path = Path(path)
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=f"-partial{path.suffix}", dir=path.parent or "."
        )
    except OSError as exc:
        raise OutputError(path, _why(exc)) from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        try:
            yield tmp
        except OSError as exc:
            raise OutputError(path, _why(exc)) from None
        except AvatarError as exc:  # e.g. a database refused before it is written: about `path`, not tmp
            if str(tmp) not in str(exc):
                raise
            why = str(exc).replace(f"{tmp}: ", "").replace(str(tmp), str(path))
            raise OutputError(path, why) from None
        if check is not None:
            try:
                check(tmp)
            except Exception as exc:  # noqa: BLE001 - what we wrote does not read back
                why = str(exc).replace(str(tmp), str(path))  # never the temporary name
                raise OutputError(path, f"what was written does not read back ({why}); nothing was changed") from exc
        try:
            mode = path.stat().st_mode & 0o777 if path.exists() else 0o666 & ~_umask()
            os.chmod(tmp, mode)
            os.replace(tmp, path)
        except OSError as exc:
            raise OutputError(path, _why(exc)) from None
    finally:
        if tmp.exists():
            tmp.unlink()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _why(exc: OSError) -> str:
    return os_error_words(exc)
