"""Tissue from label maps, probability maps and a T1 with a brain mask."""

from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest
from mri_synth import two_class_labels
from scipy import ndimage

from savo_gui.io.image import Volume, read_volume
from savo_gui.io.segmentation import (
    FREESURFER_GREY,
    FREESURFER_WHITE,
    fit_gaussian_mixture,
    segment_t1,
    tissue_from_labels,
    tissue_from_probabilities,
)
from savo_gui.io.volumes import load_tissue


def test_a_plain_0_1_2_label_map_path_just_works(tmp_path):
    lab, aff = two_class_labels()
    nib.save(nib.Nifti1Image(lab, aff), tmp_path / "labels.nii.gz")
    t = load_tissue(tmp_path / "labels.nii.gz")
    np.testing.assert_array_equal(t.labels, lab)
    np.testing.assert_allclose(t.affine, aff)
    assert t.grey_ml == pytest.approx(np.count_nonzero(lab == 1) * 8e-3)
    assert t.white_ml == pytest.approx(np.count_nonzero(lab == 2) * 8e-3)


def test_freesurfer_aseg_labels_map_to_grey_and_white_by_default():
    rng = np.random.default_rng(0)
    values = np.array([0, 4, 24, *FREESURFER_GREY, *FREESURFER_WHITE])
    data = rng.choice(values, (12, 12, 12))
    t = tissue_from_labels(Volume(data.astype(np.int32), np.eye(4), "aseg"))
    np.testing.assert_array_equal(t.labels == 1, np.isin(data, FREESURFER_GREY))
    np.testing.assert_array_equal(t.labels == 2, np.isin(data, FREESURFER_WHITE))
    # ventricles (4) and CSF (24) are outside
    assert np.all(t.labels[np.isin(data, [0, 4, 24])] == 0)


def test_user_chosen_label_values_select_grey_and_white():
    data = np.zeros((8, 8, 8), np.int16)
    data[1:3] = 10
    data[3:5] = 20
    data[5:7] = 30
    t = tissue_from_labels(Volume(data, np.eye(4), "custom"), [10, 30], 20)
    assert t.grey_ml == pytest.approx(2 * 2 * 64 * 1e-3)
    assert t.white_ml == pytest.approx(2 * 64 * 1e-3)


def test_probability_rule_matches_the_stated_inequalities_and_ties_go_to_grey():
    rng = np.random.default_rng(1)
    pg = rng.choice([0.0, 0.3, 0.5, 0.6, 0.9], (10, 10, 10))
    pw = rng.choice([0.0, 0.3, 0.5, 0.6, 0.9], (10, 10, 10))
    pg[0, 0, 0] = pw[0, 0, 0] = 0.6  # a tie at >= threshold
    pg[0, 0, 1], pw[0, 0, 1] = 0.1, 0.1  # nothing
    t = tissue_from_probabilities(Volume(pg, np.eye(4), "g"), Volume(pw, np.eye(4), "w"), 0.5)
    grey = (pg >= 0.5) & (pg >= pw)
    white = (pw >= 0.5) & (pw > pg)
    np.testing.assert_array_equal(t.labels == 1, grey)
    np.testing.assert_array_equal(t.labels == 2, white)
    assert t.labels[0, 0, 0] == 1 and t.labels[0, 0, 1] == 0


def test_8_bit_probability_maps_are_read_as_value_over_255(mni_templates):
    g = read_volume(mni_templates["gm"])
    w = read_volume(mni_templates["wm"])
    assert g.data.dtype == np.uint8
    t = tissue_from_probabilities(g, w, 0.5)
    # PROVENANCE.md: at a 0.5 threshold GM 1079.6 ml, WM 632.0 ml
    assert t.grey_ml == pytest.approx(1079.6, abs=0.05)
    assert t.white_ml == pytest.approx(632.0, abs=0.05)
    assert np.all(t.labels[g.data < 128] != 1)  # 127/255 < 0.5 <= 128/255


def test_load_tissue_from_a_probability_pair_of_files(tmp_path):
    lab, aff = two_class_labels()
    pg = np.where(lab == 1, 0.8, 0.1).astype(np.float32)
    pw = np.where(lab == 2, 0.7, 0.05).astype(np.float32)
    nib.save(nib.Nifti1Image(pg, aff), tmp_path / "c1.nii.gz")
    nib.save(nib.Nifti1Image(pw, aff), tmp_path / "c2.nii.gz")
    t = load_tissue((tmp_path / "c1.nii.gz", tmp_path / "c2.nii.gz"), threshold=0.5)
    np.testing.assert_array_equal(t.labels, lab)


def test_em_recovers_the_parameters_of_a_known_three_class_mixture():
    rng = np.random.default_rng(2)
    means, sds, n = (30.0, 80.0, 120.0), (8.0, 10.0, 6.0), (20_000, 50_000, 30_000)
    x = np.concatenate([rng.normal(m, s, k) for m, s, k in zip(means, sds, n)])
    fit = fit_gaussian_mixture(rng.permutation(x), 3)
    assert fit.converged
    np.testing.assert_allclose(fit.means, means, atol=0.5)
    np.testing.assert_allclose(fit.sds, sds, atol=0.5)
    np.testing.assert_allclose(fit.weights, np.asarray(n) / sum(n), atol=0.01)


def test_em_on_a_histogram_matches_em_on_exact_levels():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(m, 7.0, 20_000) for m in (20.0, 60.0, 100.0)])
    exact = fit_gaussian_mixture(np.round(x), 3)  # ~ 150 levels: exact
    binned = fit_gaussian_mixture(x, 3, max_levels=256)  # 60 000 levels: histogram
    np.testing.assert_allclose(binned.means, exact.means, atol=0.3)
    np.testing.assert_allclose(binned.sds, exact.sds, atol=0.3)


def test_t1_phantom_is_segmented_into_csf_grey_and_white_inside_the_mask():
    rng = np.random.default_rng(4)
    lab, aff = two_class_labels((40, 40, 40))
    brain = ndimage.binary_dilation(lab > 0, iterations=2)  # a CSF rim inside the mask
    t1 = np.where(lab == 2, 110.0, np.where(lab == 1, 70.0, 25.0))
    t1 = t1 + rng.normal(0, 6.0, lab.shape)
    t1[~brain] = 0.0  # skull-stripped background
    tissue, fit = segment_t1(Volume(t1, aff, "t1"), Volume(brain.astype(np.uint8), aff, "mask"))
    np.testing.assert_allclose(fit.means, [25, 70, 110], atol=1.5)
    agree = np.mean(tissue.labels[brain] == lab[brain])
    assert agree > 0.99
    assert np.all(tissue.labels[~brain] == 0)


def test_t1_mixture_model_on_the_mni_template_agrees_with_its_probability_maps(
    mni_templates, mni_tissue_1mm
):
    """The mixture model on the MNI T1 (inside the tissue mask grown by 2 mm) labels most
    voxels as the template's own grey/white maps do."""
    t1 = read_volume(mni_templates["t1"])
    brain = ndimage.binary_dilation(mni_tissue_1mm.mask, iterations=2)
    mask = Volume(brain.astype(np.uint8), t1.affine, "mask")
    tissue = load_tissue((t1, mask), kind="t1")
    agree = np.mean(tissue.labels[brain] == mni_tissue_1mm.labels[brain])
    assert agree > 0.8
    # both tissues present in plausible amounts (the blurry template over-calls grey)
    assert 0.5 * 1079.6 < tissue.grey_ml < 1.5 * 1079.6
    assert 0.5 * 632.0 < tissue.white_ml < 1.5 * 632.0
