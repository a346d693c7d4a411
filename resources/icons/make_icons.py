"""Render the PNG sizes of the application icon from savo-studio.svg (Qt's SVG renderer).

    python resources/icons/make_icons.py

The sizes are the freedesktop hicolor theme's usual ones; packaging/build installs each as
share/icons/hicolor/<n>x<n>/apps/savo-studio.png in the bundle.
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PySide6.QtCore import Qt
from PySide6.QtGui import QGuiApplication, QImage, QPainter
from PySide6.QtSvg import QSvgRenderer

#: the PNG sizes, in pixels (the fast packaging test checks each file against this list)
SIZES = (16, 22, 24, 32, 48, 64, 128, 256, 512)
HERE = Path(__file__).resolve().parent
SVG = HERE / "savo-studio.svg"


def render(size: int, out: Path) -> None:
    renderer = QSvgRenderer(str(SVG))
    if not renderer.isValid():
        raise SystemExit(f"make_icons: {SVG} is not a valid SVG")
    img = QImage(size, size, QImage.Format.Format_ARGB32)
    img.fill(Qt.GlobalColor.transparent)
    p = QPainter(img)
    p.setRenderHint(QPainter.RenderHint.Antialiasing)
    renderer.render(p)
    p.end()
    if not img.save(str(out), "PNG"):
        raise SystemExit(f"make_icons: cannot write {out}")


def main() -> int:
    app = QGuiApplication.instance() or QGuiApplication(sys.argv[:1])  # noqa: F841
    for n in SIZES:
        out = HERE / f"savo-studio-{n}.png"
        render(n, out)
        print(out.relative_to(HERE.parents[1]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
