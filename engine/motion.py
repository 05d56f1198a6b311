"""Motion: one clip as a few arrays. Immutable, array-first."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

from . import kinematics, quat

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")


def _frozen(a: npt.ArrayLike, dtype: npt.DTypeLike = float) -> np.ndarray:
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Motion:
    """A skeleton and its animation.

    names        joint names in file order (End Sites excluded), unique
    parents      (J,) int, -1 for the root; parents precede children
    offsets      (J, 3) local rest offset of each joint from its parent, file units
    channels     per joint, the BVH channel names in file order (kept for writing)
    rotations    (F, J, 4) local rotations, unit quaternions (w, x, y, z)
    root         (F, 3) world position of the root joint
    frame_time   seconds per frame
    end_parents  (K,) joint index of each End Site
    end_offsets  (K, 3) End Site offsets
    translations (F, J, 3) or None: per-frame local translations for skeletons whose
                 non-root joints have position channels that move; else `offsets` hold
    warnings     things noticed while reading or converting, for a person
    """

    names: tuple[str, ...]
    parents: npt.NDArray[np.int64]
    offsets: npt.NDArray[np.float64]
    channels: tuple[tuple[str, ...], ...]
    rotations: npt.NDArray[np.float64]
    root: npt.NDArray[np.float64]
    frame_time: float
    end_parents: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    end_offsets: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    translations: npt.NDArray[np.float64] | None = None
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("names", tuple(self.names))
        set_("channels", tuple(tuple(c) for c in self.channels))
        set_("parents", _frozen(self.parents, dtype=np.int64))
        set_("offsets", _frozen(self.offsets).reshape(-1, 3))
        set_("rotations", _frozen(self.rotations))
        set_("root", _frozen(self.root).reshape(-1, 3))
        set_("end_parents", _frozen(self.end_parents, dtype=np.int64).reshape(-1))
        set_("end_offsets", _frozen(self.end_offsets).reshape(-1, 3))
        if self.translations is not None:
            set_("translations", _frozen(self.translations))
        set_("frame_time", float(self.frame_time))
        set_("warnings", tuple(self.warnings))
        J = len(self.names)
        assert self.parents.shape == (J,), (self.parents.shape, J)
        assert self.offsets.shape == (J, 3)
        assert len(self.channels) == J
        assert self.rotations.ndim == 3 and self.rotations.shape[1:] == (J, 4), self.rotations.shape
        assert self.root.shape == (self.rotations.shape[0], 3)
        assert self.translations is None or self.translations.shape == (self.num_frames, J, 3)
        assert all(self.parents[j] < j for j in range(J)), "parents must precede children"

    # ---- sizes -------------------------------------------------------------
    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def duration(self) -> float:
        """Seconds from the first frame to one past the last (frames x frame_time)."""
        return self.num_frames * self.frame_time

    @property
    def rotation_orders(self) -> tuple[str, ...]:
        """Per joint, the intrinsic Euler order of its rotation channels ('' if none)."""
        return tuple("".join(c[0] for c in ch if c in ROTATION_CHANNELS) for ch in self.channels)

    def index(self, name: str) -> int:
        return self.names.index(name)

    @cached_property
    def children(self) -> tuple[tuple[int, ...], ...]:
        kids: list[list[int]] = [[] for _ in self.names]
        for j, p in enumerate(self.parents):
            if p >= 0:
                kids[p].append(j)
        return tuple(tuple(k) for k in kids)

    # ---- kinematics -----------------------------------------------------------
    @cached_property
    def _fk(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        grot, gpos = kinematics.forward_kinematics(
            self.rotations, self.root, self.offsets, self.parents, self.translations
        )
        grot.setflags(write=False)
        gpos.setflags(write=False)
        return grot, gpos

    def positions(self) -> npt.NDArray[np.float64]:
        """World joint positions (F, J, 3), file units, joints in file order."""
        return self._fk[1]

    def with_root(self, root: npt.ArrayLike) -> Motion:
        """The motion on another root path. Every joint moves with the root, so world positions
        already computed are moved along, not computed again."""
        new = self.replace(root=root)
        if "_fk" in self.__dict__:
            grot, gpos = self._fk
            moved = gpos + (new.root - self.root)[:, None, :]
            moved.setflags(write=False)
            new.__dict__["_fk"] = (grot, moved)
        return new

    def global_rotations(self) -> npt.NDArray[np.float64]:
        """World joint rotations (F, J, 4)."""
        return self._fk[0]

    def end_site_positions(self) -> npt.NDArray[np.float64]:
        """World End Site positions (F, K, 3)."""
        grot, gpos = self._fk
        return kinematics.end_site_positions(grot, gpos, self.end_parents, self.end_offsets)

    def local_translations(self) -> npt.NDArray[np.float64]:
        """(F, J, 3) local translation of every joint, root column = root."""
        t = (
            np.broadcast_to(self.offsets, (self.num_frames, self.num_joints, 3)).copy()
            if self.translations is None
            else self.translations.copy()
        )
        t[:, 0] = self.root
        return t

    @cached_property
    def size(self) -> float:
        """A length scale of the skeleton: the diagonal of its rest-pose bounding box."""
        return kinematics.skeleton_size(self.offsets, self.parents)

    # ---- derived motions --------------------------------------------------------
    def replace(self, **changes: Any) -> Motion:
        return dataclasses.replace(self, **changes)

    def slice(self, start: int | None = None, stop: int | None = None, step: int | None = None) -> Motion:
        s = slice(start, stop, step)
        return self.replace(
            rotations=self.rotations[s],
            root=self.root[s],
            translations=None if self.translations is None else self.translations[s],
            frame_time=self.frame_time * (step or 1),
        )

    def with_warning(self, text: str) -> Motion:
        return self.replace(warnings=self.warnings + (text,))


def concatenate_frames(motions: list[Motion]) -> Motion:
    """Frames of several motions on the same skeleton, one after another."""
    first = motions[0]
    trans = None
    if any(m.translations is not None for m in motions):
        trans = np.concatenate([m.local_translations() for m in motions])
    return first.replace(
        rotations=np.concatenate([m.rotations for m in motions]),
        root=np.concatenate([m.root for m in motions]),
        translations=trans,
    )


def rest_positions(offsets: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Joint positions (J, 3) with every rotation identity and the root at offsets[0]."""
    J = len(parents)
    out = np.zeros((J, 3))
    for j in range(J):
        p = int(parents[j])
        out[j] = offsets[j] if p < 0 else out[p] + offsets[j]
    return out


def identity_rotations(num_frames: int, num_joints: int) -> np.ndarray:
    q = np.zeros((num_frames, num_joints, 4))
    q[..., 0] = 1.0
    return q


__all__ = ["Motion", "concatenate_frames", "rest_positions", "identity_rotations", "quat"]
