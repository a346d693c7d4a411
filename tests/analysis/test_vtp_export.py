"""VTP export read back with VTK (through pyvista): geometry and per-segment arrays."""

from __future__ import annotations

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

from savo_gui.analysis.morphometry import morphometry  # noqa: E402
from savo_gui.io.vtp import write_vtp  # noqa: E402


@pytest.mark.parametrize("binary", [True, False])
def test_vtp_holds_one_polyline_per_segment_with_its_arrays(tmp_path, flow_tree, binary):
    m = morphometry(flow_tree)
    s = m.segments
    terr = np.array([0, 1, 2, 1, 2, 2, 2, 1, 1])
    p = write_vtp(
        tmp_path / "t.vtp",
        s,
        {"strahler": m.strahler, "mddso": m.mddso.order, "territory": terr},
        binary=binary,
    )
    mesh = pv.read(p)
    assert mesh.n_cells == s.n == 9
    np.testing.assert_allclose(mesh.cell_data["radius_mm"], s.radius_mm)
    np.testing.assert_allclose(mesh.cell_data["flow_ml_per_min"], s.flow_ml_per_min)
    np.testing.assert_array_equal(mesh.cell_data["strahler"], m.strahler)
    np.testing.assert_array_equal(mesh.cell_data["territory"], terr)
    # each cell runs from its segment's start point to its end point
    for c in range(s.n):
        pts = mesh.get_cell(c).points
        np.testing.assert_allclose(pts[0], s.start_mm[c])
        np.testing.assert_allclose(pts[-1], s.end_mm[c])
    np.testing.assert_allclose(mesh.point_data["radius_mm"][:2], s.radius_mm[0])


def test_vtp_of_a_chain_follows_every_point_of_the_chain(tmp_path, y_tree):
    s = y_tree.segments()
    mesh = pv.read(write_vtp(tmp_path / "y.vtp", s))
    np.testing.assert_allclose(mesh.get_cell(0).points, y_tree.xyz_mm[[0, 1, 2, 3]])
    assert "flow_ml_per_min" not in mesh.cell_data  # unknown for the whole tree: left out


def test_mirrored_vtp_adds_the_reflection_with_offset_territories(tmp_path, flow_tree):
    s = flow_tree.segments()
    terr = np.array([0, 1, 2, 1, 2, 2, 2, 1, 1])
    mesh = pv.read(write_vtp(tmp_path / "m.vtp", s, {"territory": terr}, mirror_plane_x_mm=-2.0))
    assert mesh.n_cells == 18
    np.testing.assert_array_equal(mesh.cell_data["mirrored"], [0] * 9 + [1] * 9)
    np.testing.assert_array_equal(mesh.cell_data["territory"][9:], np.where(terr > 0, terr + 2, 0))
    end = mesh.get_cell(9 + 2).points[-1]
    np.testing.assert_allclose(end, [-4.0 - s.end_mm[2][0], *s.end_mm[2][1:]])
