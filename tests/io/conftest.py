"""Fixtures for the io tests: where the shared data and nilearn's templates are, and small
synthetic volumes.

Shared data are found relative to the repository (``<repo>/../shared/data``), as CI clones the
repository into another folder with ``shared/`` beside it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SHARED_DATA = (REPO / ".." / "shared" / "data").resolve()
TOF_DIR = SHARED_DATA / "tof"
VESSEL_MAP = TOF_DIR / "braincharter_mean_Ved_ToF_Thresh.nii.gz"
TOF_CROP = TOF_DIR / "topcow_example_input_dummy_mra.mha"
SVV_TISSUE = SHARED_DATA / "peers" / "svv_mni_left_2mm_4000" / "tissue.nii.gz"


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"shared data not found at {path} (expected <repo>/../shared/data)")
    return path


@pytest.fixture(scope="session")
def tof_dir() -> Path:
    return _need(TOF_DIR)


@pytest.fixture(scope="session")
def tof_crop_path() -> Path:
    return _need(TOF_CROP)


@pytest.fixture(scope="session")
def vessel_map_path() -> Path:
    return _need(VESSEL_MAP)


@pytest.fixture(scope="session")
def svv_tissue_path() -> Path:
    return _need(SVV_TISSUE)


@pytest.fixture(scope="session")
def vessel_map(vessel_map_path):
    from savo_gui.io.image import read_volume

    return read_volume(vessel_map_path)


@pytest.fixture(scope="session")
def mni_templates() -> dict[str, Path]:
    """nilearn's MNI ICBM152 2009a symmetric templates (shipped inside the package)."""
    datasets = pytest.importorskip("nilearn.datasets", reason="nilearn (dev dependency) missing")
    d = Path(datasets.__file__).parent / "data"
    out = {k: d / f"mni_icbm152_{k}_tal_nlin_sym_09a_converted.nii.gz" for k in ("gm", "wm", "t1")}
    for p in out.values():
        if not p.is_file():
            pytest.skip(f"nilearn does not ship {p.name}")
    return out


@pytest.fixture(scope="session")
def mni_tissue_1mm(mni_templates):
    """Whole-brain MNI grey/white at 1 mm, p >= 0.5 (through the code under test)."""
    from savo_gui.io.image import read_volume
    from savo_gui.io.segmentation import tissue_from_probabilities

    return tissue_from_probabilities(
        read_volume(mni_templates["gm"]), read_volume(mni_templates["wm"]), 0.5
    )


@pytest.fixture(scope="session")
def mni_tissue_2mm(mni_tissue_1mm):
    from savo_gui.io.resample import downscale_labels

    return downscale_labels(mni_tissue_1mm, 2.0)
