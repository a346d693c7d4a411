"""Report the size of a built SAVO Studio bundle: total, packed, and the largest parts.

Run by ``packaging/build``; also usable alone::

    python packaging/report.py packaging/dist/SAVO-Studio --tarball packaging/dist/*.tar.gz
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

__all__ = ["bundle_size", "largest_parts", "main"]

MiB = 1024 * 1024


def bundle_size(folder: Path) -> int:
    """Bytes of every regular file under ``folder`` (links are not followed nor counted)."""
    return sum(p.lstat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink())


def largest_parts(folder: Path, n: int = 12) -> list[tuple[str, int]]:
    """The ``n`` largest first-level entries of the bundle's ``_internal`` folder, in bytes
    (a package folder such as ``vtkmodules`` counts with everything inside it)."""
    internal = folder / "_internal"
    sizes: Counter = Counter()
    for p in internal.rglob("*"):
        if p.is_file() and not p.is_symlink():
            sizes[p.relative_to(internal).parts[0]] += p.lstat().st_size
    return sizes.most_common(n)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle", type=Path)
    ap.add_argument("--tarball", type=Path)
    ap.add_argument("--pyinstaller-seconds", type=float)
    ap.add_argument("--kernels-seconds", type=float, help="compiling the shipped kernels")
    ap.add_argument("--total-seconds", type=float)
    ap.add_argument("--json", type=Path, help="also write the report here")
    args = ap.parse_args(argv)
    if not (args.bundle / "savo").is_file():
        print(f"report: {args.bundle} holds no bundle (no savo executable)", file=sys.stderr)
        return 1
    report = {
        "bundle": str(args.bundle),
        "bundle_bytes": bundle_size(args.bundle),
        "largest_parts": dict(largest_parts(args.bundle)),
    }
    if args.tarball:
        report["tarball"] = str(args.tarball)
        report["tarball_bytes"] = args.tarball.stat().st_size
    for key in ("pyinstaller_seconds", "kernels_seconds", "total_seconds"):
        if getattr(args, key) is not None:
            report[key] = getattr(args, key)

    print(f"bundle   {args.bundle}: {report['bundle_bytes'] / MiB:.0f} MiB")
    if args.tarball:
        print(f"tarball  {args.tarball}: {report['tarball_bytes'] / MiB:.0f} MiB")
    print("largest parts of _internal/:")
    for name, size in report["largest_parts"].items():
        print(f"  {size / MiB:7.1f} MiB  {name}")
    if args.total_seconds is not None:
        t = args.total_seconds
        pyi = args.pyinstaller_seconds
        pyi_note = f" (PyInstaller {pyi / 60:.1f} min)" if pyi is not None else ""
        if args.kernels_seconds is not None:
            pyi_note += f", kernels compiled in {args.kernels_seconds:.0f} s"
        print(f"build time {t / 60:.1f} min{pyi_note}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
