"""Playback state: which frame, how fast, looping. A plain object, no Textual."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Playback:
    num_frames: int
    fps: float
    frame: float = 0.0
    playing: bool = True
    loop: bool = True
    speed: float = 1.0

    SPEEDS = (0.25, 0.5, 1.0, 1.5, 2.0, 4.0)

    @property
    def index(self) -> int:
        return max(0, min(self.num_frames - 1, int(self.frame)))

    def advance(self, seconds: float) -> bool:
        """Move on by wall-clock seconds; returns True if the shown frame changed."""
        if not self.playing or self.num_frames <= 1 or seconds <= 0:
            return False
        before = self.index
        self.frame += seconds * self.fps * self.speed
        if self.frame >= self.num_frames:
            if self.loop:
                self.frame %= self.num_frames
            else:
                self.frame = self.num_frames - 1
                self.playing = False
        return self.index != before

    def seek(self, frame: float) -> None:
        self.frame = float(max(0, min(self.num_frames - 1, frame)))

    def step(self, frames: int) -> None:
        self.playing = False
        self.seek(self.index + frames)

    def stop(self) -> None:
        self.playing = False
        self.frame = 0.0

    def toggle(self) -> None:
        if not self.playing and self.index >= self.num_frames - 1 and not self.loop:
            self.frame = 0.0
        self.playing = not self.playing

    def faster(self, direction: int) -> None:
        speeds = self.SPEEDS
        i = min(range(len(speeds)), key=lambda k: abs(speeds[k] - self.speed))
        self.speed = speeds[max(0, min(len(speeds) - 1, i + direction))]

    def extend(self, num_frames: int) -> None:
        """The motion grew (live synthesis): keep the position, allow more frames."""
        self.num_frames = num_frames
