#!/usr/bin/env python3
"""Cuts the Chinese example's font: Noto Sans CJK SC (SIL Open Font License 1.1, the Debian
package fonts-noto-cjk) reduced to the characters the example protocol uses, so the example and
its tests need no system font.

    apt-get install fonts-noto-cjk && pip install fonttools
    python3 protocols/examples/fonts/make_subset.py

Rerun it after changing the texts of zh-expression.toml.
"""
from pathlib import Path

from fontTools import subset
from fontTools.ttLib import TTCollection

here = Path(__file__).parent
protocol = (here.parent / "zh-expression.toml").read_text(encoding="utf-8")
# Every character outside ASCII, and printable ASCII too, so a label mixing both (such as
# "第 1 题") can be drawn by this one font where a renderer takes one font per label.
text = "".join(sorted({c for c in protocol if ord(c) > 0x7F} | {chr(c) for c in range(0x20, 0x7F)}))
collection = TTCollection("/usr/share/fonts/opentype/noto/NotoSansCJK-Regular.ttc")
font = next(f for f in collection.fonts if f["name"].getDebugName(1) == "Noto Sans CJK SC")
options = subset.Options()
options.name_IDs = ["*"]  # keep the copyright and licence records
options.notdef_outline = True
subsetter = subset.Subsetter(options)
subsetter.populate(text=text)
subsetter.subset(font)
out = here / "NotoSansSC-subset.otf"
font.save(out)
print(f"{out}: {len(text)} characters, {out.stat().st_size} bytes")
