"""Territories of a forest: every voxel goes to the inlet of the terminal feeding it, one inlet
is today's label_tissue, and sub-territories are named by where they lie, not by flow rank."""

from __future__ import annotations

import numpy as np
import pytest
from forest_helpers import (
    box_tissue,
    cluster,
    forest_from_terminals,
    ica_with_posterior_largest,
    mni_hemisphere_tissue,
    three_inlet_forest,
)

from savo_gui.analysis.territories import label_tissue, split_territories, supply_radius_mm
from savo_gui.analysis.territories_anatomy import (
    anatomical_name,
    looks_like_mni,
    territory_name_colour,
)
from savo_gui.analysis.territories_forest import forest_territories, name_territories
from savo_gui.model.forest import Inlet


def test_each_voxel_takes_the_inlet_of_the_terminal_that_feeds_it_by_the_supply_rule():
    forest = three_inlet_forest(jitter_mm=0.3)
    tissue = box_tissue()
    ft = forest_territories(forest, tissue)
    # brute force over every terminal of every tree: the nearest centre whose sphere holds
    # the voxel, else the nearest terminal; f_term = total flow / total terminals
    xyz, inlet_of, node_of = [], [], []
    for k, t in enumerate(forest.trees):
        xyz.append(t.xyz_mm[t.terminals])
        inlet_of += [k] * t.n_terminals_total
        node_of += t.ids[t.terminals].tolist()
    xyz = np.concatenate(xyz)
    f_term = forest.flow_per_inlet_ml_per_min().sum() / len(xyz)
    r = np.full(len(xyz), supply_radius_mm(f_term, 10.9e-3))
    ijk = np.argwhere(tissue.mask)
    d = np.linalg.norm(tissue.voxel_to_world_mm(ijk)[:, None] - xyz[None], axis=2)
    inside = d <= r
    best = np.where(inside.any(1), np.argmin(np.where(inside, d, np.inf), 1), np.argmin(d, 1))
    idx = tuple(ijk.T)
    np.testing.assert_array_equal(ft.voxel_terminal[idx], np.array(node_of)[best])
    np.testing.assert_array_equal(ft.inlet_labels[idx], np.array(inlet_of)[best] + 1)
    assert np.all(ft.inlet_labels[~tissue.mask] == 0)
    # the left-front box goes to ICA-L, the right-front to ICA-R, the back to BA
    w = tissue.voxel_to_world_mm(ijk)
    lab = ft.inlet_labels[idx]
    assert np.all(lab[(w[:, 0] < -3) & (w[:, 1] > 5)] == 1)
    assert np.all(lab[(w[:, 0] > 3) & (w[:, 1] > 5)] == 2)
    assert np.all(lab[w[:, 1] < -5] == 3)


def test_the_tables_add_up_to_the_tissue_and_the_forests_flow():
    forest = three_inlet_forest()
    tissue = box_tissue()
    ft = forest_territories(forest, tissue)
    rows = ft.inlet_table()
    assert [r["inlet"] for r in rows] == ["ICA-L", "ICA-R", "BA"]
    vml = tissue.voxel_volume_ml
    for r in rows:
        assert r["volume_ml"] == pytest.approx(
            np.count_nonzero(ft.inlet_labels == r["label"]) * vml
        )
        assert r["grey_share"] + r["white_share"] == pytest.approx(1.0)
    assert sum(r["percent_of_tissue"] for r in rows) == pytest.approx(100.0)
    assert sum(r["flow_ml_per_min"] for r in rows) == pytest.approx(6.0)
    named = ft.territory_table()
    assert sum(r["volume_ml"] for r in named) == pytest.approx(tissue.n_tissue_voxels * vml)
    assert sum(r["flow_ml_per_min"] for r in named) == pytest.approx(6.0)


def test_one_inlet_is_the_single_trees_label_tissue(flow_tree):
    lab = np.ones((20, 10, 24), np.int16)
    lab[:, :, 12:] = 2
    aff = np.diag([2.0, 2.0, 2.0, 1.0])
    aff[:3, 3] = (-20, -10, -4)
    from savo_gui.core.tissue import Tissue

    tissue = Tissue(lab, aff)
    tm = label_tissue(split_territories(flow_tree.segments(), 3), tissue)
    ft = forest_territories(flow_tree, tissue, k=3)
    np.testing.assert_array_equal(ft.sub_labels, tm.labels)
    np.testing.assert_array_equal(ft.inlet_labels, (tm.labels > 0).astype(int))
    assert [s.name for s in ft.subs] == ["territory 1", "territory 2", "territory 3"]
    for s, row in zip(ft.subs, tm.table):
        assert s.volume_ml == pytest.approx(row["volume_ml"])
        assert s.flow_ml_per_min == pytest.approx(row["flow_ml_per_min"])


@pytest.mark.parametrize(
    "centroid, name",
    [
        ((-10, 15, 35), "ACA-L"),
        ((40, -15, 15), "MCA-R"),
        ((-22, -68, 5), "PCA-L"),
        ((25, -60, -35), "cerebellar-R"),
        ((0, -28, -30), "brainstem"),
        ((-24.9, -39.9, -24.9), "ACA-L"),  # just inside every border
    ],
)
def test_the_anatomical_rule_names_a_centroid_by_its_mni_region(centroid, name):
    assert anatomical_name(centroid) == name


def test_sub_territories_are_named_by_where_they_lie_not_by_their_flow_rank():
    forest = ica_with_posterior_largest()
    tissue = mni_hemisphere_tissue()
    assert looks_like_mni(tissue)[0]
    ft = forest_territories(forest, tissue, k=4)
    assert ft.naming == "anatomy"
    by_rank = {s.label: s.name for s in ft.subs}
    # the largest flow is the posterior branch: it is the PCA, not the MCA
    assert by_rank == {1: "PCA-L", 2: "MCA-L", 3: "ACA-L", 4: "cerebellar-L"}
    assert territory_name_colour(by_rank[1]) == territory_name_colour("PCA-L")
    assert territory_name_colour("PCA-L") != territory_name_colour("MCA-L")
    rows = {r["territory"]: r for r in ft.territory_table()}
    assert rows["PCA-L"]["n_terminals"] == 6 and rows["ACA-L"]["n_terminals"] == 3


def test_tissue_not_in_mni_space_is_named_by_rank_with_a_note_saying_why():
    ft = forest_territories(three_inlet_forest(), box_tissue())
    assert ft.naming == "rank"
    assert [s.name for s in ft.subs][:4] == ["ICA-L 1", "ICA-L 2", "ICA-L 3", "ICA-R 1"]
    assert "MNI" in ft.notes[0] and "front to back" in ft.notes[0]
    # forcing the rule names them anyway
    forced = forest_territories(three_inlet_forest(), box_tissue(), naming="anatomy")
    assert forced.naming == "anatomy" and forced.subs[0].name.endswith("-L")


def test_user_names_override_the_rule_and_one_name_makes_one_territory():
    ft = forest_territories(three_inlet_forest(), box_tissue(), k=2)
    named = name_territories(ft, {("ICA-L", 1): "left front", "ICA-L:2": "left front"})
    assert named.naming == "rank+user" and ft.subs[0].name == "ICA-L 1"  # a copy
    rows = {r["territory"]: r for r in named.territory_table()}
    assert rows["left front"]["n_terminals"] == 4
    left = np.count_nonzero(named.inlet_labels == 1)
    assert rows["left front"]["volume_ml"] == pytest.approx(left * box_tissue().voxel_volume_ml)
    assert np.array_equal(named.named_labels() == 1, named.inlet_labels == 1)
    with pytest.raises(ValueError, match="no sub-territory BA:7.*ICA-L:1"):
        name_territories(ft, {("BA", 7): "x"})
    with pytest.raises(ValueError, match="empty"):
        name_territories(ft, {("BA", 1): "  "})


def test_a_pca_fed_by_two_inlets_is_one_named_territory():
    tissue = mni_hemisphere_tissue()
    ica = Inlet("ICA-L", (-14.0, 3.0, -21.0))
    ba = Inlet("BA", (-2.0, -15.0, -20.0))
    mca = [(-58.0, y, 15.0) for y in (30.0, 0.0, -30.0)]
    aca = [(-6.0, y, 45.0) for y in (40.0, 15.0, -10.0)]
    pca_a = cluster((-20.0, -60.0, 10.0), 2)
    pca_b = cluster((-30.0, -85.0, 0.0), 3)
    cer = cluster((-25.0, -65.0, -35.0), 3)
    forest = forest_from_terminals([ica, ba], [[[aca, mca], pca_a], [pca_b, cer]])
    ft = forest_territories(forest, tissue, k=3)
    rows = {r["territory"]: r for r in ft.territory_table()}
    assert rows["PCA-L"]["inlets"] == ["ICA-L", "BA"]
    assert rows["PCA-L"]["n_terminals"] == 5
    assert {r["inlet"]: set(r["territories"]) for r in ft.inlet_table()} == {
        "ICA-L": {"PCA-L", "MCA-L", "ACA-L"},
        "BA": {"PCA-L", "cerebellar-L"},
    }
