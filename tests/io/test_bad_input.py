"""Bad input gets a clear message naming the file and what is wrong, never a traceback:
every failure is an InputError (a TissueError, a ValueError) with a useful str()."""

from __future__ import annotations

import gzip
import warnings

import nibabel as nib
import numpy as np
import pytest
from mri_synth import two_class_labels

from savo_gui.core.tissue import Tissue, TissueError
from savo_gui.io.angiogram import load_angiogram
from savo_gui.io.errors import (
    GeometryError,
    ImageReadError,
    InputError,
    InputWarning,
    SegmentationError,
)
from savo_gui.io.image import Volume, read_volume
from savo_gui.io.root import check_root
from savo_gui.io.segmentation import tissue_from_t1
from savo_gui.io.volumes import load_labels_nifti, load_tissue


def _save(path, data, affine=None):
    nib.save(nib.Nifti1Image(np.asarray(data), np.eye(4) if affine is None else affine), path)
    return path


def _raises(exc, path_text, *phrases):
    """Context: raises ``exc`` whose message names ``path_text`` and every phrase."""

    class _Ctx:
        def __enter__(self):
            self.cm = pytest.raises(exc)
            self.info = self.cm.__enter__()
            return self.info

        def __exit__(self, *a):
            out = self.cm.__exit__(*a)
            msg = str(self.info.value)
            assert isinstance(self.info.value, InputError | TissueError)
            assert isinstance(self.info.value, ValueError)
            if path_text:
                assert str(path_text) in msg, msg
            for ph in phrases:
                assert ph.lower() in msg.lower(), msg
            assert "Traceback" not in msg
            return out

    return _Ctx()


@pytest.fixture
def tissue():
    lab, aff = two_class_labels()
    return Tissue(lab, aff, name="phantom")


def test_a_text_file_named_nii_gz_is_refused_as_not_an_image(tmp_path):
    p = tmp_path / "notes.nii.gz"
    p.write_text("this is not an image\n")
    with _raises(ImageReadError, p, "not a readable"):
        read_volume(p)


def test_a_text_file_named_mha_is_refused_as_not_an_image(tmp_path):
    p = tmp_path / "notes.mha"
    p.write_text("hello\n")
    with _raises(ImageReadError, p, "not a readable"):
        read_volume(p)


def test_a_missing_file_and_an_unknown_format_are_named(tmp_path):
    with _raises(ImageReadError, tmp_path / "nope.nii.gz", "no such file"):
        read_volume(tmp_path / "nope.nii.gz")
    p = tmp_path / "scan.dcm"
    p.write_bytes(b"\0" * 200)
    with _raises(ImageReadError, p, "unknown image format", ".nii.gz"):
        read_volume(p)


def test_a_truncated_nii_gz_is_refused_as_truncated_or_corrupt(tmp_path):
    full = _save(tmp_path / "full.nii.gz", np.random.default_rng(0).random((30, 30, 30)))
    blob = full.read_bytes()
    cut = tmp_path / "cut.nii.gz"
    cut.write_bytes(blob[: len(blob) // 2])
    with _raises(ImageReadError, cut, "truncated or corrupt"):
        read_volume(cut)
    # a gzip stream cut before the header ends
    short = tmp_path / "short.nii.gz"
    short.write_bytes(gzip.compress(b"\x5c\x01\x00\x00" + b"\0" * 100))
    with _raises(ImageReadError, short, "not a readable"):
        read_volume(short)


def test_a_4d_series_is_refused_with_the_number_of_volumes(tmp_path):
    p = _save(tmp_path / "series.nii.gz", np.zeros((5, 6, 7, 3), np.float32))
    with _raises(ImageReadError, p, "4-D", "3 volumes"):
        read_volume(p)


def test_a_2d_image_is_refused(tmp_path):
    p = _save(tmp_path / "slice.nii.gz", np.zeros((5, 6), np.float32))
    with _raises(ImageReadError, p, "2-D"):
        read_volume(p)
    q = _save(tmp_path / "slab.nii.gz", np.zeros((5, 6, 1), np.float32))
    with _raises(ImageReadError, q, "2-D"):
        read_volume(q)


def test_an_all_zero_segmentation_is_refused(tmp_path):
    p = _save(tmp_path / "zeros.nii.gz", np.zeros((8, 8, 8), np.uint8))
    with _raises(SegmentationError, p, "no tissue"):
        load_tissue(p)


def test_a_one_label_segmentation_is_refused_naming_the_missing_class(tmp_path):
    lab = np.zeros((8, 8, 8), np.uint8)
    lab[2:6, 2:6, 2:6] = 1
    p = _save(tmp_path / "mask.nii.gz", lab)
    with _raises(SegmentationError, p, "only one tissue class", "no white"):
        load_tissue(p)
    lab[lab == 1] = 2
    q = _save(tmp_path / "white_only.nii.gz", lab)
    with _raises(SegmentationError, q, "no grey"):
        load_tissue(q)


def test_unknown_label_values_are_refused_listing_them(tmp_path):
    lab = np.zeros((8, 8, 8), np.uint8)
    lab[2:4] = 5
    lab[4:6] = 9
    p = _save(tmp_path / "odd.nii.gz", lab)
    with _raises(SegmentationError, p, "[0, 5, 9]", "--grey-labels"):
        load_tissue(p)


def test_probability_maps_of_different_shapes_are_refused_naming_both(tmp_path):
    g = _save(tmp_path / "c1.nii.gz", np.full((8, 8, 8), 0.9, np.float32))
    w = _save(tmp_path / "c2.nii.gz", np.full((8, 8, 9), 0.1, np.float32))
    with _raises(GeometryError, g, "different shapes", str(w)):
        load_tissue((g, w))


def test_probability_maps_with_different_affines_are_refused_naming_both(tmp_path):
    shifted = np.eye(4)
    shifted[0, 3] = 5.0
    g = _save(tmp_path / "c1.nii.gz", np.full((8, 8, 8), 0.9, np.float32))
    w = _save(tmp_path / "c2.nii.gz", np.full((8, 8, 8), 0.1, np.float32), shifted)
    with _raises(GeometryError, g, "different affines", str(w)):
        load_tissue((g, w))


def test_an_intensity_image_given_as_probabilities_is_refused(tmp_path):
    g = _save(tmp_path / "t1.nii.gz", np.full((8, 8, 8), 300.0, np.float32))
    w = _save(tmp_path / "c2.nii.gz", np.full((8, 8, 8), 0.1, np.float32))
    with _raises(SegmentationError, g, "0..1"):
        load_tissue((g, w))


def test_a_tof_that_does_not_overlap_the_tissue_is_refused(tmp_path, tissue):
    far = np.eye(4)
    far[:3, 3] = (500.0, 500.0, 500.0)
    p = _save(tmp_path / "tof.nii.gz", np.ones((10, 10, 10), np.float32), far)
    with _raises(GeometryError, p, "does not overlap"):
        load_angiogram(p, tissue)


def test_nan_intensities_are_refused_in_t1_probabilities_and_angiogram(tmp_path, tissue):
    rng = np.random.default_rng(0)
    data = rng.normal(100, 10, (8, 8, 8)).astype(np.float32)
    data[3, 3, 3] = np.nan
    t1 = _save(tmp_path / "t1.nii.gz", data)
    mask = _save(tmp_path / "mask.nii.gz", np.ones((8, 8, 8), np.uint8))
    with _raises(SegmentationError, t1, "NaN"):
        tissue_from_t1(read_volume(t1), read_volume(mask))
    pg = np.full((8, 8, 8), 0.9, np.float32)
    pg[1, 1, 1] = np.nan
    g = _save(tmp_path / "c1.nii.gz", pg)
    w = _save(tmp_path / "c2.nii.gz", np.full((8, 8, 8), 0.1, np.float32))
    with _raises(SegmentationError, g, "NaN"):
        load_tissue((g, w))
    tof = _save(tmp_path / "tof.nii.gz", data, tissue.affine)
    with _raises(InputError, tof, "NaN"):
        load_angiogram(tof, tissue)


def _raw_header_image(path, *, pixdim=(1.0, 1.0, 1.0), srow=None):
    """Write a NIfTI whose header fields are set by hand (nibabel would fix them otherwise)."""
    hdr = nib.Nifti1Header()
    hdr.set_data_shape((4, 4, 4))
    hdr.set_data_dtype(np.float32)
    hdr["pixdim"][1:4] = pixdim
    hdr["qform_code"] = 1  # quaternion 0 = identity rotation, scaled by pixdim
    if srow is not None:
        hdr["sform_code"] = 1
        hdr["srow_x"], hdr["srow_y"], hdr["srow_z"] = np.asarray(srow)[:3]
    hdr.set_data_offset(352)
    blob = hdr.binaryblock + b"\0" * 4 + np.ones((4, 4, 4), np.float32).tobytes(order="F")
    path.write_bytes(gzip.compress(blob))  # nibabel's writer would "fix" a zero pixdim
    return path


def test_a_header_voxel_size_of_zero_is_refused(tmp_path):
    p = _raw_header_image(tmp_path / "zero.nii.gz", pixdim=(1.0, 0.0, 1.0))
    with _raises(GeometryError, p, "voxel size of zero"):
        read_volume(p)
    q = _raw_header_image(tmp_path / "zero_sform.nii.gz", srow=np.diag([1.0, 0.0, 1.0, 1.0]))
    with _raises(GeometryError, q, "voxel size of zero"):
        read_volume(q)


def test_a_label_file_with_other_values_is_not_a_savo_tissue_file(tmp_path):
    lab, aff = two_class_labels()
    lab[0, 0, 0] = 7
    p = _save(tmp_path / "tissue.nii.gz", lab, aff)
    with _raises(SegmentationError, p, "[7]"):
        load_labels_nifti(p)


def test_a_root_outside_the_volume_is_refused_with_the_volume_box(tissue):
    with _raises(GeometryError, "phantom", "outside the tissue volume", "world box"):
        check_root(tissue, [500.0, 0.0, 0.0])


def test_a_root_with_no_tissue_within_reach_is_refused(tissue):
    lab = tissue.labels.copy()
    lab[:, :, 14:] = 0  # leave tissue only in the lower half
    t = Tissue(lab, tissue.affine, name="lower half")
    top = t.voxel_to_world_mm([15, 16, 27])
    with _raises(GeometryError, "lower half", "no tissue is within reach"):
        check_root(t, top, max_gap_mm=10.0)


def test_a_root_deep_inside_tissue_warns_but_is_accepted(tissue):
    centre = tissue.voxel_to_world_mm((np.asarray(tissue.shape) - 1) / 2)
    with pytest.warns(InputWarning, match="deep inside white matter"):
        res = check_root(tissue, centre)
    assert res.label == "white" and res.depth_mm > 5.0 and res.distance_mm == 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = check_root(tissue, centre, warn=False)
    assert "deep inside white matter" in quiet.warning


def test_a_root_that_is_not_three_numbers_is_refused(tissue):
    with _raises(InputError, "", "3 finite numbers"):
        check_root(tissue, [1.0, 2.0])
    with _raises(InputError, "", "3 finite numbers"):
        check_root(tissue, [1.0, np.nan, 2.0])


def test_a_root_by_the_surface_passes_silently_with_its_distance(tissue):
    # a point 3 voxels (6 mm) outside the ellipsoid along +x
    idx = np.argwhere(tissue.mask)
    edge = idx[idx[:, 0].argmax()]
    p = tissue.voxel_to_world_mm(edge + [2, 0, 0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = check_root(tissue, p)
    assert res.label == "outside"
    assert res.distance_mm == pytest.approx(4.0, abs=1e-9)
    np.testing.assert_allclose(res.nearest_tissue_mm, tissue.voxel_to_world_mm(edge))


def test_volume_object_refuses_non_3d_data():
    with _raises(ImageReadError, "bad", "3-D"):
        Volume(np.zeros((3, 3)), np.eye(4), name="bad")


def test_nan_in_a_label_map_is_refused(tmp_path):
    lab, aff = two_class_labels()
    data = lab.astype(np.float32)
    data[0, 0, 0] = np.nan
    p = _save(tmp_path / "labels.nii.gz", data, aff)
    with _raises(SegmentationError, p, "NaN"):
        load_tissue(p)


def test_wrong_kind_or_number_of_files_is_explained(tmp_path):
    lab, aff = two_class_labels()
    p = _save(tmp_path / "labels.nii.gz", lab, aff)
    with _raises(InputError, "", "kind must be one of"):
        load_tissue(p, kind="spm")
    with _raises(InputError, "", "needs two files: the T1 and its brain mask"):
        load_tissue(p, kind="t1")
