"""Warm starts from files: the same CCO-like tree (a trifurcation, a degree-2 chain) read
from tree.csv, SWC and VTP (this project's, ASCII, and VTK's own compressed appended files)
gives the same binary engine tree with the same terminals."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.core import kernels as K
from savo_gui.core.annealer import Annealer, check_tree_invariants
from savo_gui.core.params import Params
from savo_gui.core.reference import full_cost
from savo_gui.core.warmstart import engine_tree
from savo_gui.io.initial_tree import read_initial_tree, warm_start, write_initial_tree
from savo_gui.io.swc import write_swc
from savo_gui.io.treecsv import write_tree_csv
from savo_gui.io.vtp import VTPError, read_vtp, write_vtp
from savo_gui.model.tree import VascularTree

R = np.array([-9.863, -5.709, -3.827])


def _tree() -> VascularTree:
    xyz = np.array(
        [R, R + (4, 0, 0), R + (8, 0, 0), R + (12, 6, 2), R + (12, -6, 2), R + (10, 0, 8),
         R + (14, 3, 9), R + (6, -8, 12)],
        float,
    )  # fmt: skip
    parent = np.array([-1, 0, 1, 2, 2, 2, 5, 5])  # 1 a chain point, 2 a trifurcation
    return VascularTree(xyz, parent, np.linspace(1.0, 0.3, 8), name="cco")


def _check(arrays, tree, tissue=None):
    n = tree.n_terminals_total
    check_tree_invariants(arrays.parent, arrays.child, arrays.nterm, n)
    nterm = arrays.nterm.copy()
    assert K.recount_nterm(arrays.parent, arrays.child, nterm)
    assert np.array_equal(nterm, arrays.nterm)
    if tissue is not None:  # the engine's cost of it is the reference scorer's
        params = Params(n_end=n, steps=10)
        c = Annealer(tissue, R, params, seed=1, initial=arrays).current_costs()
        ref = full_cost(arrays.parent, arrays.pos, tissue, params)
        assert c.c_s == ref.c_s
        assert c.c_w == pytest.approx(ref.c_w, rel=1e-12)
        assert c.c_v == pytest.approx(ref.c_v, rel=1e-12)
    assert np.allclose(arrays.pos[0] * 1e3, R, atol=1e-9)
    got = np.round(arrays.pos[n:] * 1e3, 6)
    want = np.round(tree.xyz_mm[tree.is_terminal], 6)
    # every terminal, once (a VTP's numbering is its own: compare as sets of rows)
    assert sorted(map(tuple, got)) == sorted(map(tuple, want))


def test_tree_csv_swc_and_vtp_give_the_same_engine_tree(tmp_path, small_tissue):
    tree = _tree()
    csv = write_tree_csv(tree, tmp_path / "t.csv")
    swc = write_swc(tree, tmp_path / "t.swc")
    vtp = write_vtp(tmp_path / "t.vtp", tree.segments())
    vtp_ascii = write_vtp(tmp_path / "a.vtp", tree.segments(), binary=False)
    results = {}
    for p in (csv, swc, vtp, vtp_ascii):
        arrays, rep = warm_start(p, root_mm=R)
        _check(arrays, tree, small_tissue)
        results[p.suffix + p.stem] = (arrays, rep)
        assert rep.terminals == 4 and rep.multifurcations_split == 1
        assert rep.bifurcations_added == 1 and rep.chain_nodes_collapsed == 1
    a, b = results[".csvt"][0], results[".swct"][0]
    assert np.array_equal(a.parent, b.parent) and np.allclose(a.pos, b.pos, atol=1e-12)


@pytest.mark.parametrize("mode", ["inline", "appended"])
def test_a_vtp_written_by_vtk_compressed_inline_or_appended_is_read(tmp_path, mode):
    pv = pytest.importorskip("pyvista")
    tree = _tree()
    lines = []
    for v in range(1, tree.n_nodes):  # one 2-point line per compartment, as many tools write
        lines += [2, tree.parent[v], v]
    poly = pv.PolyData(tree.xyz_mm, lines=np.array(lines))
    poly.point_data["Radius"] = tree.radius_mm
    path = tmp_path / f"{mode}.vtp"
    if mode == "inline":
        poly.save(path)  # pyvista: inline base64, zlib-compressed
    else:
        from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

        w = vtkXMLPolyDataWriter()
        w.SetFileName(str(path))
        w.SetInputData(poly)
        w.SetDataModeToAppended()
        w.EncodeAppendedDataOff()  # raw bytes after the XML, as VTK writes by default
        w.Write()
        assert b'encoding="raw"' in path.read_bytes()
    assert b"vtkZLibDataCompressor" in path.read_bytes()
    t = read_vtp(path)  # the root: the end point with the largest radius
    assert np.allclose(t.xyz_mm[0], R)
    arrays, rep = engine_tree(t)
    _check(arrays, tree)
    assert rep.chain_nodes_collapsed == 1 and rep.multifurcations_split == 1


def test_a_vtp_with_a_loop_is_refused(tmp_path):
    pv = pytest.importorskip("pyvista")
    poly = pv.PolyData(np.eye(3), lines=np.array([2, 0, 1, 2, 1, 2, 2, 2, 0]))
    poly.save(tmp_path / "loop.vtp")
    with pytest.raises(VTPError, match="loop"):
        read_vtp(tmp_path / "loop.vtp")


def test_the_initial_tree_is_kept_exactly(tmp_path):
    arrays, rep = engine_tree(_tree())
    p = write_initial_tree(tmp_path / "init-tree.npz", arrays, rep, "t.csv")
    back = read_initial_tree(p)
    for a, b in zip(arrays, back):
        assert np.array_equal(a, b) and a.dtype == b.dtype
