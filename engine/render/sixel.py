"""Sixel pictures with one palette for a whole session (numpy only).

What went wrong before, seen in a real xterm (`xterm -ti vt340`, patch 379, Debian 12):

1. `#n;2;r;g;b` *defines* register n there, but only a bare `#n` *selects* it (the
   VT340's reading; newer xterms do both). An encoder that defines each colour where it
   is first used draws those pixels in whatever register was selected before (register
   3 at the start of a picture): the sky came out in the shadow's or the bone's colour,
   a different one each frame, because each frame's register 3 was a different colour.
   Here every picture starts with the definitions of the registers it uses, and each
   colour is drawn after its own `#n`.
2. A terminal that shares its registers between pictures (the VT340; xterm with
   `privateColorRegisters: false`) recolours what is on screen when a register is
   redefined, so a palette per frame recolours the last frame. Here one palette serves
   the whole session: registers keep their colours, a frame only selects them. That is
   also faster (no quantisation per frame, a table look-up).

* `SixelPalette`: the colours (register k holds colours[k]; register 0 is the background,
  which the terminal also paints behind the picture) and a cached nearest-colour table
  (6 bits a channel, filled on demand).
* `palette_from_images(images, colors, keep)`: `keep` first (exactly), then the images'
  colours chosen farthest-first (each new register goes to the colour worst served so
  far), so the worst error over the scene is as small as `colors` allows.
* `scene_palette(images, style, colors)`: the palette for pictures of the avatar's scene
  (the style's colours first, the background in register 0, then the images' shading).
* `sixel_encode(image, palette)`: the DCS string, as bytes. Per band of six rows: the
  band's most common colour is drawn first as a solid run over its span, then every other
  colour's pixels over it, as segments packed into as few passes as they fit.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

DEFAULT_COLORS = 64  # a session's palette: background, grid, shadow, contact rings and two shaded ramps
PICTURE_COLORS = 256  # one picture on its own (no palette given)
LUT_BITS = 6  # nearest-colour table: 6 bits a channel (262144 cells)
_SHIFT = 8 - LUT_BITS
_GAP = 64  # a colour's pixels with a gap of more columns than this become separate segments: fewer
# segments cost fewer passes of the Python loop (8 -> 64: ~1.5x faster at 456x429, ~10% more bytes)
_LONG_RUN = re.compile(rb"(.)\1{3,}")  # 4 or more equal sixels: "!N" + the sixel


def _cell(rgb: np.ndarray) -> np.ndarray:
    """The table cell of each colour, (...,3) uint8 -> (...) int32."""
    rgb = np.asarray(rgb)
    r = (rgb[..., 0] >> _SHIFT).astype(np.int32)
    g = (rgb[..., 1] >> _SHIFT).astype(np.int32)
    b = (rgb[..., 2] >> _SHIFT).astype(np.int32)
    return (r << (2 * LUT_BITS)) | (g << LUT_BITS) | b


@dataclass(frozen=True, eq=False)
class SixelPalette:
    """A fixed set of colour registers; `indices` maps an image onto them (nearest colour)."""

    colours: np.ndarray  # (K, 3) uint8, K <= 256
    definitions: tuple[bytes, ...] = field(repr=False)  # b"#k;2;R;G;B" per register, percent
    _lut: np.ndarray = field(repr=False)  # (2**(3*LUT_BITS),) int16; -1: not looked up yet
    _shared: np.ndarray = field(repr=False)  # (2**(3*LUT_BITS),) bool: cells holding 2+ palette colours

    def indices(self, image: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> (H, W) uint8 register numbers: the nearest colour (by the table,
        exact in cells that hold more than one of the palette's colours)."""
        rgb = np.asarray(image)[..., :3]
        cells = _cell(rgb)
        shared = self._shared[cells]
        if shared.any():
            out = self._indices(cells)
            px = rgb[shared].astype(np.int32)
            out[shared] = ((px[:, None, :] - self.colours[None].astype(np.int32)) ** 2).sum(-1).argmin(axis=1)
            return out
        return self._indices(cells)

    def _indices(self, cells: np.ndarray) -> np.ndarray:
        idx = self._lut[cells]
        missing = idx < 0
        if missing.any():
            new = np.unique(cells[missing])
            n = 1 << LUT_BITS
            centre = np.stack([new >> (2 * LUT_BITS), (new >> LUT_BITS) & (n - 1), new & (n - 1)], -1)
            centre = (centre << _SHIFT) + (1 << _SHIFT >> 1)
            d = ((centre[:, None, :] - self.colours[None].astype(np.int32)) ** 2).sum(-1)
            self._lut[new] = d.argmin(axis=1)
            idx = self._lut[cells]
        return idx.astype(np.uint8)


def make_palette(colours) -> SixelPalette:
    """A palette of exactly these colours, in this order (register 0 = the first)."""
    c = np.ascontiguousarray(np.asarray(colours, dtype=np.uint8).reshape(-1, 3))
    if not 1 <= len(c) <= 256:
        raise ValueError(f"a sixel palette has 1 to 256 colours, got {len(c)}")
    pct = (c.astype(np.int32) * 100 + 127) // 255
    defs = tuple(b"#%d;2;%d;%d;%d" % (k, r, g, b) for k, (r, g, b) in enumerate(pct.tolist()))
    lut = np.full(1 << (3 * LUT_BITS), -1, dtype=np.int16)
    cells = _cell(c)
    lut[cells[::-1]] = np.arange(len(c), dtype=np.int16)[::-1]  # a colour of the palette is its own nearest
    shared = np.zeros(len(lut), dtype=bool)
    u, n = np.unique(cells, return_counts=True)
    shared[u[n > 1]] = True
    return SixelPalette(c, defs, lut, shared)


def palette_from_images(images, colors: int = DEFAULT_COLORS, keep=()) -> SixelPalette:
    """`keep` (exactly, in order: put the background first), then up to `colors` in all
    from the images' colours, farthest first. Fewer when the images have fewer colours."""
    kept: list[tuple[int, int, int]] = []
    for k in keep:
        t = (int(k[0]), int(k[1]), int(k[2]))
        if t not in kept:
            kept.append(t)
    colors = max(1, min(int(colors), 256))
    kept = kept[:colors]
    px = (
        np.concatenate([np.asarray(i)[..., :3].reshape(-1, 3) for i in images])
        if len(images)
        else np.zeros((0, 3), np.uint8)
    )
    packed = np.unique((px[:, 0].astype(np.int32) << 16) | (px[:, 1].astype(np.int32) << 8) | px[:, 2])
    kept_packed = np.array([(r << 16) | (g << 8) | b for r, g, b in kept], dtype=np.int32)
    packed = packed[~np.isin(packed, kept_packed)]
    cand = np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], -1).astype(np.int32)
    room = colors - len(kept)
    if len(cand) <= room:
        chosen = cand
    else:
        chosen_i: list[int] = []
        if kept:
            d = ((cand[:, None, :] - np.asarray(kept, np.int32)[None]) ** 2).sum(-1).min(axis=1)
        else:
            chosen_i.append(0)
            d = ((cand - cand[0]) ** 2).sum(-1)
        while len(chosen_i) < room:
            j = int(d.argmax())
            chosen_i.append(j)
            d = np.minimum(d, ((cand - cand[j]) ** 2).sum(-1))
        chosen = cand[chosen_i]
    return make_palette(np.concatenate([np.asarray(kept, np.int32).reshape(-1, 3), chosen]).astype(np.uint8))


def _long_run(m: re.Match) -> bytes:
    return b"!%d%c" % (m.end() - m.start(), m.group(1)[0])


def _skip(n: int) -> bytes:
    return b"!%d?" % n if n > 3 else b"?" * n


def sixel_encode(image: np.ndarray, palette: SixelPalette | None = None, colors: int = PICTURE_COLORS) -> bytes:
    """The image as one sixel DCS string (bytes), drawn with `palette`'s registers.

    No palette: one is made from this image alone (fine for a single picture; for a
    stream, make one palette and pass it every frame).
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] < 3 or img.shape[0] < 1 or img.shape[1] < 1:
        raise ValueError(f"expected an (H, W, 3) image, got {img.shape}")
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if palette is None:
        palette = palette_from_images([img], colors)
    idx = palette.indices(img)
    H, W = idx.shape
    nb = (H + 5) // 6
    none = len(palette.colours)  # the padding rows below the picture: no colour
    K1 = none + 1
    if nb * 6 != H:
        idx = np.concatenate([idx, np.full((nb * 6 - H, W), none, idx.dtype)])
    idx = idx.astype(np.int32)
    band_of_row = np.arange(nb * 6, dtype=np.int32) // 6
    key = band_of_row[:, None] * K1 + idx  # (band, colour) of every pixel
    counts = np.bincount(key.ravel(), minlength=nb * K1).reshape(nb, K1)
    counts[:, none] = 0
    present = counts.ravel() > 0
    pairs = np.flatnonzero(present)  # the (band, colour) pairs in use, band-major
    slot = np.cumsum(present) - 1
    drawn = idx != none
    weight = np.broadcast_to((1 << (np.arange(nb * 6) % 6)).astype(np.float64)[:, None], idx.shape)
    flat = (slot[key] * W + np.arange(W, dtype=np.int64)[None])[drawn]
    bits = np.bincount(flat, weights=weight[drawn], minlength=len(pairs) * W).astype(np.uint8).reshape(len(pairs), W)
    pair_band, pair_colour = pairs // K1, pairs % K1
    fill_colour = counts.argmax(axis=1)
    is_fill = pair_colour == fill_colour[pair_band]
    # the fill colour of each band: one solid run over its span, drawn first
    fp = np.flatnonzero(is_fill)
    nz = bits[fp] != 0
    f0 = np.argmax(nz, axis=1)
    f1 = W - 1 - np.argmax(nz[:, ::-1], axis=1)
    fills = {
        b: (c, a, z)
        for b, c, a, z in zip(pair_band[fp].tolist(), pair_colour[fp].tolist(), f0.tolist(), f1.tolist(), strict=True)
    }
    # every other colour: segments of its nonzero columns, split at gaps wider than _GAP
    p, x = np.nonzero(bits[~is_fill])
    p = np.flatnonzero(~is_fill)[p]
    brk = np.ones(len(p), dtype=bool)
    brk[1:] = (p[1:] != p[:-1]) | (x[1:] - x[:-1] > _GAP)
    s0 = np.flatnonzero(brk)
    s1 = np.append(s0[1:], len(p))[: len(s0)] - 1
    seg_pair, seg_x0, seg_x1 = p[s0], x[s0], x[s1]
    seg_band = pair_band[seg_pair]
    order = np.lexsort((seg_x0, seg_band))
    seg_pair, seg_x0, seg_x1, seg_band = seg_pair[order], seg_x0[order], seg_x1[order], seg_band[order]
    band_start = np.searchsorted(seg_band, np.arange(nb + 1)).tolist()
    sp, sx0, sx1 = seg_pair.tolist(), seg_x0.tolist(), seg_x1.tolist()
    colour_of = pair_colour.tolist()
    chars = bits + 63
    sub = _LONG_RUN.sub

    out = [b'\x1bP0;0;0q"1;1;%d;%d' % (W, H)]
    out.extend(palette.definitions[c] for c in np.unique(pair_colour).tolist())
    add = out.append
    for b in range(nb):
        started = False
        fill = fills.get(b)
        if fill is not None:
            c, a, z = fill
            solid = 63 + (1 << min(6, H - 6 * b)) - 1  # all rows of the band (fewer in a last, short band)
            add(b"#%d" % c + _skip(a) + b"!%d%c" % (z + 1 - a, solid))
            started = True
        rest = range(band_start[b], band_start[b + 1])
        while rest:
            if started:
                add(b"$")  # back to the band's first column for another pass
            started = True
            cursor, current, left = 0, -1, []
            for i in rest:
                a = sx0[i]
                if a < cursor:
                    left.append(i)
                    continue
                c = colour_of[sp[i]]
                if c != current:
                    add(b"#%d" % c)
                    current = c
                if a > cursor:
                    add(_skip(a - cursor))
                add(sub(_long_run, chars[sp[i], a : sx1[i] + 1].tobytes()))
                cursor = sx1[i] + 1
            rest = left
        add(b"-")
    out.append(b"\x1b\\")
    return b"".join(out)


def scene_palette(images, style=None, colors: int = DEFAULT_COLORS) -> SixelPalette:
    """The palette for a session of pictures of the avatar's scene: the style's flat colours
    first (register 0 the background, then grid, shadow, contact, bone, joint), then the
    sample `images`' colours (their shading), up to `colors`."""
    from .spec import Style

    s = Style() if style is None else style
    return palette_from_images(images, colors, keep=(s.background, s.grid, s.shadow, s.contact, s.bone, s.joint))
