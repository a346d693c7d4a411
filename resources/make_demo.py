"""Regenerate resources/demo/ (the embedded demos) from public sources.

    .venv/bin/python resources/make_demo.py [--vessels PATH] [--out DIR]

Inputs
------
- nilearn's copy of the MNI ICBM152 2009a symmetric grey/white probability templates
  (``nilearn/datasets/data/mni_icbm152_{gm,wm}_tal_nlin_sym_09a_converted.nii.gz``; nilearn is a
  development dependency, the files ship inside the package, no network).
- The braincharter population TOF vessel map ``braincharter_mean_Ved_ToF_Thresh.nii.gz``
  (Bernier, Cunnane & Whittingstall 2018; GPL-3.0), by default from ``<repo>/../shared/data/tof``.

Outputs (resources/demo/)
-------------------------
- tissue_mni152_2009a_sym_left_2mm.nii.gz: uint8 labels 0/1/2, left hemisphere, 2 mm, cropped.
- angiogram_braincharter_left_1mm.nii.gz: the vessel map on the tissue grid refined x2 (1 mm),
  uint8 = round(255 * fraction of subjects).
- tissue_mni152_2009a_sym_whole_2mm.nii.gz, angiogram_braincharter_whole_1mm.nii.gz: the same
  for the whole brain (both hemispheres, cerebellum, brain stem).
- demo.json: root, sources, rule, volumes (top level: the left hemisphere; "whole-brain": the
  whole brain and its three inlets, located on its angiogram by
  savo_gui.io.demo.locate_inlet); LICENSE-MNI.txt, LICENSE-angiogram.txt. README.md is
  written by hand.

The output is deterministic: running it again gives the same labels and voxel values.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import nibabel as nib
import numpy as np

# the savo_gui of the repository this script is in, not whichever one the venv installed
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from savo_gui.io.demo import (
    DEMO_FILES,
    DEMO_ROOT_MM,
    INLET_SEARCH_RADIUS_MM,
    WHOLE_BRAIN_INLET_PRIORS_MM,
    build_demo_angiogram,
    build_demo_tissue,
    locate_inlet,
)
from savo_gui.io.root import check_root
from savo_gui.io.volumes import save_labels_nifti

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
GPL3_TEXT = Path("/usr/share/common-licenses/GPL-3")

MNI_NOTICE = """\
MNI ICBM152 2009a symmetric template (derived label map)

The files tissue_mni152_2009a_sym_left_2mm.nii.gz and tissue_mni152_2009a_sym_whole_2mm.nii.gz
in this folder are derived from the grey and white matter probability maps of the MNI ICBM
2009a Nonlinear Symmetric template (mni_icbm152_gm_tal_nlin_sym_09a,
mni_icbm152_wm_tal_nlin_sym_09a), as distributed with nilearn (nilearn/datasets/data/,
"_converted" versions). They were thresholded at p = 0.5, cut to the left hemisphere (world
x < 0; the first file only) and downscaled to 2 mm (see README.md).

References: Fonov, Evans, McKinstry, Almli & Collins (2009), NeuroImage 47:S102; Fonov,
Evans, Botteron, Almli, McKinstry, Collins & BDCG (2011), NeuroImage 54:313-327.

Licence notice (from templateflow's tpl-MNI152NLin2009aSym/LICENSE):

Copyright (C) 1993-2004 Louis Collins, McConnell Brain Imaging Centre, Montreal Neurological
Institute, McGill University. Permission to use, copy, modify, and distribute this software
and its documentation for any purpose and without fee is hereby granted, provided that the
above copyright notice appear in all copies. The authors and McGill University make no
representations about the suitability of this software for any purpose. It is provided "as
is" without express or implied warranty.
"""

ANGIO_NOTICE = """\
Demo angiogram: braincharter population TOF vessel map (derivative), GPL-3.0

The files angiogram_braincharter_left_1mm.nii.gz and angiogram_braincharter_whole_1mm.nii.gz
in this folder are derivatives of braincharter_mean_Ved_ToF_Thresh.nii.gz from the GitHub
repository braincharter/vasculature (folder Template_MNI_2018_41_subjects/, commit fcaeb5e,
2018): at each voxel, the fraction of 41 healthy subjects whose thresholded TOF vesselness map
holds a vessel, in MNI space (0.6 mm). Each derivative was resampled (trilinear) onto a 1 mm
grid over the box of a demo tissue (the left hemisphere; the whole brain) and stored as
uint8 = round(255 * fraction); they were made by resources/make_demo.py.

Source: Bernier M, Cunnane SC, Whittingstall K (2018). "The morphology of the human
cerebrovascular system." Human Brain Mapping 39(12):4962-4975. doi:10.1002/hbm.24337.

Licence: the source repository's README states that it is distributed under the GNU General
Public License, version 3 (GPL-3.0). These derivatives are distributed under the same
licence, as separate data files; it is not part of SAVO Studio's BSD-3-Clause code. The full text of
the GPL-3.0 follows.

These data files are distributed in the hope that they will be useful, but WITHOUT ANY
WARRANTY; without even the implied warranty of MERCHANTABILITY or FITNESS FOR A PARTICULAR PURPOSE. See
the GNU General Public License for more details.

------------------------------------------------------------------------------------------
"""


def _nilearn_template(kind: str) -> Path:
    import nilearn.datasets  # development dependency

    p = Path(nilearn.datasets.__file__).parent / "data"
    f = p / f"mni_icbm152_{kind}_tal_nlin_sym_09a_converted.nii.gz"
    if not f.is_file():
        raise SystemExit(f"nilearn does not ship {f.name} (looked in {p})")
    return f


def _sha256(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


RULE = (
    "grey if p_grey >= 0.5 and p_grey >= p_white; white if p_white >= 0.5 and p_white > p_grey "
    "(1 mm); {keep}2 mm by 2x2x2 majority (tissue where >= 4 of 8 are tissue, the more frequent "
    "of grey/white, grey on a tie); cropped to the tissue + 2 voxels"
)

INLET_METHOD = (
    "savo_gui.io.demo.locate_inlet: in the ball of radius {r:g} mm around the prior (the "
    "position measured by eye in shared/data/PROVENANCE.md), the voxels at the ball's "
    "maximum angiogram value; of their 26-connected pieces the one holding the such voxel "
    "nearest the prior; the voxel of that piece nearest its centroid"
)


def _write_angiogram(angio, path: Path) -> Path:
    img = nib.Nifti1Image(angio.data, angio.affine)
    img.set_sform(angio.affine, code=4)  # MNI
    img.set_qform(angio.affine, code=4)
    img.header.set_xyzt_units("mm")
    img.header["descrip"] = b"braincharter vessel fraction x255, GPL-3.0"
    img.set_data_dtype(np.uint8)
    nib.save(img, path)
    return path


def _tissue_meta(tissue, vols, path: Path, keep: str, sources) -> dict:
    return {
        "file": path.name,
        "shape": list(tissue.shape),
        "voxel_mm": [float(v) for v in tissue.voxel_size_mm],
        "origin_mm": [float(v) for v in tissue.voxel_to_world_mm([0, 0, 0])],
        "rule": RULE.format(keep=keep),
        "sources": [s.name for s in sources],
        "volumes_ml": vols,
        "notice": DEMO_FILES["notice_tissue"],
        "sha256": _sha256(path),
    }


def _angiogram_meta(angio, path: Path) -> dict:
    return {
        "file": path.name,
        "shape": list(angio.shape),
        "voxel_mm": [float(v) for v in angio.voxel_size_mm],
        "values": "uint8 = round(255 * fraction of 41 subjects with a vessel)",
        "scale": 255,
        "source": "braincharter/vasculature Template_MNI_2018_41_subjects/"
        "braincharter_mean_Ved_ToF_Thresh.nii.gz (commit fcaeb5e)",
        "licence": "GPL-3.0",
        "notice": DEMO_FILES["notice_angiogram"],
        "sha256": _sha256(path),
    }


def _inlets(angio, tissue) -> list[dict]:
    """The whole brain's inlets, located on its angiogram (uint8) from the priors."""
    p99 = float(np.percentile(angio.data, 99))
    out = []
    for name, prior in WHOLE_BRAIN_INLET_PRIORS_MM:
        xyz, value = locate_inlet(angio, prior, INLET_SEARCH_RADIUS_MM)
        check = check_root(tissue, xyz)
        out.append(
            {
                "name": name,
                "xyz_mm": [round(float(v), 3) for v in xyz],
                "prior_mm": list(prior),
                "search_radius_mm": INLET_SEARCH_RADIUS_MM,
                "moved_from_prior_mm": round(float(np.linalg.norm(xyz - np.asarray(prior))), 2),
                "angiogram_value": round(value / 255.0, 4),
                "angiogram_p99": round(p99 / 255.0, 4),
                "where": check.label,
                "nearest_tissue_mm": round(float(check.distance_mm), 2),
                "located_by": INLET_METHOD.format(r=INLET_SEARCH_RADIUS_MM),
            }
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--vessels",
        type=Path,
        default=REPO.parent / "shared" / "data" / "tof" / "braincharter_mean_Ved_ToF_Thresh.nii.gz",
    )
    ap.add_argument("--out", type=Path, default=HERE / "demo")
    args = ap.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    if not args.vessels.is_file():
        raise SystemExit(f"vessel map not found: {args.vessels}")
    if not GPL3_TEXT.is_file():
        raise SystemExit(f"the GPL-3.0 text is needed for the notice: {GPL3_TEXT} is missing")

    gm, wm = _nilearn_template("gm"), _nilearn_template("wm")
    tissue, vols = build_demo_tissue(gm, wm, threshold=0.5, voxel_mm=2.0, side="left")
    tpath = save_labels_nifti(tissue, out / DEMO_FILES["tissue"])
    angio = build_demo_angiogram(args.vessels, tissue, refine=2)
    apath = _write_angiogram(angio, out / DEMO_FILES["angiogram"])

    whole, whole_vols = build_demo_tissue(gm, wm, threshold=0.5, voxel_mm=2.0, side=None)
    wtpath = save_labels_nifti(whole, out / DEMO_FILES["tissue_whole_brain"])
    wangio = build_demo_angiogram(args.vessels, whole, refine=2)
    wapath = _write_angiogram(wangio, out / DEMO_FILES["angiogram_whole_brain"])
    inlets = _inlets(wangio, whole)

    (out / DEMO_FILES["notice_tissue"]).write_text(MNI_NOTICE, encoding="utf-8")
    (out / DEMO_FILES["notice_angiogram"]).write_text(
        ANGIO_NOTICE + GPL3_TEXT.read_text(encoding="utf-8"), encoding="utf-8"
    )
    meta = {
        "description": "SAVO Studio demo: MNI152 2009a symmetric, left hemisphere, 2 mm",
        "root_mm": list(DEMO_ROOT_MM),
        "root_note": "left ICA terminus / M1 origin, MNI mm, measured on the braincharter "
        "TOF vessel map (vessel fraction 1.0 there)",
        "tissue": _tissue_meta(tissue, vols, tpath, "keep world x < 0; ", (gm, wm)),
        "angiogram": _angiogram_meta(angio, apath),
        "whole-brain": {
            "description": "SAVO Studio demo: MNI152 2009a symmetric, whole brain (both "
            "hemispheres, cerebellum, brain stem), 2 mm",
            "inlets": inlets,
            "inlets_note": "the first inlet is the default root; MNI mm; angiogram_value is "
            "the vessel fraction (0..1) at the inlet's voxel, angiogram_p99 the 99th "
            "percentile of the whole angiogram",
            "tissue": _tissue_meta(whole, whole_vols, wtpath, "", (gm, wm)),
            "angiogram": _angiogram_meta(wangio, wapath),
        },
    }
    (out / DEMO_FILES["metadata"]).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    for t, a in ((tissue, angio), (whole, wangio)):
        print(t.summary())
        print(f"angiogram {a.shape}, coverage {a.meta.get('coverage', 0):.3f}")
    for i in inlets:
        print(
            f"{i['name']}: {i['xyz_mm']} mm, vessel fraction {i['angiogram_value']}, "
            f"{i['where']}, {i['nearest_tissue_mm']} mm from tissue"
        )
    total = sum(f.stat().st_size for f in out.iterdir() if f.is_file())
    print(f"resources/demo: {total / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
