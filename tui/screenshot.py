"""The current screen as plain text (stable, for snapshot tests) or as a PNG (for the
README): cells drawn with Pillow, half-blocks as two exact rectangles."""

from __future__ import annotations

from pathlib import Path

from rich.color import Color
from textual.strip import Strip

FONT = "/usr/share/fonts/truetype/dejavu/DejaVuSansMono.ttf"
FONT_BOLD = "/usr/share/fonts/truetype/dejavu/DejaVuSansMono-Bold.ttf"


def screen_strips(app) -> list[Strip]:
    return app.screen._compositor.render_strips()


def screen_text(app) -> str:
    """The screen's characters, one line per row, trailing spaces removed."""
    return "\n".join("".join(seg.text for seg in strip).rstrip() for strip in screen_strips(app))


def _rgb(color: Color | None, default: tuple[int, int, int]) -> tuple[int, int, int]:
    if color is None or color.is_default:
        return default
    t = color.get_truecolor()
    return (t.red, t.green, t.blue)


def save_png(app, path: str | Path, cell: tuple[int, int] = (9, 18)) -> Path:
    from PIL import Image, ImageDraw, ImageFont

    strips = screen_strips(app)
    width, height = app.size
    cw, ch = cell
    img = Image.new("RGB", (width * cw, height * ch), (0, 0, 0))
    draw = ImageDraw.Draw(img)
    font = ImageFont.truetype(FONT, 15)
    bold = ImageFont.truetype(FONT_BOLD, 15) if Path(FONT_BOLD).exists() else font
    texts = []  # glyphs are drawn after every background, so descenders (_) are not covered
    for y, strip in enumerate(strips):
        x = 0
        for seg in strip:
            style = seg.style
            fg = _rgb(style.color if style else None, (220, 220, 220))
            bg = _rgb(style.bgcolor if style else None, (0, 0, 0))
            if style and style.reverse:
                fg, bg = bg, fg
            for char in seg.text:
                x0, y0 = x * cw, y * ch
                if char == "▀":
                    draw.rectangle([x0, y0, x0 + cw - 1, y0 + ch // 2 - 1], fill=fg)
                    draw.rectangle([x0, y0 + ch // 2, x0 + cw - 1, y0 + ch - 1], fill=bg)
                else:
                    draw.rectangle([x0, y0, x0 + cw - 1, y0 + ch - 1], fill=bg)
                    if char.strip():
                        texts.append((x0, y0, char, bold if style and style.bold else font, fg))
                x += 1
    for x0, y0, char, f, fg in texts:
        draw.text((x0, y0 + 1), char, font=f, fill=fg)
    path = Path(path)
    img.save(path)
    return path


async def _readme_picture(archive, out, size=(140, 40)) -> None:
    """The README's screenshot: the Synthesis screen in choice mode on `archive`."""
    from .app import AvatarApp
    from .clock import ManualClock

    clock = ManualClock()
    app = AvatarApp(archive, clock=clock, start_daemon=False, start_screen="synthesis")
    async with app.run_test(size=size) as pilot:
        for _ in range(600):
            await pilot.pause(0.1)
            if app.session.database is not None and getattr(app.screen, "item", None) is not None:
                break
        await pilot.press("m")
        for _ in range(40):
            clock.advance(0.05)
            await pilot.pause(0.05)
        await pilot.press("2")
        for _ in range(30):
            clock.advance(0.05)
            await pilot.pause(0.05)
        await pilot.pause(1.0)
        save_png(app, out)


if __name__ == "__main__":  # python -m tui.screenshot ARCHIVE OUT.png
    import asyncio
    import sys

    asyncio.run(_readme_picture(sys.argv[1], sys.argv[2]))
