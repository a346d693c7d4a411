"""Which label convention a map follows is decided only when exactly one fits cleanly.

A map fitting neither SAVO's 0/1/2 nor FreeSurfer's aseg/SynthSeg labels (e.g. {0, 1, 2, 3,
255}: 1 and 2 say SAVO, 3 and 255 say FreeSurfer) used to load as FreeSurfer with label 1
silently outside; it is refused, listing every value with its voxels and ml and the
``grey_labels=`` / ``white_labels=`` to give instead (docs/io.md, "Which convention").
"""

from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest

from savo_gui.cli import main
from savo_gui.core.tissue import TissueError
from savo_gui.io.errors import SegmentationError
from savo_gui.io.image import Volume
from savo_gui.io.segmentation import (
    FREESURFER_CORTEX_PARCELS,
    FREESURFER_GREY,
    FREESURFER_OUTSIDE,
    FREESURFER_WHITE,
    tissue_from_labels,
)
from savo_gui.io.volumes import load_tissue

VOXEL_ML = 8e-3  # 2 mm voxels

#: a genuine FreeSurfer 7 aseg.mgz's label values
ASEG = [0, 2, 3, 4, 5, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 24, 26, 28, 30, 31, 41, 42]
ASEG += [43, 44, 46, 47, 49, 50, 51, 52, 53, 54, 58, 60, 62, 63, 72, 77, 85]
ASEG += [251, 252, 253, 254, 255]


def _map(counts: dict[int, int], shape=(20, 20, 20)) -> np.ndarray:
    """A label map holding each value on its count of voxels (the rest 0), in blocks."""
    data = np.zeros(int(np.prod(shape)), np.int32)
    at = 0
    for v, n in counts.items():
        data[at : at + n] = v
        at += n
    assert at <= data.size
    return data.reshape(shape)


def _aff():
    return np.diag([2.0, 2.0, 2.0, 1.0])


#: the issue's map: label 3 holds 2.0 ml, 2 and 255 15.0 ml, label 1 23 ml
AMBIGUOUS = {3: 250, 2: 1500, 255: 375, 1: 2875}


def test_a_map_fitting_neither_convention_is_refused_listing_values_and_volumes(tmp_path):
    data = _map(AMBIGUOUS)
    p = tmp_path / "odd.nii.gz"
    nib.save(nib.Nifti1Image(data.astype(np.uint8), _aff()), p)
    with pytest.raises(SegmentationError) as info:
        load_tissue(p)
    msg = str(info.value)
    assert isinstance(info.value, TissueError)
    assert msg.startswith(f"{p}: ")
    assert "\n" not in msg
    assert "[0, 1, 2, 3, 255]" in msg
    n0 = data.size - sum(AMBIGUOUS.values())
    for v, n in {0: n0, **AMBIGUOUS}.items():
        assert f"{v}: {n} voxels ({n * VOXEL_ML:.1f} ml)" in msg, (v, msg)
    # why neither fits, and what to give instead
    assert "value 1 is not" in msg and "3, 255 are not SAVO" in msg
    assert "--grey-labels 3 --white-labels 2,255" in msg
    assert "--grey-labels 1 --white-labels 2" in msg
    assert "relabel" in msg
    # what the message suggests does load
    t = load_tissue(p, grey_labels=[3], white_labels=[2, 255])
    assert t.grey_ml == pytest.approx(2.0) and t.white_ml == pytest.approx(15.0)


@pytest.mark.parametrize(
    "extra",
    [
        {1: 30},  # SAVO's grey value inside a FreeSurfer map
        {999: 30},  # a value of no convention
        {6: 30},  # a FreeSurfer lookup-table label aseg never writes
    ],
)
def test_a_freesurfer_map_with_a_foreign_value_is_refused_naming_it(extra):
    counts = {v: 20 for v in ASEG if v} | extra
    vol = Volume(_map(counts), _aff(), "aseg+")
    with pytest.raises(SegmentationError) as info:
        tissue_from_labels(vol)
    (v,) = extra
    assert f"{v}: 30 voxels (0.24 ml)" in str(info.value)
    assert f"value {v} is not a FreeSurfer" in str(info.value)


def test_savo_run_refuses_an_ambiguous_map_in_one_line(tmp_path, capsys):
    p = tmp_path / "odd.nii.gz"
    nib.save(nib.Nifti1Image(_map(AMBIGUOUS).astype(np.uint8), _aff()), p)
    code = main(["run", "--tissue", str(p), "--root", "0", "0", "0", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("savo: error: "), err
    assert "Traceback" not in err and "--grey-labels" in err
    assert not (tmp_path / "r" / "params.toml").exists()


def test_a_genuine_aseg_still_loads_with_the_freesurfer_defaults():
    rng = np.random.default_rng(0)
    data = rng.choice(np.array(ASEG), (16, 16, 16))
    t = tissue_from_labels(Volume(data.astype(np.int32), _aff(), "aseg"))
    np.testing.assert_array_equal(t.labels == 1, np.isin(data, FREESURFER_GREY))
    np.testing.assert_array_equal(t.labels == 2, np.isin(data, FREESURFER_WHITE))
    assert set(ASEG) <= {0, *FREESURFER_GREY, *FREESURFER_WHITE, *FREESURFER_OUTSIDE}


def test_synthseg_labels_load_and_one_hemisphere_of_an_aseg_loads():
    synthseg = [0, 2, 3, 4, 5, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 24, 26, 28]
    synthseg += [41, 42, 43, 44, 46, 47, 49, 50, 51, 52, 53, 54, 58, 60]
    t = tissue_from_labels(Volume(_map({v: 10 for v in synthseg if v}), _aff(), "synthseg"))
    assert t.grey_ml == pytest.approx(18 * 10 * VOXEL_ML)
    left = {2: 40, 3: 50, 4: 5, 10: 7}
    t = tissue_from_labels(Volume(_map(left), _aff(), "left aseg"))
    assert t.grey_ml == pytest.approx(57 * VOXEL_ML) and t.white_ml == pytest.approx(40 * VOXEL_ML)


def test_aparc_aseg_cortical_parcels_are_grey():
    # aparc+aseg (and SynthSeg --parc) replace the cortex labels 3/42 by parcels 1000+/2000+
    counts = {v: 20 for v in ASEG if v not in (0, 3, 42)} | {1001: 30, 1035: 30, 2024: 30}
    t = tissue_from_labels(Volume(_map(counts), _aff(), "aparc+aseg"))
    n_grey = 20 * len(set(FREESURFER_GREY) - {3, 42}) + 90
    assert t.grey_ml == pytest.approx(n_grey * VOXEL_ML)
    assert {1000, 1035, 2000, 2035, 11101, 12175} <= set(FREESURFER_CORTEX_PARCELS)


def test_a_clean_0_1_2_map_loads_as_savo_labels():
    data = _map({1: 300, 2: 200})
    t = tissue_from_labels(Volume(data.astype(np.uint8), _aff(), "savo"))
    np.testing.assert_array_equal(t.labels, data)


def test_a_long_list_of_values_is_shortened_but_counted():
    counts = {v: 3 for v in range(300, 400)}
    with pytest.raises(SegmentationError) as info:
        tissue_from_labels(Volume(_map(counts), _aff(), "atlas"))
    msg = str(info.value)
    assert (
        "; 0: " not in msg
        and "300: 3 voxels" in msg
        and "359: 3 voxels" in msg
        and "and 41 more values (7820 voxels)" in msg
    )
    assert "--grey-labels" in msg and "--white-labels" in msg
