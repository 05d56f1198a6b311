"""Helpers shared by the Textual pilot tests."""

from __future__ import annotations


async def until(pilot, predicate, seconds: float = 10.0) -> bool:
    """Let the app run until `predicate()` holds (True) or `seconds` pass (its last value)."""
    for _ in range(int(seconds / 0.05)):
        if predicate():
            return True
        await pilot.pause(0.05)
    return predicate()
