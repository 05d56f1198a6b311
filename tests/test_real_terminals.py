"""The avatar as real terminals show it: xterm in VT340 mode (sixel) and kitty (its graphics
protocol) under Xvfb, screenshots with xwd.

* the picture is there, and its static sky keeps its colour over 6 screenshots (at most 8
  levels of movement) within 24 levels of `avatar render`'s PNG: `avatar play` and the TUI;
* with a fixed camera, everything but the avatar matches the PNG render;
* `--graphics auto` picks sixel in xterm VT340 mode, half-block in a plain xterm, kitty in
  kitty (also when only the terminal's answer can tell), half-block in tmux.

Skips (with the apt command) when Xvfb, xterm, kitty or xwd are missing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT, SAMPLE_ARCHIVE
from scipy import ndimage
from xvfb_support import BACKGROUND, KITTY, TMUX, XTERM, XVFB, XWD, Display, need, save_png, wait_for

pytestmark = [pytest.mark.slow]

WALK = SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh"
AVATAR = [sys.executable, "-m", "avatar"]
SHOTS = 6
SKY_STEADY = 8  # levels a channel's mean may move between screenshots
SKY_TRUE = 24  # levels from the PNG render's sky


def render_png(tmp_path, name: str, *args: str) -> np.ndarray:
    from PIL import Image

    out = tmp_path / f"{name}.png"
    subprocess.run([*AVATAR, "render", str(WALK), "-o", str(out), *args], check=True, cwd=ROOT, capture_output=True)
    return np.asarray(Image.open(out).convert("RGB"))


def sky_colour(image: np.ndarray) -> np.ndarray:
    """The mean colour of the top tenth of a picture (sky, above the avatar's head)."""
    h = image.shape[0]
    return image[1 : max(2, h // 10)].reshape(-1, 3).mean(axis=0)


def find_picture(shot: np.ndarray, sky: np.ndarray, tol: float = 4) -> tuple[int, int, int, int] | None:
    """(y0, y1, x0, x1) of the sky: the largest area coloured like the render's sky (within
    `tol`: sixel's percentages cost up to 1.3; Textual's header bar is 5 off), when it is big
    and solid enough to be one (40 px high, 100 px wide, filling half its box), else None."""
    mask = np.abs(shot.astype(np.int32) - sky.astype(np.int32)).max(axis=-1) <= tol
    labels, n = ndimage.label(mask)
    if n == 0:
        return None
    sizes = np.bincount(labels.ravel())[1:]
    k = int(sizes.argmax()) + 1
    ys, xs = np.nonzero(labels == k)
    y0, y1, x0, x1 = int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1
    if y1 - y0 < 40 or x1 - x0 < 100 or sizes[k - 1] < 0.5 * (y1 - y0) * (x1 - x0):
        return None
    return y0, y1, x0, x1


def drawn_box(shot: np.ndarray) -> tuple[int, int, int, int]:
    """(y0, y1, x0, x1) of what is drawn in the terminal's window: its own background is
    BACKGROUND (text too: foreground = background), the screen around it is not."""
    window = (shot == np.array(BACKGROUND, np.uint8)).all(axis=-1)
    ys, xs = np.nonzero(window)
    wy0, wy1, wx0, wx1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    ys, xs = np.nonzero(~window[wy0:wy1, wx0:wx1])
    return int(wy0 + ys.min()), int(wy0 + ys.max()) + 1, int(wx0 + xs.min()), int(wx0 + xs.max()) + 1


def sky_region(box) -> tuple[slice, slice]:
    y0, y1, x0, x1 = box
    return slice(y0 + 2, y0 + max(4, (y1 - y0) // 10)), slice(x0 + 4, x1 - 4)


def watch_sky(display: Display, reference_sky: np.ndarray, tmp_path, tag: str, appear: float = 90):
    """Wait for the picture, then 6 screenshots, each once the picture has changed.

    Returns (the sky's mean colour in each, the screenshots, the picture's box)."""

    def picture():
        shot = display.screenshot()
        box = find_picture(shot, reference_sky)
        return (shot, box) if box else None

    found = wait_for(picture, appear, 0.3)
    if not found:
        save_png(display.screenshot(), tmp_path / f"{tag}-nopicture.png")
        pytest.fail(
            f"{tag}: no picture coloured like the render's sky {reference_sky.round()} within {appear} s; "
            f"the terminal said: {display.log_tail()!r}"
        )
    shot, box = found
    ry, rx = sky_region(box)
    y0, y1, x0, x1 = box
    shots = [shot]

    def changed():
        s = display.screenshot()
        return None if np.array_equal(s[y0:y1, x0:x1], shots[-1][y0:y1, x0:x1]) else s

    while len(shots) < SHOTS:
        new = wait_for(changed, 10, 0.2)
        shots.append(display.screenshot() if new is None else new)  # unchanged for 10 s: as it is
    for i, s in enumerate(shots):
        save_png(s, tmp_path / f"{tag}-{i}.png")
    return np.array([s[ry, rx].reshape(-1, 3).mean(axis=0) for s in shots]), shots, box


def assert_sky_steady(skies: np.ndarray, reference: np.ndarray, tag: str) -> None:
    moved = skies.max(axis=0) - skies.min(axis=0)
    off = np.abs(skies - reference).max(axis=1)
    detail = f"{tag}: sky means {skies.round(1).tolist()}, render's sky {reference.round(1).tolist()}"
    assert moved.max() <= SKY_STEADY, f"the sky's colour moved by {moved.round(1).tolist()} levels; {detail}"
    assert off.max() <= SKY_TRUE, f"the sky is {off.round(1).tolist()} levels off the render's; {detail}"


TERMINALS = {
    "xterm-vt340-sixel": ("xterm", "sixel"),
    "kitty-graphics": ("kitty", "kitty"),
}


def launch(display: Display, terminal: str, command: list[str], **env):
    if terminal == "xterm":
        return display.xterm(command, **env)
    return display.kitty(command, **env)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    need(XVFB, XWD, XTERM, KITTY)
    return render_png(tmp_path_factory.mktemp("render"), "walk")


@pytest.mark.parametrize("case", TERMINALS)
def test_avatar_play_keeps_the_sky_steady(case, reference, tmp_path):
    terminal, graphics = TERMINALS[case]
    sky = sky_colour(reference)
    with Display(log=tmp_path / "terminal.log") as d:
        launch(
            d, terminal, [*AVATAR, "play", str(WALK), "--graphics", graphics, "--loop"], AVATAR_CONFIG_DIR=str(tmp_path)
        )
        _, shots, _ = watch_sky(d, sky, tmp_path, f"play-{case}")
    y0, y1, x0, x1 = drawn_box(shots[0])
    assert (y1 - y0, x1 - x0) == (240, 320), f"the picture is {x1 - x0}x{y1 - y0}, not the 320x240 asked for"
    skies = np.array([sky_colour(s[y0:y1, x0:x1]) for s in shots])  # the top tenth of the whole picture
    assert_sky_steady(skies, sky, f"avatar play in {case}")


@pytest.mark.parametrize("case", TERMINALS)
def test_avatar_play_matches_the_png_render_outside_the_avatar(case, tmp_path):
    """A fixed camera: all but the moving avatar (and its shadow) is the render's picture."""
    need(XVFB, XWD, XTERM, KITTY)
    terminal, graphics = TERMINALS[case]
    camera = "fixed,yaw=30,pitch=12,distance=7,target=0:0.9:0"
    ref = render_png(tmp_path, "fixed", "--camera", camera, "--frames", "0:1")
    with Display(log=tmp_path / "terminal.log") as d:
        launch(
            d,
            terminal,
            [*AVATAR, "play", str(WALK), "--graphics", graphics, "--loop", "--camera", camera],
            AVATAR_CONFIG_DIR=str(tmp_path),
        )
        _, shots, _ = watch_sky(d, sky_colour(ref), tmp_path, f"fixed-{case}")
    for i, shot in enumerate(shots[:3]):
        y0, _, x0, _ = drawn_box(shot)
        pic = shot[y0 : y0 + 240, x0 : x0 + 320].astype(float)
        assert pic.shape == ref.shape, (pic.shape, y0, x0)
        # 8x8 blocks: the render's PNG is antialiased, the live frames are not; blocks average that out
        blocks = np.abs(pic.reshape(30, 8, 40, 8, 3).mean((1, 3)) - ref.reshape(30, 8, 40, 8, 3).mean((1, 3)))
        close = (blocks.max(axis=-1) <= 12).mean()
        assert close >= 0.9, f"shot {i}: only {close:.0%} of the 8x8 blocks within 12 levels of the render"


@pytest.mark.parametrize("case", TERMINALS)
def test_the_tuis_player_keeps_the_sky_steady(case, reference, tmp_path):
    terminal, graphics = TERMINALS[case]
    archive = tmp_path / "archive"
    (archive / "walk").mkdir(parents=True)
    for name in ("walk_02_01.bvh", "walk_02_02.bvh"):
        shutil.copy(SAMPLE_ARCHIVE / "walk" / name, archive / "walk" / name)
    sky = sky_colour(reference)
    command = [*AVATAR, "tui", str(archive), "--no-daemon", "--screen", "synthesis", "--graphics", graphics]
    with Display(log=tmp_path / "terminal.log") as d:
        launch(d, terminal, command, log_stderr=False, AVATAR_CONFIG_DIR=str(tmp_path))
        skies, _, _ = watch_sky(d, sky, tmp_path, f"tui-{case}", appear=120)
    assert_sky_steady(skies, sky, f"the TUI in {case}")


def test_the_kitty_picture_leaves_with_its_screen(reference, tmp_path):
    """kitty pictures float above the text: another screen in front must take them away."""
    archive = tmp_path / "archive"
    (archive / "walk").mkdir(parents=True)
    shutil.copy(WALK, archive / "walk" / WALK.name)
    sky = sky_colour(reference)
    sock = tmp_path / "kitty.sock"
    command = [*AVATAR, "tui", str(archive), "--no-daemon", "--screen", "synthesis", "--graphics", "kitty"]
    with Display(log=tmp_path / "terminal.log") as d:
        d.kitty(command, log_stderr=False, remote=sock, AVATAR_CONFIG_DIR=str(tmp_path))
        watch_sky(d, sky, tmp_path, "kitty-before", appear=120)
        d.kitty_keys(sock, "a")  # the Archive screen
        gone = wait_for(lambda: find_picture(d.screenshot(), sky) is None, 20, 0.3)
        save_png(d.screenshot(), tmp_path / "kitty-archive.png")
        assert gone, "the kitty picture stayed on the Archive screen"
        d.kitty_keys(sock, "s")  # back to Synthesis: the picture again
        assert wait_for(lambda: find_picture(d.screenshot(), sky), 30, 0.3), "no picture back on Synthesis"


# ---- auto: what the detection picks in each terminal ----------------------------------------


def played_with(stats_path, seconds: float = 60) -> dict:
    assert wait_for(lambda: stats_path.is_file() and stats_path.stat().st_size > 0, seconds, 0.2), "no stats"
    return json.loads(stats_path.read_text())


def play_auto(tmp_path, *extra: str) -> list[str]:
    stats = tmp_path / "stats.json"
    return [*AVATAR, "play", str(WALK), "--graphics", "auto", "--seconds", "0.5", "--stats", str(stats), *extra]


@pytest.mark.parametrize(
    "terminal, expected",
    [("xterm-vt340", "sixel"), ("xterm", "halfblock"), ("kitty", "kitty"), ("kitty-unnamed", "kitty")],
)
def test_auto_picks_what_the_terminal_shows(terminal, expected, tmp_path):
    need(XVFB, XWD, XTERM, KITTY)
    with Display(log=tmp_path / "terminal.log") as d:
        if terminal.startswith("xterm"):
            d.xterm(play_auto(tmp_path), vt340=terminal == "xterm-vt340", AVATAR_CONFIG_DIR=str(tmp_path))
        elif terminal == "kitty":
            d.kitty(play_auto(tmp_path), AVATAR_CONFIG_DIR=str(tmp_path))
        else:  # no kitty variables: only the terminal's answer to the query can tell
            cmd = ["env", "-u", "KITTY_WINDOW_ID", "-u", "KITTY_PID", "TERM=xterm-256color", *play_auto(tmp_path)]
            d.kitty(cmd, AVATAR_CONFIG_DIR=str(tmp_path))
        stats = played_with(tmp_path / "stats.json")
    assert stats["graphics"] == expected, stats


@pytest.mark.skipif(TMUX is None, reason="needs tmux: sudo apt-get install -y tmux")
@pytest.mark.parametrize("asked", ["auto", "sixel", "kitty"])
def test_tmux_gets_halfblock_unless_it_has_sixel(asked, tmp_path):
    sock = f"avatar-gfx-{os.getpid()}-{asked}"  # tmp_path names repeat across pytest-xdist workers
    stats = tmp_path / "stats.json"
    cmd = [*AVATAR, "play", str(WALK), "--graphics", asked, "--seconds", "0.5", "--stats", str(stats)]
    line = " ".join(f"'{c}'" for c in cmd)
    env_line = f"cd '{ROOT}' && AVATAR_CONFIG_DIR='{tmp_path}' exec {line}"
    tmux = [TMUX, "-L", sock, "-f", "/dev/null"]
    subprocess.run([*tmux, "new-session", "-d", "-x", "100", "-y", "30", env_line], check=True)
    try:
        got = played_with(stats)
        version = subprocess.run([TMUX, "-V"], capture_output=True, text=True).stdout
    finally:
        subprocess.run([*tmux, "kill-server"], capture_output=True)
    if asked == "sixel" and "sixel" in got["graphics_reason"] and got["graphics"] == "sixel":
        return  # a tmux built with sixel (3.4+): the user asked, and it can
    assert got["graphics"] == "halfblock", (version, got)
    assert "tmux" in got["graphics_reason"], got


def test_after_archive_then_synthesis_in_xterm_sixel_no_archive_text_stays(tmp_path):
    """`a` then `s` in xterm with sixel: the Synthesis side panel shows its own lines only (a
    whole-screen update once wrote the side panel over the picture's cells and left the
    Archive's detail text where the panel is). Keys go in through tests/pty_keys.py."""
    need(XVFB, XWD, XTERM)
    archive = tmp_path / "archive"
    (archive / "walk").mkdir(parents=True)
    for name in ("walk_02_01.bvh", "walk_02_02.bvh"):
        shutil.copy(SAMPLE_ARCHIVE / "walk" / name, archive / "walk" / name)
    keys, pidfile = tmp_path / "keys", tmp_path / "pid"
    os.mkfifo(keys)
    tui = [*AVATAR, "tui", str(archive), "--no-daemon", "--screen", "synthesis", "--graphics", "sixel"]
    command = [sys.executable, str(ROOT / "tests" / "pty_keys.py"), str(keys), str(pidfile), "--", *tui]

    def press(key: str) -> None:
        fd = os.open(keys, os.O_WRONLY)
        try:
            os.write(fd, key.encode())
        finally:
            os.close(fd)

    columns, rows, side = 110, 36, 33  # xterm's geometry; the Synthesis side panel: 30% of it
    with Display(log=tmp_path / "terminal.log") as d:
        d.xterm(command, geometry=f"{columns}x{rows}+0+0", log_stderr=False, AVATAR_CONFIG_DIR=str(tmp_path))
        sky = sky_colour(render_png(tmp_path, "walk"))
        watch_sky(d, sky, tmp_path, "before", appear=120)  # Synthesis plays
        y0, y1, x0, x1 = drawn_box(d.screenshot())
        cw, ch = (x1 - x0) / columns, (y1 - y0) / rows

        def panel(shot):  # the Synthesis side panel below its state lines, inside its border
            return shot[int(y0 + 4 * ch) : int(y0 + (rows - 4) * ch), int(x0 + (columns - side + 2) * cw) : x1 - 2]

        press("a")

        def with_text():
            s = d.screenshot()
            return s if np.ptp(panel(s)) > 0 else None

        archive_shot = wait_for(with_text, 30, 0.3)
        save_png(d.screenshot(), tmp_path / "archive.png")
        assert archive_shot is not None, "no Archive text where the test looks"
        press("s")
        assert wait_for(lambda: find_picture(d.screenshot(), sky), 30, 0.3), "no picture back on Synthesis"
        time.sleep(1.0)
        shot = d.screenshot()
        save_png(shot, tmp_path / "synthesis.png")
    left = panel(shot).reshape(-1, 3)
    colours = np.unique(left, axis=0)
    assert len(colours) == 1, f"the Synthesis side panel holds other pixels than its background: {colours[:5].tolist()}"


def test_an_empty_player_shows_no_block_of_the_terminals_own_colour(tmp_path):
    """A plain xterm (half-block): the empty Player's picture area is drawn in the app's colours.
    Cells drawn without a colour show the terminal's own background (white in a default xterm;
    BACKGROUND here), which made a big block where the picture goes."""
    need(XVFB, XWD, XTERM)
    archive = tmp_path / "archive"
    (archive / "walk").mkdir(parents=True)
    command = [*AVATAR, "tui", str(archive), "--no-daemon", "--screen", "player", "--graphics", "halfblock"]
    own = np.array(BACKGROUND, np.uint8)

    def own_share():  # of what the app drew (a busy machine can start it smaller than the window)
        shot = d.screenshot()
        try:
            y0, y1, x0, x1 = drawn_box(shot)
        except ValueError:  # no window yet, or nothing drawn in it
            return None
        inner = shot[y0:y1, x0:x1]
        if inner.shape[0] < 100 or (inner[-8:] == own).all(axis=-1).mean() > 0.5:  # no footer yet
            return None
        return float((inner == own).all(axis=-1).mean())

    with Display(log=tmp_path / "terminal.log") as d:
        d.xterm(command, vt340=False, log_stderr=False, AVATAR_CONFIG_DIR=str(tmp_path))
        assert wait_for(lambda: own_share() is not None, 60, 0.3), f"the Player did not draw: {d.log_tail()!r}"
        wait_for(
            lambda: (v := own_share()) is not None and v < 0.01, 20, 0.5
        )  # the first paint can come before the colours
        share = own_share()
        save_png(d.screenshot(), tmp_path / "player.png")
    assert share is not None and share < 0.01, f"{share:.0%} of the window shows the terminal's own background"
