"""Write the named suite tissues' (default: every one's) inputs for svv (``svv-input.npz``:
labels, affine, root_mm) and its ``tissue.nii.gz`` into OUT/NAME/ (run with the project's
Python): ``python bench/suite_inputs.py [OUT [NAME ...]]``, OUT default bench/results/suite."""

import sys
from pathlib import Path

import numpy as np

from savo_gui.commands.suite import SUITE, make_tissue
from savo_gui.io.volumes import save_labels_nifti

out = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parent / "results" / "suite")
for name in sys.argv[2:] or SUITE:  # the tissues named, default every one
    t = SUITE[name]
    d = out / name
    d.mkdir(parents=True, exist_ok=True)
    tis = make_tissue(t)
    root = np.asarray(t.root_mm, float)
    np.savez(d / "svv-input.npz", labels=tis.labels, affine=tis.affine, root_mm=root)
    if t.shape != "mni":
        save_labels_nifti(tis, d / "tissue.nii.gz")
    print(f"{name}: {tis.shape} voxels, N_end {t.n_end}, inputs in {d}")
