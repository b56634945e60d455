"""A PDF whose pages are PNG images, written without decoding them.

A PNG's image data (its IDAT chunks) is a zlib stream of filtered rows; PDF's
``FlateDecode`` filter with the PNG predictors (``/Predictor 15``) reads exactly that.
So each page is the PNG's own bytes, placed at its drawing size: writing the PDF of a
report costs no rendering and no compression.  Only 8-bit, non-interlaced RGB or
grayscale PNGs are passed through; anything else is decoded and recompressed.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import Mapping, Sequence

__all__ = ["write_pdf", "png_image"]

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOR_SPACES = {0: ("/DeviceGray", 1), 2: ("/DeviceRGB", 3)}


def png_image(data: bytes) -> tuple[int, int, str, int, bytes, bool]:
    """``(width, height, colour space, colours, data, predicted)`` of a PNG for a PDF image.

    ``predicted`` is True when ``data`` is the PNG's own IDAT stream (PNG predictors).
    """
    if data[:8] != _PNG_SIGNATURE:
        raise ValueError("not a PNG file")
    pos, idat, header = 8, [], None
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + length
    if header is None:
        raise ValueError("PNG without a header")
    width, height, depth, color, _, _, interlace = header
    if depth == 8 and interlace == 0 and color in _COLOR_SPACES:
        space, colours = _COLOR_SPACES[color]
        return width, height, space, colours, b"".join(idat), True
    import io

    import numpy as np
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        pixels = np.ascontiguousarray(np.asarray(im.convert("RGB")))
    return width, height, "/DeviceRGB", 3, zlib.compress(pixels.tobytes(), 6), False


def _text(value: str) -> bytes:
    """A PDF text string (UTF-16BE with a byte-order mark, as hex)."""
    return b"<FEFF" + value.encode("utf-16-be").hex().upper().encode() + b">"


def write_pdf(pngs: Sequence[Path], path: Path, *, dpi: float,
              metadata: Mapping[str, str] | None = None) -> None:
    """Write ``path``: one page per PNG, each ``width / dpi`` by ``height / dpi`` inches."""
    objects: list[bytes] = []  # object k + 1 is objects[k]

    def add(body: bytes) -> int:
        objects.append(body)
        return len(objects)

    catalog = add(b"")  # filled in below, once the page tree exists
    tree = add(b"")
    kids = []
    for png in pngs:
        width, height, space, colours, stream, predicted = png_image(Path(png).read_bytes())
        parms = (f"/DecodeParms << /Predictor 15 /Colors {colours} /BitsPerComponent 8 "
                 f"/Columns {width} >> " if predicted else "")
        image = add(f"<< /Type /XObject /Subtype /Image /Width {width} /Height {height} "
                    f"/ColorSpace {space} /BitsPerComponent 8 /Filter /FlateDecode {parms}"
                    f"/Length {len(stream)} >>\nstream\n".encode() + stream + b"\nendstream")
        w_pt, h_pt = width * 72.0 / dpi, height * 72.0 / dpi
        content = f"q {w_pt:.4f} 0 0 {h_pt:.4f} 0 0 cm /Im0 Do Q".encode()
        contents = add(f"<< /Length {len(content)} >>\nstream\n".encode() + content + b"\nendstream")
        kids.append(add(f"<< /Type /Page /Parent {tree} 0 R /MediaBox [0 0 {w_pt:.4f} {h_pt:.4f}] "
                        f"/Resources << /XObject << /Im0 {image} 0 R >> >> "
                        f"/Contents {contents} 0 R >>".encode()))
    objects[catalog - 1] = f"<< /Type /Catalog /Pages {tree} 0 R >>".encode()
    objects[tree - 1] = (f"<< /Type /Pages /Kids [{' '.join(f'{k} 0 R' for k in kids)}] "
                         f"/Count {len(kids)} >>").encode()
    info = add(b"<< " + b" ".join(b"/" + key.encode() + b" " + _text(str(value))
                                  for key, value in (metadata or {}).items()) + b" >>")
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for number, body in enumerate(objects, 1):
        offsets.append(len(out))
        out += f"{number} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{offset:010d} 00000 n \n".encode() for offset in offsets)
    out += (f"trailer\n<< /Size {len(objects) + 1} /Root {catalog} 0 R /Info {info} 0 R >>\n"
            f"startxref\n{xref}\n%%EOF\n").encode()
    Path(path).write_bytes(bytes(out))
