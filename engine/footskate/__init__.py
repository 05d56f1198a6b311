"""Footskate cleanup (Kovar, Schreiner & Gleicher 2002) for synthesized motion: planted feet
pinned, legs solved by analytic two-bone IK, the root lowered only where a leg cannot reach.

clean(motion, contacts, frames, bend_range) -> (Motion, FootskateReport)   (engine.footskate.cleanup)
clean_path(db, path, motion): the same for motion synthesized along a path of database frames
knee_range(motion) -> (legs, 2) knee bends                                  (the range IK keeps)
legs: the legs by name, their FK and the IK; plants: contacts, planted points, pins, blends."""

from engine.footskate.cleanup import (
    FootskateReport,
    FootskateSettings,
    clean,
    clean_path,
    database_knee_range,
    knee_range,
)

__all__ = ["FootskateReport", "FootskateSettings", "clean", "clean_path", "database_knee_range", "knee_range"]
