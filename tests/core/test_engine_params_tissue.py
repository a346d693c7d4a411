"""The parameter model and the Tissue: validation, TOML round trip, geometry, distance map."""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w

from savo_gui.core.params import ParamError, Params, preset
from savo_gui.core.tissue import Tissue, TissueError


def test_defaults_are_the_papers_tables():
    p = Params()
    assert (p.gamma, p.r_root_m, p.mu_pa_s, p.m_b_w_per_m3) == (3.2, 1.5e-3, 3.6e-3, 648.0)
    assert (p.q_grey_per_s, p.q_white_per_s, p.r_ex_m, p.n_end) == (10.9e-3, 3.57e-3, 150e-6, 4096)
    assert (p.steps, p.t_init, p.t_final) == (10**10, 1e12, 1e-10)
    assert (p.a_wv, p.a_o, p.a_s) == (1e4, 1e15, 1e30)
    assert p.move_weights == (0.675, 0.075, 0.045, 0.005, 0.2)
    assert (p.d_small_m, p.d_large_m) == (1e-3, 1e-2)


@pytest.mark.parametrize(
    "bad, name",
    [
        ({"gamma": -1.0}, "gamma"),
        ({"n_end": 1}, "n_end"),
        ({"r_root_m": 0.0}, "r_root_m"),
        ({"t_init": float("nan")}, "t_init"),
        ({"n_end": 2.5}, "n_end"),
        ({"t_init": 1.0, "t_final": 2.0}, "t_final"),
        ({"steps": "many"}, "steps"),
    ],
)
def test_nonsense_parameters_are_refused_naming_the_parameter(bad, name):
    with pytest.raises(ParamError, match=name):
        Params.from_dict(bad)


def test_unknown_parameter_is_refused():
    with pytest.raises(ParamError, match="unknown parameter"):
        Params.from_dict({"gama": 3.0})


def test_parameters_round_trip_through_toml(tmp_path):
    p = Params(gamma=3.0, n_end=123, steps=4567)
    f = tmp_path / "p.toml"
    f.write_text(tomli_w.dumps({"params": p.to_dict()}))
    assert Params.from_toml(f) == p
    f.write_text("not = [valid")
    with pytest.raises(ParamError, match="not valid TOML"):
        Params.from_toml(f)


def test_quick_preview_preset_is_the_default_method_small():
    p = preset("quick-preview")
    # 256 terminals, 10.9e6 steps: well under a minute at the engine's ~1e6 steps/s
    assert p.n_end <= 512 and p.steps <= 20_000_000
    fast = preset("savo-fast", n_end=p.n_end)
    assert p.replace(checkpoint_every_steps=fast.checkpoint_every_steps) == fast


def test_world_voxel_round_trip_on_an_oblique_grid(oblique_tissue):
    ijk = np.random.default_rng(0).uniform(0, 9, (20, 3))
    back = oblique_tissue.world_mm_to_voxel(oblique_tissue.voxel_to_world_mm(ijk))
    assert np.allclose(back, ijk, atol=1e-12)


def test_distance_map_is_distance_to_nearest_non_tissue_voxel_in_metres():
    labels = np.zeros((9, 9, 9), np.int8)
    labels[1:8, 1:8, 1:8] = 1
    t = Tissue(labels, np.diag([2.0, 2.0, 2.0, 1.0]))
    d = t.distance_m
    assert d[4, 4, 4] == pytest.approx(4 * 2e-3)  # 4 voxels of 2 mm to the outside
    assert d[1, 4, 4] == pytest.approx(2e-3)
    assert d[0, 0, 0] == 0.0
    assert np.array_equal(t.surface, (labels > 0) & (d <= 2e-3 + 1e-12))
    assert t.grey_ml == pytest.approx(343 * 8e-3)


def test_tissue_touching_the_array_edge_is_surface():
    labels = np.ones((5, 5, 5), np.int8)
    t = Tissue(labels, np.eye(4))
    assert t.surface[0, 2, 2] and not t.surface[2, 2, 2]
    assert t.distance_m[2, 2, 2] == pytest.approx(3e-3)


@pytest.mark.parametrize(
    "labels, msg",
    [
        (np.zeros((4, 4, 4)), "no tissue"),
        (np.ones((4, 4)), "3-D"),
        (np.full((3, 3, 3), 7), "labels"),
    ],
)
def test_bad_label_volumes_are_refused_with_a_reason(labels, msg):
    with pytest.raises(TissueError, match=msg):
        Tissue(labels, np.eye(4))


def test_a_zero_voxel_size_is_refused():
    with pytest.raises(TissueError, match="singular"):
        Tissue(np.ones((3, 3, 3)), np.diag([1.0, 0.0, 1.0, 1.0]))
