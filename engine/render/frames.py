"""A Motion as the renderer sees it: points in metres, a skeleton of parents, a floor.

numpy only (no OpenGL): the TUI and tests can build these without a renderer.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .spec import Skeleton

# A human skeleton's rest-pose bounding-box diagonal (Motion.size) is about 2 m
# (CMU: 35 units x 0.0564 m; fairmotion's metre files: 1.96).
HUMAN_SIZE_METRES = 2.0


@dataclass(frozen=True, eq=False)
class AvatarFrames:
    """points (F, N, 3) metres: the Motion's joints (first num_joints), then its End Sites."""

    points: np.ndarray
    skeleton: Skeleton
    frame_time: float
    metres_per_unit: float

    @property
    def num_frames(self) -> int:
        return int(self.points.shape[0])

    @property
    def joints(self) -> np.ndarray:
        """(F, J, 3) the Motion's joints only, metres."""
        return self.points[:, : self.skeleton.num_joints]

    @cached_property
    def floor(self) -> float:
        """Ground height, metres: the 10th percentile of each frame's lowest point (a
        planted foot), so one stray low frame does not sink the ground for the clip.
        Computed once (a pass over every frame: callers ask for it per frame)."""
        if not self.points.size:
            return 0.0
        return float(np.percentile(self.points[..., 1].min(axis=1), 10))


def metres_per_unit_guess(motion) -> float:
    """Scale from the skeleton's size, assuming a human-sized figure."""
    return HUMAN_SIZE_METRES / max(float(motion.size), 1e-9)


def avatar_frames(motion, metres_per_unit: float | None = None, end_sites: bool = True) -> AvatarFrames:
    """The points to draw for every frame of `motion` (an engine.Motion), in metres.

    metres_per_unit: pass it when the units are known (e.g. 1.0 for converted clips);
    else it is guessed from Motion.size.
    """
    scale = metres_per_unit_guess(motion) if metres_per_unit is None else float(metres_per_unit)
    pts = motion.positions()
    parents = [int(p) for p in motion.parents]
    if end_sites and len(motion.end_parents):
        pts = np.concatenate([pts, motion.end_site_positions()], axis=1)
        parents += [int(p) for p in motion.end_parents]
    return AvatarFrames(
        points=np.ascontiguousarray(pts * scale),
        skeleton=Skeleton(tuple(parents), motion.num_joints),
        frame_time=motion.frame_time,
        metres_per_unit=scale,
    )
