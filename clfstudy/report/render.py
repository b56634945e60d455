"""Rendering a figure once to an 8-bit RGB PNG: Agg with a leaner text loop, a plain encoder.

:func:`save_png` draws a :class:`~matplotlib.figure.Figure` on an Agg canvas at
:data:`.format.PNG_DPI` and writes its pixels as a PNG whose rows are unfiltered, compressed
by zlib at :data:`PNG_COMPRESS_LEVEL` (the PDF of the report embeds these bytes as they are).

Text is most of a page's drawing time, and matplotlib's Agg renderer places each glyph in
Python with per-glyph work that does not depend on the glyph (a rotation matrix built with
numpy, the font's size set again).  :class:`_Renderer` does that work once per string and
draws the same glyphs at the same positions (the pixels are identical); a matplotlib without
the private font calls it relies on gets the stock renderer.
"""
from __future__ import annotations

import math
from pathlib import Path
import struct
import zlib

from matplotlib.backends import backend_agg
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.figure import Figure
import numpy as np

from .format import PNG_DPI

__all__ = ["PNG_COMPRESS_LEVEL", "PNG_SIGNATURE", "png_bytes", "save_png"]


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_COMPRESS_LEVEL = 1
"""zlib level of the PNGs: a fraction of the default level's encoding time; the plots are
mostly flat colour, so the files grow little."""


def _lean_text_supported() -> bool:
    try:
        from matplotlib.ft2font import FT2Font, RenderMode  # noqa: F401
    except ImportError:  # pragma: no cover - another matplotlib
        return False
    from matplotlib.text import Text

    return all(hasattr(FT2Font, name) for name in ("_layout", "_set_transform", "_render_glyph")) \
        and hasattr(RendererAgg, "_prepare_font") and hasattr(backend_agg, "get_hinting_flag") \
        and hasattr(Text, "get_fontfeatures") and hasattr(Text, "get_language")


_LEAN_TEXT = _lean_text_supported()


class _Renderer(RendererAgg):
    """Agg with the glyph loop of :meth:`RendererAgg.draw_text` doing per string what does
    not change from glyph to glyph (the same glyphs, positions and pixels)."""

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):  # noqa: PLR0913
        if ismath or not _LEAN_TEXT:
            return super().draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)
        from matplotlib.ft2font import RenderMode

        flags = backend_agg.get_hinting_flag()
        font = self._prepare_font(prop)
        items = font._layout(
            s, flags=flags,
            features=mtext.get_fontfeatures() if mtext is not None else None,
            language=mtext.get_language() if mtext is not None else None)
        size = prop.get_size_in_points()
        cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        matrix = (0x10000 * np.array([[cos, -sin], [sin, cos]])).round().astype(int)
        mode = RenderMode.NORMAL if gc.get_antialiased() else RenderMode.MONO
        height = self.height
        draw = self._renderer.draw_text_image
        sized = None
        for item in items:
            face = item.ft_object  # the font, or a fallback font for this glyph
            if face is not sized:
                face.set_size(size, self.dpi)
                sized = face
            dx, dy = item.x, item.y  # dy is upwards, as FreeType's y
            face._set_transform(matrix, [round(0x40 * (x + dx * cos - dy * sin)),
                                         round(0x40 * (height - y + dx * sin + dy * cos))])
            bitmap = face._render_glyph(item.glyph_index, flags, mode)
            buffer = bitmap.buffer
            if mode is RenderMode.MONO:
                buffer *= 0xFF
            draw(buffer, bitmap.left, int(height) - bitmap.top + buffer.shape[0], 0, gc)
        return None


class _Canvas(FigureCanvasAgg):
    """An Agg canvas drawing with :class:`_Renderer`."""

    def get_renderer(self):
        width, height = self.get_width_height(physical=True)
        key = width, height, self.figure.dpi
        if getattr(self, "_lastKey", None) != key:
            self.renderer = _Renderer(width, height, self.figure.dpi)
            self._lastKey = key
        return self.renderer


def png_bytes(rgb: np.ndarray) -> bytes:
    """An 8-bit RGB PNG of an ``(height, width, 3)`` array of uint8.

    The rows are unfiltered: on flat-colour plots they compress about as well as the
    adaptively filtered rows of a general PNG encoder, in under half its time.
    """
    height, width, _ = rgb.shape
    rows = np.empty((height, 1 + 3 * width), dtype=np.uint8)
    rows[:, 0] = 0  # filter type None
    rows[:, 1:] = rgb.reshape(height, 3 * width)

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB, not interlaced
    return (PNG_SIGNATURE + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(rows.data, PNG_COMPRESS_LEVEL)) + chunk(b"IEND", b""))


def render_rgb(fig: Figure) -> np.ndarray:
    """The pixels of ``fig`` drawn once by Agg at :data:`.format.PNG_DPI`, ``(h, w, 3)``."""
    fig.set_dpi(PNG_DPI)
    canvas = _Canvas(fig)  # drawn directly: what savefig does, without its copies
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3]


def save_png(fig: Figure, path: str | Path) -> None:
    """Render ``fig`` once (:func:`render_rgb`) to the PNG ``path``."""
    Path(path).write_bytes(png_bytes(render_rgb(fig)))
