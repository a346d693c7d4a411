"""The nearest tissue voxel to a root, found by a growing box search, is the one a search of
every tissue voxel finds, for any affine; and it looks at a small part of a large volume."""

from __future__ import annotations

import numpy as np

from savo_gui.core.tissue import Tissue
from savo_gui.io.demo import load_demo
from savo_gui.io.root import check_root, nearest_tissue_mm


def _brute(tissue: Tissue, p) -> tuple[float, np.ndarray]:
    centres = tissue.voxel_to_world_mm(np.argwhere(tissue.mask))
    d = np.sqrt(((centres - p) ** 2).sum(axis=1))
    k = int(np.argmin(d))
    return float(d[k]), centres[k]


def _oblique(tissue: Tissue) -> Tissue:
    """The same labels under a rotated, sheared, anisotropic affine."""
    c, s = np.cos(0.4), np.sin(0.4)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    shear = np.array([[1.0, 0.3, 0.0], [0.0, 1.0, 0.0], [0.2, 0.0, 1.0]])
    aff = np.eye(4)
    aff[:3, :3] = rot @ shear @ np.diag([1.5, 2.5, 1.0])
    aff[:3, 3] = [10.0, -40.0, 5.0]
    return Tissue(tissue.labels, aff, name="oblique")


def test_the_box_search_finds_the_nearest_tissue_voxel_for_any_affine():
    demo = load_demo().tissue
    rng = np.random.default_rng(5)
    for tissue in (demo, _oblique(demo)):
        outside = np.argwhere(~tissue.mask)
        for ijk in outside[rng.choice(len(outside), 60, replace=False)]:
            p = tissue.voxel_to_world_mm(ijk + rng.uniform(-0.5, 0.5, 3))
            d, at = nearest_tissue_mm(tissue, p)
            want_d, _ = _brute(tissue, p)
            assert abs(d - want_d) < 1e-9, (tissue.name, ijk, d, want_d)
            assert abs(np.linalg.norm(at - p) - d) < 1e-9
            assert tissue.label_at_world_mm(at) > 0


def test_check_root_reports_the_same_distance_as_a_search_of_every_voxel():
    demo = load_demo()
    got = check_root(demo.tissue, demo.root_mm, warn=False)
    want, at = _brute(demo.tissue, demo.root_mm)
    assert got.label == "outside" and abs(got.distance_mm - want) < 1e-9
    np.testing.assert_allclose(got.nearest_tissue_mm, at)


def test_a_point_by_a_large_tissue_is_checked_in_a_small_box(monkeypatch):
    """A 1 mm whole brain holds ~1.7 million tissue voxels; a root 3 mm from it must not
    visit them all (the GUI checks the root on every click and drag)."""
    t = load_demo().tissue
    lab = np.repeat(np.repeat(np.repeat(t.labels, 2, 0), 2, 1), 2, 2)
    aff = t.affine.copy()
    aff[:3, :3] /= 2
    big = Tissue(lab, aff, name="1 mm")
    seen = []
    real = Tissue.voxel_to_world_mm

    def counting(self, ijk):
        out = real(self, ijk)
        seen.append(np.asarray(out).reshape(-1, 3).shape[0])
        return out

    monkeypatch.setattr(Tissue, "voxel_to_world_mm", counting)
    root = load_demo().root_mm
    check = check_root(big, root, warn=False)
    assert check.label == "outside" and check.distance_mm < 5.0
    assert sum(seen) < 0.01 * big.n_tissue_voxels, sum(seen)
