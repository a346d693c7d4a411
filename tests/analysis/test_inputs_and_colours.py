"""Opening tree inputs by path, the default reference folder, camera framing and colours."""

from __future__ import annotations

import numpy as np
import pytest

from savo_gui.analysis.compare import BRAVA_ENV, default_reference_dir
from savo_gui.io.povray import frame_camera, radius_colours, territory_colours
from savo_gui.io.swc import write_swc
from savo_gui.io.treecsv import write_tree_csv
from savo_gui.io.trees import TreeInputError, expand_tree_inputs, read_run_directory, read_tree


def test_any_tree_input_opens_as_the_same_tree(tmp_path, flow_tree):
    run = tmp_path / "run"
    run.mkdir()
    write_tree_csv(flow_tree, run / "tree.csv")
    write_swc(flow_tree, tmp_path / "t.swc")
    for p in (run, run / "tree.csv", tmp_path / "t.swc"):
        t = read_tree(p)
        np.testing.assert_allclose(t.segments().length_mm, flow_tree.segments().length_mm)
    assert read_tree(run).name == "run"
    rd = read_run_directory(run)
    assert rd.tissue is None and rd.q_per_s() == (10.9e-3, 3.57e-3)
    with pytest.raises(TreeInputError, match="run directory"):
        read_tree(tmp_path)
    with pytest.raises(TreeInputError, match="not a tree"):
        (tmp_path / "x.txt").write_text("")
        read_tree(tmp_path / "x.txt")


def test_a_folder_of_swc_files_expands_to_its_files_in_order(tmp_path, y_tree):
    for n in ("b.swc", "a.swc"):
        write_swc(y_tree, tmp_path / n)
    assert [p.name for p in expand_tree_inputs([tmp_path])] == ["a.swc", "b.swc"]
    with pytest.raises(TreeInputError, match="no such file"):
        expand_tree_inputs([tmp_path / "missing.swc"])


def test_reference_folder_comes_from_the_environment_first(tmp_path, monkeypatch):
    monkeypatch.setenv(BRAVA_ENV, str(tmp_path))
    assert default_reference_dir() == tmp_path


def test_camera_frames_the_points_centred_and_inside_the_image():
    pts = np.array([[0, -10, -5], [0, 10, 5], [0, 0, 0]], float)
    cam = frame_camera(pts, view="left", width=400, height=300)
    c, r, d = cam.project(pts)
    assert c[2] == pytest.approx(200) and r[2] == pytest.approx(150)
    assert np.all((c > 0) & (c < 400) & (r > 0) & (r < 300)) and np.all(d > 0)
    # seen from the left (looking along +x, superior up) anterior (+y) is on the left
    assert c[1] < c[0] and r[1] < r[0]


def test_territory_and_radius_colours():
    t = territory_colours([0, 1, 4], 3)
    assert np.allclose(t[0], t[0][0])  # trunk grey
    assert not np.allclose(t[1], t[2])  # territory 1 and its mirror differ
    rc = radius_colours([0.1, 1.0, 10.0])
    assert rc[0][2] > rc[0][1] and rc[2][1] > rc[2][2]  # viridis: thin purple, thick yellow
    np.testing.assert_allclose(radius_colours([0.0, 1.0])[0], 0.0)
