"""Reading images keeps world (RAS mm) coordinates: NIfTI, MetaImage (LPS), NRRD, real TOF."""

from __future__ import annotations

import nibabel as nib
import nrrd
import numpy as np
import pytest
import SimpleITK as sitk
from mri_synth import oblique_affine

from savo_gui.io.image import (
    grid_bounds_mm,
    read_volume,
    voxel_to_world,
    world_to_voxel,
)


def _sitk_ras(img: sitk.Image, ijk) -> np.ndarray:
    """SimpleITK's own physical point of a continuous index, LPS -> RAS."""
    p = img.TransformContinuousIndexToPhysicalPoint([float(v) for v in ijk])
    return np.array([-p[0], -p[1], p[2]])


def _sitk_image(rng, shape=(7, 6, 5), spacing=(0.8, 1.1, 2.0)) -> sitk.Image:
    data = rng.normal(size=shape[::-1]).astype(np.float32)  # sitk arrays are [k, j, i]
    img = sitk.GetImageFromArray(data)
    img.SetSpacing(spacing)
    img.SetOrigin(tuple(rng.uniform(-50, 50, 3)))
    rot = oblique_affine(rng, voxel_mm=(1, 1, 1))[:3, :3]
    img.SetDirection(tuple(rot.ravel()))
    return img


def test_voxel_world_round_trip_is_identity_for_random_oblique_and_sheared_affines():
    rng = np.random.default_rng(0)
    for k in range(50):
        aff = oblique_affine(rng, voxel_mm=rng.uniform(0.2, 3, 3), shear=0.3 * (k % 2))
        ijk = rng.uniform(-5, 200, (20, 3))
        back = world_to_voxel(aff, voxel_to_world(aff, ijk))
        np.testing.assert_allclose(back, ijk, atol=1e-9)


def test_oblique_nifti_is_read_with_its_affine_and_data_order(tmp_path):
    rng = np.random.default_rng(1)
    aff = oblique_affine(rng)
    data = rng.integers(0, 100, (6, 7, 8)).astype(np.int16)
    img = nib.Nifti1Image(data, aff)
    img.set_qform(aff, code=1)
    img.set_sform(aff, code=1)
    nib.save(img, tmp_path / "obl.nii.gz")
    vol = read_volume(tmp_path / "obl.nii.gz")
    np.testing.assert_allclose(vol.affine, aff, atol=1e-5)  # float32 header
    np.testing.assert_array_equal(vol.data, data)
    # the voxel (2, 3, 4) is where the affine says, and back
    w = vol.voxel_to_world_mm([2, 3, 4])
    np.testing.assert_allclose(w, aff[:3, :3] @ [2, 3, 4] + aff[:3, 3], atol=1e-4)
    np.testing.assert_allclose(vol.world_mm_to_voxel(w), [2, 3, 4], atol=1e-6)


def test_nifti2_is_read(tmp_path):
    aff = np.diag([0.7, 0.7, 1.3, 1.0])
    aff[:3, 3] = (-10.123456789, 5.5, 3.25)
    data = np.arange(4 * 5 * 6, dtype=np.float32).reshape(4, 5, 6)
    nib.save(nib.Nifti2Image(data, aff), tmp_path / "v2.nii")
    vol = read_volume(tmp_path / "v2.nii")
    np.testing.assert_array_equal(vol.affine, aff)
    np.testing.assert_array_equal(vol.data, data)


def test_metaimage_lps_header_becomes_the_ras_affine_of_simpleitk_physical_points(tmp_path):
    rng = np.random.default_rng(2)
    img = _sitk_image(rng)
    sitk.WriteImage(img, str(tmp_path / "obl.mha"))
    vol = read_volume(tmp_path / "obl.mha")
    assert vol.shape == img.GetSize()
    for ijk in [*np.ndindex(2, 2, 2), (3.5, 2.25, 1.0), (6, 5, 4)]:
        ijk = np.asarray(ijk, dtype=float)
        np.testing.assert_allclose(vol.voxel_to_world_mm(ijk), _sitk_ras(img, ijk), atol=1e-9)
    # data[i, j, k] is ITK's pixel (i, j, k)
    for ijk in [(0, 0, 0), (6, 1, 3), (2, 5, 4)]:
        assert vol.data[ijk] == pytest.approx(img.GetPixel(*ijk))


def test_metaimage_and_simpleitk_written_nifti_agree_on_affine_and_data(tmp_path):
    """An independent LPS->RAS conversion (ITK's NIfTI writer, read by nibabel) gives the
    same world coordinates as ours."""
    rng = np.random.default_rng(3)
    img = _sitk_image(rng)
    sitk.WriteImage(img, str(tmp_path / "a.mha"))
    sitk.WriteImage(img, str(tmp_path / "a.nii.gz"))
    a = read_volume(tmp_path / "a.mha")
    b = read_volume(tmp_path / "a.nii.gz")
    np.testing.assert_allclose(a.affine, b.affine, atol=1e-4)
    np.testing.assert_array_equal(a.data, b.data)


@pytest.mark.parametrize("space", ["right-anterior-superior", "left-posterior-superior"])
def test_nrrd_in_either_space_gives_world_ras_coordinates(tmp_path, space):
    dirs = np.array([[0.0, -2.0, 0.0], [1.5, 0.0, 0.0], [0.0, 0.3, 3.0]])  # rows: axis vectors
    origin = np.array([10.0, 20.0, 30.0])
    data = np.zeros((4, 5, 6), np.float32)
    data[1, 2, 3] = 7.0
    nrrd.write(
        str(tmp_path / "t.nrrd"),
        data,
        {"space": space, "space directions": dirs, "space origin": origin},
    )
    vol = read_volume(tmp_path / "t.nrrd")
    flip = np.array([-1.0, -1.0, 1.0]) if space.startswith("left") else np.ones(3)
    expected_world = flip * (origin + dirs.T @ [1, 2, 3])
    bright = np.argwhere(vol.data == 7.0)[0]
    np.testing.assert_array_equal(bright, [1, 2, 3])
    np.testing.assert_allclose(vol.voxel_to_world_mm(bright), expected_world, atol=1e-9)


def test_four_d_file_holding_one_volume_is_read_as_3d(tmp_path):
    data = np.ones((5, 6, 7, 1), np.float32)
    nib.save(nib.Nifti1Image(data, np.eye(4)), tmp_path / "one.nii.gz")
    assert read_volume(tmp_path / "one.nii.gz").shape == (5, 6, 7)


def test_every_file_in_shared_tof_loads_with_a_finite_affine(tof_dir):
    files = sorted(p for p in tof_dir.iterdir() if p.is_file())
    assert files, "no files in shared/data/tof"
    for p in files:
        vol = read_volume(p)
        assert vol.data.ndim == 3 and min(vol.shape) > 1
        assert np.all(np.isfinite(vol.affine))
        assert abs(np.linalg.det(vol.affine[:3, :3])) > 0


def test_tof_crop_world_box_matches_simpleitk_physical_points(tof_crop_path):
    vol = read_volume(tof_crop_path)
    img = sitk.ReadImage(str(tof_crop_path))
    assert vol.shape == (140, 123, 34)
    np.testing.assert_allclose(vol.voxel_size_mm, [0.296875, 0.296875, 0.6], atol=1e-5)
    n = np.asarray(vol.shape) - 1
    corners = np.array([[a, b, c] for a in (0, n[0]) for b in (0, n[1]) for c in (0, n[2])])
    ours = vol.voxel_to_world_mm(corners)
    theirs = np.array([_sitk_ras(img, c) for c in corners])
    np.testing.assert_allclose(ours, theirs, atol=1e-9)
    lo, hi = vol.centre_bounds_mm
    np.testing.assert_allclose(lo, theirs.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(hi, theirs.max(axis=0), atol=1e-9)
    # the reported box (voxel centres, RAS mm), as checked against SimpleITK above
    np.testing.assert_allclose(lo, [-21.869, -11.791, -23.047], atol=1e-3)
    np.testing.assert_allclose(hi, [21.903, 26.787, -2.166], atol=1e-3)


def test_tof_crop_affine_follows_the_metaimage_header_text(tof_crop_path):
    """Independent of ITK: MetaImage's TransformMatrix lists each voxel axis's LPS direction
    (three numbers per axis), Offset is the LPS position of voxel 0."""
    head = tof_crop_path.read_bytes()[:2000].decode("latin-1").splitlines()
    fields = dict(ln.split(" = ", 1) for ln in head if " = " in ln)
    axes = np.array(fields["TransformMatrix"].split(), dtype=float).reshape(3, 3)
    offset = np.array(fields["Offset"].split(), dtype=float)
    spacing = np.array(fields["ElementSpacing"].split(), dtype=float)
    lps = np.eye(4)
    lps[:3, :3] = axes.T * spacing
    lps[:3, 3] = offset
    vol = read_volume(tof_crop_path)
    np.testing.assert_allclose(vol.affine, np.diag([-1.0, -1.0, 1.0, 1.0]) @ lps, atol=1e-9)


def test_tof_crop_vessels_land_where_the_anatomy_puts_them(tof_crop_path):
    """In RAS, the highest vessels of a Circle-of-Willis crop (the A2 segments of the ACAs)
    are anterior and medial; the lowest (the ICAs entering from below) are lateral."""
    vol = read_volume(tof_crop_path)
    thr = np.percentile(vol.data, 97)
    ijk = np.argwhere(vol.data > thr)
    w = vol.voxel_to_world_mm(ijk)
    centre = w.mean(axis=0)
    z = w[:, 2]
    top = w[z >= np.percentile(z, 98)]
    bottom = w[z <= np.percentile(z, 5)]
    assert top[:, 1].mean() > centre[1] + 5.0  # anterior (RAS +y)
    assert np.abs(top[:, 0] - centre[0]).mean() < 5.0  # medial
    assert np.abs(bottom[:, 0] - centre[0]).mean() > 8.0  # lateral
    assert np.all(z <= -2.0) and np.all(z >= -24.0)


def test_vessel_map_is_mni_ras_with_the_icas_where_provenance_measured_them(vessel_map):
    assert vessel_map.shape == (252, 312, 268)
    np.testing.assert_allclose(vessel_map.voxel_size_mm, 0.6, atol=1e-6)
    assert vessel_map.affine[0, 0] > 0 and vessel_map.affine[1, 1] > 0  # RAS-aligned
    assert 0.0 <= vessel_map.data.min() and vessel_map.data.max() <= 1.0
    # both ICA termini carry vessels in (nearly) every subject
    for root in ([-14.0, 3.0, -21.0], [14.0, 4.0, -21.0]):
        assert vessel_map.value_at_world_mm(root) > 0.9
    lo, hi = grid_bounds_mm(vessel_map.shape, vessel_map.affine, corners=False)
    np.testing.assert_allclose(lo, [-75.3, -110.3, -75.1], atol=1e-3)


def test_freesurfer_mgz_is_read_with_its_vox2ras(tmp_path):
    aff = np.array([[-1.0, 0, 0, 128], [0, 0, 1, -128], [0, -1, 0, 128], [0, 0, 0, 1]])
    data = np.zeros((6, 7, 8), np.int32)
    data[1, 2, 3] = 42
    nib.save(nib.MGHImage(data, aff), tmp_path / "aseg.mgz")
    vol = read_volume(tmp_path / "aseg.mgz")
    np.testing.assert_allclose(vol.affine, aff, atol=1e-5)
    assert vol.data[1, 2, 3] == 42


def test_a_nifti_without_orientation_codes_warns_that_left_right_is_a_guess(tmp_path):
    from savo_gui.io.errors import InputWarning

    img = nib.Nifti1Image(np.ones((4, 5, 6), np.float32), np.eye(4))
    img.set_sform(None, code=0)
    img.set_qform(None, code=0)
    nib.save(img, tmp_path / "bare.nii")
    with pytest.warns(InputWarning, match="orientation is undefined"):
        vol = read_volume(tmp_path / "bare.nii")
    assert vol.shape == (4, 5, 6)
