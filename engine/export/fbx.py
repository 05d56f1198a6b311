"""FBX out, written by the installed Blender in the background (docs/export.md).

FBX is a closed format whose reference implementation users trust is Blender's exporter,
so avatar does not write FBX itself: it writes the motion as glTF (engine.export.gltf),
and runs ``blender -b --factory-startup --python-exit-code 1`` with
blender/scripts/write_fbx.py, which imports that file with Blender's glTF importer at
the motion's frame rate and exports the armature, its action and the mesh with Blender's
FBX exporter (no leaf bones, every frame baked, no curve simplification).

Blender is ``$AVATAR_BLENDER`` (a path or a name on PATH) if set, else ``blender`` on PATH.
Without it, an FbxError says how to install it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from engine.errors import AvatarError
from engine.motion import Motion

from .gltf import save_gltf

INSTALL = "apt-get install blender python3-numpy"
SCRIPT = Path(__file__).resolve().parents[2] / "blender" / "scripts" / "write_fbx.py"
FBX_MAGIC = b"Kaydara FBX Binary  \x00"
TIMEOUT = 900.0  # seconds; Blender bakes every frame of every bone


class FbxError(AvatarError, RuntimeError):
    """FBX could not be written: no Blender, or Blender failed (its own words)."""


def find_blender() -> str | None:
    """$AVATAR_BLENDER if set (a path or a name on PATH; empty: none), else `blender` on PATH."""
    wanted = os.environ.get("AVATAR_BLENDER")
    if wanted is not None:
        return shutil.which(wanted) if wanted else None
    return shutil.which("blender")


def require_blender(path: str | os.PathLike) -> str:
    """The Blender to run, or an FbxError naming `path` and the install command."""
    exe = find_blender()
    if exe is None:
        raise FbxError(f"{os.fspath(path)}: writing FBX needs Blender, and none is on PATH; install it: {INSTALL}")
    if not SCRIPT.is_file():
        raise FbxError(f"{os.fspath(path)}: writing FBX needs {SCRIPT}, which is not in this installation")
    return exe


def save_fbx(
    motion: Motion,
    path: str | os.PathLike,
    metres_per_unit: float = 1.0,
    axes: np.ndarray | None = None,
    name: str | None = None,
    timeout: float = TIMEOUT,
) -> None:
    """Write `motion` as FBX through Blender (its glTF as the exchange: same skin, mesh and
    animation; metres, Blender's default FBX axes). Raises FbxError."""
    path = os.fspath(path)
    exe = require_blender(path)
    label = name or Path(path).stem or "motion"
    with tempfile.TemporaryDirectory(prefix="avatar-fbx-") as folder:
        glb = Path(folder) / "motion.glb"
        save_gltf(motion, glb, metres_per_unit, axes, name=label)
        cmd = [exe, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(SCRIPT), "--"]
        cmd += [str(glb), os.path.abspath(path), repr(float(motion.frame_time))]
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        try:
            proc = subprocess.run(
                cmd, capture_output=True, text=True, timeout=timeout, env=env, stdin=subprocess.DEVNULL
            )
        except subprocess.TimeoutExpired:
            raise FbxError(f"{path}: Blender took longer than {timeout:g} s to write the FBX") from None
        except OSError as exc:
            raise FbxError(
                f"{path}: cannot run Blender ({exe}): {exc.strerror or exc}; install it: {INSTALL}"
            ) from None
    if proc.returncode != 0:
        said = [ln for ln in proc.stderr.splitlines() if ln.startswith("avatar-error: ")]
        why = said[-1].removeprefix("avatar-error: ") if said else _tail(proc.stderr or proc.stdout)
        raise FbxError(f"{path}: Blender could not write the FBX: {why}")
    check_fbx(path)


def check_fbx(path: str | os.PathLike) -> None:
    """An FbxError unless `path` is a binary FBX file (the exporter's header)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(FBX_MAGIC))
    except OSError as exc:
        raise FbxError(f"{os.fspath(path)}: Blender wrote no FBX ({exc.strerror})") from None
    if head != FBX_MAGIC:
        raise FbxError(f"{os.fspath(path)}: what Blender wrote is not a binary FBX file")


def _tail(text: str) -> str:
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    return " | ".join(lines[-3:]) or "no message"
