"""The one place the TUI calls the motion-graph engine (engine.database, engine.synthesis).
Screens and the session use these functions only, so the engine's API is met here."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .messages import PlayItem, Segment

Progress = Callable[[float, str], None]


class GraphUnavailable(RuntimeError):
    pass


def _modules():
    try:
        from engine import database, synthesis
    except ImportError as exc:
        raise GraphUnavailable(f"the motion graph engine is not available ({exc})") from exc
    return database, synthesis


def available() -> str | None:
    try:
        _modules()
        return None
    except GraphUnavailable as exc:
        return str(exc)


@dataclass(frozen=True)
class Choice:
    """One upcoming transition in choice mode."""

    probability: float
    clip: str
    frame: int
    root_path: np.ndarray  # (N, 2) top-down x, z, starting where the avatar is
    token: Any  # what the engine needs to take it


def build(clips: list[tuple[str, Any]], values: dict, progress: Progress, cancelled: Callable[[], bool]):
    raise GraphUnavailable("engine.database not available yet")


def add_clip(db, name: str, motion, progress: Progress, cancelled: Callable[[], bool]):
    raise GraphUnavailable("engine.database not available yet")


def load(path):
    raise GraphUnavailable("engine.database not available yet")


def save(db, path) -> None:
    raise GraphUnavailable("engine.database not available yet")


def stats(db) -> list[tuple[str, str]]:
    return []


def clip_names(db) -> list[str]:
    return []


def random_walk(db, seed: int, seconds: float) -> PlayItem:
    raise GraphUnavailable("engine.synthesis not available yet")


class LiveWalk:
    """Choice mode: a walk that grows as it plays; `choices(k)` lists the next
    transitions, `take(choice)` commits one."""

    def __init__(self, db, seed: int) -> None:
        raise GraphUnavailable("engine.synthesis not available yet")
