"""The run directory's tissue.nii.gz: written as uint8 labels, read back exactly."""

from __future__ import annotations

import nibabel as nib
import numpy as np
import SimpleITK as sitk
from mri_synth import oblique_affine, two_class_labels

from savo_gui.core.tissue import Tissue
from savo_gui.io.image import read_volume
from savo_gui.io.volumes import load_labels_nifti, load_tissue, save_labels_nifti


def test_saved_labels_read_back_bit_for_bit_with_an_axis_aligned_affine(tmp_path):
    lab, aff = two_class_labels()
    t = Tissue(lab, aff, "phantom")
    p = save_labels_nifti(t, tmp_path / "tissue.nii.gz")
    img = nib.load(p)
    assert img.get_data_dtype() == np.uint8
    assert isinstance(img, nib.Nifti1Image)
    back = load_labels_nifti(p)
    np.testing.assert_array_equal(back.labels, t.labels)
    np.testing.assert_array_equal(back.affine, t.affine)
    assert back.grey_ml == t.grey_ml and back.white_ml == t.white_ml


def test_saved_labels_read_back_bit_for_bit_with_an_oblique_float64_affine(tmp_path):
    lab, _ = two_class_labels()
    aff = oblique_affine(np.random.default_rng(11), voxel_mm=(1.9, 2.1, 2.0))
    t = Tissue(lab, aff, "oblique")
    p = save_labels_nifti(t, tmp_path / "tissue.nii.gz")
    back = load_labels_nifti(p)
    np.testing.assert_array_equal(back.labels, t.labels)
    np.testing.assert_array_equal(back.affine, t.affine)  # NIfTI-2 keeps float64
    # and plain load_tissue reads it the same way
    np.testing.assert_array_equal(load_tissue(p).labels, t.labels)


def test_other_tools_see_the_same_world_coordinates_in_the_saved_file(tmp_path):
    """ITK (LPS) reads our file and puts voxel (3, 4, 5) at our world point, x/y negated."""
    lab, _ = two_class_labels()
    aff = oblique_affine(np.random.default_rng(12), voxel_mm=(2.0, 2.0, 2.0))
    aff = aff.astype(np.float32).astype(np.float64)  # NIfTI-1, readable by any tool
    t = Tissue(lab, aff, "for itk")
    p = save_labels_nifti(t, tmp_path / "tissue.nii.gz")
    img = sitk.ReadImage(str(p))
    lps = np.asarray(img.TransformIndexToPhysicalPoint((3, 4, 5)))
    np.testing.assert_allclose(lps * [-1, -1, 1], t.voxel_to_world_mm([3, 4, 5]), atol=1e-3)
    assert read_volume(p).data[3, 4, 5] == img.GetPixel(3, 4, 5)
