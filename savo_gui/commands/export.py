"""``savo export RUN_DIR|TREE --out DIR``: write a tree in the formats users asked for.

Formats (``--formats``, comma-separated; default all that apply):

* ``swc``      ``<name>.swc`` (BraVa layout, mm)
* ``treecsv``  ``<name>.tree.csv`` (the run directory's tree.csv format)
* ``vtp``      ``<name>.vtp`` for ParaView (radius, flow, Strahler, MDDSO, territory per segment)
* ``csv``      ``<name>_segments.csv`` and ``<name>_orders.csv`` (morphometry, units in a header)
* ``pov``      ``<name>.pov`` + ``<name>.ini`` POV-Ray scene (``--render`` also runs POV-Ray)
* ``nifti``    ``<name>_territories.nii.gz`` label volume (run directories with a tissue only)

A forest (a run or tree.csv of several inlets) carries its inlets in every format: one
``<name>_<inlet>.swc`` per inlet, the ``inlet`` column of tree.csv and the CSV files, the VTP's
``inlet`` arrays and names, each tree in its inlet's colour in the POV-Ray scene (``--colour
territory``: by named territory), and two volumes, ``<name>_territories.nii.gz`` by inlet and
``<name>_named_territories.nii.gz`` by named territory, each with ITK-SNAP (``_itksnap.txt``),
FSLeyes (``.lut``) and 3D Slicer (``.ctbl``) label tables.

``--mirror`` adds the reflection about the mid-sagittal plane (``--mirror-plane-x-mm``, MNI 0)
for whole-brain pictures: inside the VTP, the POV-Ray scene and the territory volume, and as
``<name>_mirrored.swc``, ``<name>_mirrored.tree.csv`` and ``<name>_mirrored_segments.csv``
beside the one-tree formats (the orders table is the same for both halves). The orders CSV
holds the MRI-emulated tree's table too (rows ``mri_emulated`` = 1) for a generated tree.
"""

from __future__ import annotations

import argparse
import sys
from contextlib import contextmanager
from pathlib import Path

from savo_gui.analysis.mri_emulation import R_C_MM
from savo_gui.commands.analyse import (
    OutputError,
    add_territory_naming_args,
    estimate_output_bytes,
    load_job,
    parse_territory_names,
    prepare_out,
    writing,
)
from savo_gui.io.export import EXPORT_FORMATS, export_tree, safe_stem
from savo_gui.io.povray import VIEWS, PovRayError, render_povray

__all__ = ["register", "run", "FORMATS"]

FORMATS = EXPORT_FORMATS


class _InputError(Exception):
    """The input tree cannot be analysed; ``str()`` is the one line to show."""


@contextmanager
def _input_errors(name):
    try:
        yield
    except ValueError as e:
        raise _InputError(f"{name}: {e}") from e


def run(args: argparse.Namespace) -> int:
    """Entry point of ``savo export``; returns the exit code (2 when an output cannot be
    written: one line names the path and the fix)."""
    try:
        return _run(args)
    except OutputError as e:
        print(f"savo export: error: {e}", file=sys.stderr)
        return 2
    except _InputError as e:
        print(f"savo export: {e}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    formats = [f.strip() for f in args.formats.split(",") if f.strip()]
    bad = sorted(set(formats) - set(FORMATS))
    if bad:
        print(
            f"savo export: unknown format(s) {', '.join(bad)}; choose from {', '.join(FORMATS)}",
            file=sys.stderr,
        )
        return 2
    out = Path(args.out)
    prepare_out(out)
    try:
        job = load_job(Path(args.input), args.q_grey_per_s, args.q_white_per_s)
        names = parse_territory_names(args.name_territory)
    except (ValueError, OSError) as e:
        print(f"savo export: {args.input}: {e}", file=sys.stderr)
        return 2
    tree = job.forest if job.several_inlets else job.tree
    stem = out / safe_stem(args.name or tree.name)
    plane = args.mirror_plane_x_mm if args.mirror else None
    need = estimate_output_bytes(job, formats, copies=2 if plane is not None else 1)
    with writing(out, need), _input_errors(args.input):
        res = export_tree(
            tree,
            stem,
            formats,
            tissue=job.tissue,
            q_grey_per_s=job.q_grey_per_s,
            q_white_per_s=job.q_white_per_s,
            territories=args.territories,
            radius=args.radius,
            mirror_plane_x_mm=plane,
            radius_scale=args.radius_scale,
            colour_by=args.colour,
            view=args.view,
            width=args.width,
            height=args.height,
            legend=args.render if args.legend is None else args.legend,
            r_c_mm=args.r_c_mm,
            seed=args.seed,
            territory_naming=args.territory_naming,
            territory_names=names or None,
        )
    written = list(res.paths)
    if "nifti" in res.skipped and args.formats != ",".join(FORMATS):
        print(f"savo export: {res.skipped['nifti']}: no NIfTI", file=sys.stderr)
    if "pov" in formats and args.render:
        try:
            png, dt = render_povray(res.scene)
        except PovRayError as e:
            print(f"savo export: {e}", file=sys.stderr)
            return 1
        written.append(png)
        print(f"rendered {png} ({args.width}x{args.height}) in {dt:.1f} s")
    for p in written:
        print(p)
    return 0


def register(subparsers) -> argparse.ArgumentParser:
    """Add ``export`` to an argparse subparsers object."""
    p = subparsers.add_parser(
        "export",
        help="write a tree as SWC, tree.csv, VTP, CSV morphometry, POV-Ray or NIfTI territories",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("input", metavar="RUN_DIR|TREE", help="run directory, tree.csv or .swc")
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument("--name", default=None, help="file name stem (default: the tree's name)")
    p.add_argument(
        "--formats",
        default=",".join(FORMATS),
        help=f"comma-separated subset of {','.join(FORMATS)} (default: all)",
    )
    p.add_argument("--territories", type=int, default=3, help="number of territories k")
    add_territory_naming_args(p)
    p.add_argument("--q-grey-per-s", type=float, default=None, help="grey matter q (1/s)")
    p.add_argument("--q-white-per-s", type=float, default=None, help="white matter q (1/s)")
    p.add_argument(
        "--radius",
        choices=("mean", "median"),
        default="mean",
        help="radius of a merged chain of points",
    )
    p.add_argument(
        "--mirror",
        action="store_true",
        help="add the mirror image about the mid-sagittal plane: in the VTP, POV-Ray scene and "
        "NIfTI volume, and as <name>_mirrored.swc, _mirrored.tree.csv and "
        "_mirrored_segments.csv (every format)",
    )
    p.add_argument(
        "--mirror-plane-x-mm",
        type=float,
        default=0.0,
        help="world x of the mid-sagittal plane (MNI: 0)",
    )
    p.add_argument(
        "--colour",
        choices=("territory", "radius", "inlet"),
        default=None,
        help="POV-Ray colours (default: territory for one inlet, inlet for several)",
    )
    p.add_argument(
        "--radius-scale",
        type=float,
        default=1.0,
        help="multiply radii in the POV-Ray scene (the paper's figures: 2)",
    )
    p.add_argument("--view", choices=sorted(VIEWS), default="left", help="POV-Ray camera view")
    p.add_argument("--width", type=int, default=1600, help="picture width (pixels)")
    p.add_argument("--height", type=int, default=1200, help="picture height (pixels)")
    p.add_argument("--render", action="store_true", help="run POV-Ray on the scene")
    p.add_argument(
        "--legend",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="draw a colour key, the anatomical directions and a scale bar in the POV-Ray "
        "picture (default: on with --render)",
    )
    p.add_argument(
        "--r-c-mm",
        type=float,
        default=R_C_MM,
        help="MRI cutoff R_C (mm) of the emulated table in the orders CSV",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the MRI emulation")
    p.set_defaults(func=run)
    return p
