"""export_tree of a forest: every format carries the inlet (tree.csv column, one SWC per inlet,
VTP inlet arrays and names, CSV inlet columns, POV-Ray trees in their inlets' colours with the
inlets named, territory volumes by inlet and by named territory with their label tables)."""

from __future__ import annotations

import re

import nibabel as nib
import numpy as np
import pytest
import pyvista as pv
from forest_helpers import box_tissue, three_inlet_forest

from savo_gui.io.export import EXPORT_FORMATS, export_tree
from savo_gui.io.morphometry_csv import read_csv_table
from savo_gui.io.swc import read_swc
from savo_gui.io.treecsv import read_forest
from savo_gui.model.forest import Forest, inlet_colour


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("forest")
    forest = three_inlet_forest(jitter_mm=0.3)
    res = export_tree(forest, out / "brain", EXPORT_FORMATS, tissue=box_tissue(), legend=True)
    return forest, out, res


def test_every_format_writes_its_files_with_the_inlets_in_their_names(exported):
    _forest, out, res = exported
    names = sorted(p.name for p in res.paths)
    assert names == sorted(
        [
            "brain.tree.csv",
            "brain_ICA-L.swc",
            "brain_ICA-R.swc",
            "brain_BA.swc",
            "brain.vtp",
            "brain_segments.csv",
            "brain_orders.csv",
            "brain.pov",
            "brain.ini",
            *[f"brain_{v}" for v in ("territories.nii.gz", "named_territories.nii.gz")],
            *[f"brain_{v}_itksnap.txt" for v in ("territories", "named_territories")],
            *[f"brain_{v}.lut" for v in ("territories", "named_territories")],
            *[f"brain_{v}.ctbl" for v in ("territories", "named_territories")],
        ]
    )
    assert all(p.is_file() for p in res.paths)


def test_tree_csv_and_one_swc_per_inlet_give_the_forest_back(exported):
    forest, out, _res = exported
    back = read_forest(out / "brain.tree.csv")
    assert back.names == forest.names
    for inl, t in zip(forest.inlets, forest.trees):
        swc = read_swc(out / f"brain_{inl.name}.swc")
        assert swc.n_nodes == t.n_nodes and swc.n_terminals_total == t.n_terminals_total
        np.testing.assert_array_equal(swc.xyz_mm[0], inl.xyz_mm)  # rooted at its inlet
        np.testing.assert_array_equal(swc.xyz_mm, t.xyz_mm)


def test_the_vtp_has_an_inlet_array_per_segment_and_point_and_the_names(exported):
    forest, out, res = exported
    mesh = pv.read(out / "brain.vtp")
    per_tree = [m.segments.n for m in res.tree_morphometry]
    assert mesh.n_cells == sum(per_tree)
    np.testing.assert_array_equal(mesh.cell_data["inlet"], np.repeat([0, 1, 2], per_tree))
    assert list(mesh.field_data["inlet_names"]) == list(forest.names)
    ft = res.forest_territories
    assert list(mesh.field_data["territory_names"]) == ft.names
    # each point carries its cell's inlet; the first point of each tree is its inlet
    pts, inlet_pt = mesh.points, mesh.point_data["inlet"]
    for k, inl in enumerate(forest.inlets):
        assert np.any(np.all(np.isclose(pts[inlet_pt == k], inl.xyz_mm), axis=1))
        assert not np.any(np.all(np.isclose(pts[inlet_pt != k], inl.xyz_mm), axis=1))
    # territory labels name the territory each segment's terminals feed
    assert set(np.unique(mesh.cell_data["territory"])) <= set(range(len(ft.names) + 1))


def test_the_csv_morphometry_has_an_inlet_column(exported):
    forest, out, res = exported
    seg = read_csv_table(out / "brain_segments.csv")
    per_tree = [m.segments.n for m in res.tree_morphometry]
    assert list(seg["inlet"]) == [n for n, c in zip(forest.names, per_tree) for _ in range(c)]
    np.testing.assert_array_equal(seg["segment"], np.arange(sum(per_tree)))
    # parents stay inside their own tree
    par = seg["parent"].astype(int)
    has = par >= 0
    assert np.all(seg["inlet"][par[has]] == seg["inlet"][has])
    orders = read_csv_table(out / "brain_orders.csv")
    assert set(orders["inlet"]) == set(forest.names)
    assert set(orders["mri_emulated"]) == {0.0, 1.0}


def test_the_povray_scene_draws_each_tree_in_its_inlets_colour_and_names_the_inlets(exported):
    forest, out, _res = exported
    text = (out / "brain.pov").read_text()
    tex = {
        int(m.group(1)): tuple(float(v) for v in m.group(2).split(","))
        for m in re.finditer(r"#declare T(\d+) = texture \{ pigment \{ rgb <([^>]*)>", text)
    }
    spheres = [
        (np.array([float(v) for v in m.group(1).split(",")]), int(m.group(2)))
        for m in re.finditer(r"sphere \{ <([^>]*)>, [0-9.]+ texture \{ T(\d+) \} \}", text)
    ]
    centres = np.array([c for c, _ in spheres])
    for k, t in enumerate(forest.trees):
        for x in t.xyz_mm[t.terminals]:
            i = int(np.argmin(np.linalg.norm(centres - x, axis=1)))
            assert np.allclose(centres[i], x, atol=1e-5)
            assert tex[spheres[i][1]] == pytest.approx(inlet_colour(k), abs=1e-4)
    legend = text[text.index("// legend") :]
    for name in forest.names:
        assert f'"{name}"' in legend


def test_the_territory_volumes_label_by_inlet_and_by_named_territory(exported):
    forest, out, res = exported
    ft = res.forest_territories
    lab = np.asarray(nib.load(out / "brain_territories.nii.gz").dataobj)
    np.testing.assert_array_equal(lab, ft.inlet_labels)
    named = np.asarray(nib.load(out / "brain_named_territories.nii.gz").dataobj)
    np.testing.assert_array_equal(named, ft.named_labels())
    lut = (out / "brain_named_territories.lut").read_text().splitlines()
    assert [ln.split(maxsplit=4)[4] for ln in lut] == ft.names


def test_a_one_inlet_forest_keeps_one_swc_named_after_the_stem(tmp_path):
    forest = three_inlet_forest()
    one = Forest((forest.inlets[0],), (forest.trees[0],))
    res = export_tree(one, tmp_path / "t", ["swc"])
    assert [p.name for p in res.paths] == ["t.swc"]


def test_a_forest_without_tissue_skips_the_volumes_and_says_why(tmp_path):
    res = export_tree(three_inlet_forest(), tmp_path / "t", ["vtp", "nifti"])
    assert [p.name for p in res.paths] == ["t.vtp"]
    assert "no tissue" in res.skipped["nifti"]


def test_colour_by_territory_draws_each_terminal_in_its_named_territorys_colour(tmp_path):
    from savo_gui.analysis.territories_anatomy import territory_name_colour

    forest = three_inlet_forest()
    res = export_tree(forest, tmp_path / "t", ["pov"], colour_by="territory", legend=True)
    ft = res.forest_territories
    text = (tmp_path / "t.pov").read_text()
    tex = {
        int(m.group(1)): tuple(float(v) for v in m.group(2).split(","))
        for m in re.finditer(r"#declare T(\d+) = texture \{ pigment \{ rgb <([^>]*)>", text)
    }
    spheres = {
        tuple(np.round([float(v) for v in m.group(1).split(",")], 4)): int(m.group(2))
        for m in re.finditer(r"sphere \{ <([^>]*)>, [0-9.]+ texture \{ T(\d+) \} \}", text)
    }
    for s in ft.subs:
        t = forest.trees[s.inlet]
        terms = t.terminals[ft.splits[s.inlet].node_label[t.terminals] == s.label]
        for x in t.xyz_mm[terms]:
            ci = spheres[tuple(np.round(x, 4))]
            want = territory_name_colour(s.name, ft.names.index(s.name))
            assert tex[ci] == pytest.approx(want, abs=1e-4)
    legend = text[text.index("// legend") :]
    assert all(f'"{n}"' in legend for n in ft.names)
