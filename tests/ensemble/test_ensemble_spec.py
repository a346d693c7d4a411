"""Seeds and sweeps parse as written; members are the product; ensemble.toml round-trips."""

from __future__ import annotations

import pytest
from conftest import tiny_spec

from savo_gui.ensemble.spec import (
    EnsembleError,
    EnsembleSpec,
    parse_seeds,
    parse_sweeps,
    recorded_identity,
)


def test_seed_lists_and_ranges_include_both_ends():
    assert parse_seeds("0-15") == list(range(16))
    assert parse_seeds("3") == [3]
    assert parse_seeds("0-2, 8,10-11") == [0, 1, 2, 8, 10, 11]


@pytest.mark.parametrize("bad", ["", "5-2", "-1", "a", "0-3,2", "1,,2", "0-1e9"])
def test_bad_seed_lists_are_refused_with_the_text_quoted(bad):
    with pytest.raises(EnsembleError, match="--seeds"):
        parse_seeds(bad)


def test_sweeps_keep_order_and_types():
    sw = parse_sweeps(["gamma=3.0,3.2,3.4", "r_ex_m=5e-5,1.5e-4", "n_end=16,32"])
    assert list(sw) == ["gamma", "r_ex_m", "n_end"]
    assert sw["gamma"] == [3.0, 3.2, 3.4]
    assert sw["r_ex_m"] == [5e-5, 1.5e-4]
    assert sw["n_end"] == [16, 32] and all(type(v) is int for v in sw["n_end"])
    assert parse_sweeps(["init_topology=stationary,swaps"]) == {
        "init_topology": ["stationary", "swaps"]
    }


@pytest.mark.parametrize(
    "items, msg",
    [
        (["gama=3"], "not a parameter"),
        (["gamma"], "NAME=V1"),
        (["gamma=3,x"], "not a number"),
        (["n_end=16.5"], "whole number"),
        (["gamma=3", "gamma=3.2"], "given twice"),
        (["gamma=3,3"], "listed twice"),
    ],
)
def test_bad_sweeps_name_the_problem(items, msg):
    with pytest.raises(EnsembleError, match=msg):
        parse_sweeps(items)


def test_members_are_sets_times_seeds_with_readable_folders(small_tissue):
    spec = tiny_spec(small_tissue, seeds=[0, 7], sweep={"gamma": [3.0, 3.2], "r_ex_m": [5e-5]})
    names = [m.name for m in spec.members()]
    assert names == [
        "gamma=3.0,r_ex_m=5e-05/seed-0000",
        "gamma=3.0,r_ex_m=5e-05/seed-0007",
        "gamma=3.2,r_ex_m=5e-05/seed-0000",
        "gamma=3.2,r_ex_m=5e-05/seed-0007",
    ]
    m = spec.members()[2]
    assert m.params.gamma == 3.2 and m.params.r_ex_m == 5e-5 and m.params.n_end == 24
    assert m.relpath == "members/gamma=3.2,r_ex_m=5e-05/seed-0000"
    assert [m.name for m in tiny_spec(small_tissue, seeds=[1]).members()] == ["base/seed-0001"]
    named = tiny_spec(small_tissue, seeds=[1], sweep={"init_topology": ["swaps", "nonsense"]})
    a, b = named.members()
    assert a.name == "init_topology=swaps/seed-0001" and a.params.init_topology == "swaps"
    assert b.params is None and "init_topology" in b.problem


def test_an_invalid_parameter_set_makes_only_its_members_fail(small_tissue):
    spec = tiny_spec(small_tissue, sweep={"gamma": [3.0, 7.0]})
    ok, bad = spec.members()[:2], spec.members()[2:]
    assert all(m.params is not None and not m.problem for m in ok)
    assert all(m.params is None and "gamma must be at most 6" in m.problem for m in bad)


def test_ensemble_toml_round_trips_exactly(small_tissue, tmp_path):
    from savo_gui.io.volumes import save_labels_nifti

    spec = tiny_spec(small_tissue, seeds=[0, 3], sweep={"gamma": [3.0, 3.2]}, q_grey_per_s=0.0111)
    (tmp_path / "ensemble.toml").write_text(spec.to_toml())
    save_labels_nifti(small_tissue, tmp_path / "tissue.nii.gz")
    back = EnsembleSpec.read_toml(tmp_path / "ensemble.toml")
    assert back.identity() == spec.identity()
    assert back.differences(spec) == []
    assert recorded_identity(tmp_path / "ensemble.toml") == spec.identity()
    assert [m.name for m in back.members()] == [m.name for m in spec.members()]


def test_a_different_ensemble_is_told_apart(small_tissue):
    a = tiny_spec(small_tissue, seeds=[0, 1])
    assert any("seeds" in d for d in a.differences(tiny_spec(small_tissue, seeds=[0, 2])))
    assert any("steps" in d for d in a.differences(tiny_spec(small_tissue, steps=5000)))
    assert any("sweep" in d for d in a.differences(tiny_spec(small_tissue, sweep={"gamma": [3]})))


def test_inlets_round_trip_and_tell_ensembles_apart(small_tissue, tmp_path):
    from savo_gui.io.volumes import save_labels_nifti
    from savo_gui.model.forest import Inlet

    inlets = (Inlet("L", (-10, -6, -4)), Inlet("R", (7, 9, 3), "prescribed", 5.0))
    spec = tiny_spec(small_tissue, seeds=[0, 1])
    spec = EnsembleSpec(spec.tissue, None, spec.base, [0, 1], inlets=inlets)
    assert spec.root_mm == (-10.0, -6.0, -4.0)
    (tmp_path / "ensemble.toml").write_text(spec.to_toml())
    save_labels_nifti(small_tissue, tmp_path / "tissue.nii.gz")
    back = EnsembleSpec.read_toml(tmp_path / "ensemble.toml")
    assert back.inlets == inlets
    assert back.differences(spec) == []
    other = EnsembleSpec(spec.tissue, None, spec.base, [0, 1], inlets=inlets[:1])
    assert any("inlets" in d for d in spec.differences(other))
    with pytest.raises(EnsembleError, match="share the name"):
        EnsembleSpec(spec.tissue, None, spec.base, [0], inlets=(inlets[0], inlets[0]))
