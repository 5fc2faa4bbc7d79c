"""Make core/outputs/glyphs.npz: the glyphs the figures write their text with (DejaVu Sans, 48 px em).

    python tools/make_glyphs.py

The figures are drawn with numpy (:mod:`rv_parcellation.core.outputs.canvas`), so the same files come out of
``rvparc`` and out of Blender, which has no plotting library and no font renderer for Python. This script
renders each character once, at a size larger than any figure uses, with FreeType (matplotlib's copy, a
development tool only) and stores the anti-aliased coverage and the metrics. DejaVu Sans is under the
Bitstream Vera licence (see core/outputs/GLYPHS_LICENSE.txt); the file keeps its copyright notice.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

EM_PX = 48
# ASCII, the signs the figures use, and the Latin letters of names (Latin-1 and Latin Extended-A: "Patiënt",
# "Łódź", "Şule"), in DejaVu Sans; other characters are drawn as "?"
CHARACTERS = "".join(dict.fromkeys("".join(chr(c) for c in range(32, 127)) + "°±×−–—‘’“”·²³µλεωΔ…"
                                   + "".join(chr(c) for c in range(0xC0, 0x180))))
OUT = Path(__file__).resolve().parents[1] / "core" / "outputs" / "glyphs.npz"


def main() -> None:
    import matplotlib.ft2font as ft
    from matplotlib import font_manager

    font = ft.FT2Font(font_manager.findfont("DejaVu Sans"))
    font.set_size(EM_PX, 72)
    bitmaps, metrics = [], []
    for character in CHARACTERS:
        glyph = font.load_char(ord(character))
        font.set_text(character, 0.0)
        font.draw_glyphs_to_bitmap(antialiased=True)
        bitmap = np.asarray(font.get_image(), dtype=np.uint8)
        if character == " " or bitmap.size == 0:
            bitmap = np.zeros((1, 1), dtype=np.uint8)
        bitmaps.append(bitmap)
        metrics.append((glyph.horiBearingX / 64, glyph.horiBearingY / 64, glyph.horiAdvance / 64))
    height = max(b.shape[0] for b in bitmaps)
    x0 = np.cumsum([0] + [b.shape[1] + 1 for b in bitmaps[:-1]])
    atlas = np.zeros((height, int(x0[-1] + bitmaps[-1].shape[1])), dtype=np.uint8)
    for x, bitmap in zip(x0, bitmaps):
        atlas[:bitmap.shape[0], x:x + bitmap.shape[1]] = bitmap
    boxes = np.array([(x, b.shape[1], b.shape[0]) for x, b in zip(x0, bitmaps)], dtype=np.int32)
    np.savez_compressed(OUT, characters=np.array(CHARACTERS), atlas=atlas, boxes=boxes,
                        metrics=np.array(metrics, dtype=np.float32), em_px=np.int32(EM_PX),
                        ascender_px=np.float32(font.ascender / font.units_per_EM * EM_PX),
                        descender_px=np.float32(-font.descender / font.units_per_EM * EM_PX),
                        notice=np.array("DejaVu Sans; Copyright (c) 2003 by Bitstream, Inc. All Rights Reserved. "
                                        "Bitstream Vera is a trademark of Bitstream, Inc. DejaVu changes are in "
                                        "public domain. See GLYPHS_LICENSE.txt."))
    print(f"{OUT}: {len(CHARACTERS)} glyphs, atlas {atlas.shape}, {OUT.stat().st_size / 1024:.0f} KB")


if __name__ == "__main__":
    main()
