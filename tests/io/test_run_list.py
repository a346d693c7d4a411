"""A run directory read back for a list of runs: progress.csv gives back the chunk reports
the anneal yielded, its last row is read from the file's end (a row being written ignored),
params.toml records what a run was made from, and a folder of runs is listed newest first
with each run's state, steps and best terms, an unreadable one with the reason."""

from __future__ import annotations

import json

import numpy as np
import pytest

from savo_gui.core.params import preset
from savo_gui.io.lock import DirectoryLock, LockOwner
from savo_gui.io.rundir import (
    PROGRESS_HEADER,
    RunDirectory,
    last_progress_row,
    read_progress,
    read_status,
)
from savo_gui.io.runlist import list_runs, summarise_run


@pytest.fixture
def small_run(tmp_path, small_tissue):
    """A short anneal of the small tissue, stopped part-way; (directory, reports yielded)."""
    params = preset("quick-preview").replace(n_end=16, steps=200_000)
    root = small_tissue.voxel_to_world_mm(np.array(small_tissue.shape) // 2)
    rd = RunDirectory.create(
        tmp_path / "20261217-0912-small-16", small_tissue, root, params, seed=2,
        source={"tissue_name": "small ellipsoid", "angiogram": "/data/tof.nii.gz"},
    )  # fmt: skip
    ann = rd.new_annealer()
    reports = []
    for _ in range(4):
        rep = ann.run(5_000)
        rd.record(rep)
        reports.append(rep)
    rd.finish(ann)
    return rd.path, reports


def test_progress_csv_reads_back_as_the_chunk_reports_the_anneal_yielded(small_run):
    path, reports = small_run
    params = RunDirectory.open(path).params
    back = read_progress(path, params)
    assert [r.step for r in back] == [r.step for r in reports]
    for got, want in zip(back, reports):
        assert got.steps_total == want.steps_total and got.done == want.done
        assert got.temperature == pytest.approx(want.temperature, rel=1e-9)
        for which in ("current", "best"):
            g, w = getattr(got, which), getattr(want, which)
            assert g.c_s == w.c_s
            for term in ("c_w", "c_v", "c_o"):
                assert getattr(g, term) == pytest.approx(getattr(w, term), rel=1e-9, abs=1e-30)
            assert g.weighted() == pytest.approx(w.weighted(), rel=1e-9)
        assert got.acceptance.keys() == want.acceptance.keys()
        for kind, rate in want.acceptance.items():
            assert got.acceptance[kind] == (None if rate is None else pytest.approx(rate))
        assert got.seconds == pytest.approx(want.seconds, rel=1e-9)
    assert [r.step for r in read_progress(path, params, upto_step=10_000)] == [5_000, 10_000]


def test_a_reopened_runs_history_carries_the_supply_the_anneal_counted(small_run):
    """The live plots' first two lines (unsupplied tissue, overlap) are the supply: a reopened
    run's replayed history must carry it where the anneal counted it."""
    path, reports = small_run
    rd = RunDirectory.open(path)
    back = rd.read_progress()
    counted = [(g, w) for g, w in zip(back, reports, strict=True) if w.supply is not None]
    assert counted
    for got, want in counted:
        assert got.supply == want.supply
    assert all(g.n_end == 16 for g in back)
    assert all(r.supply is None for r in read_progress(path, rd.params))  # no voxel count given


def test_the_last_progress_row_is_read_from_the_end_and_a_row_being_written_is_ignored(
    tmp_path,
):
    rows = [[str(i * 10), *("0.5" for _ in PROGRESS_HEADER[1:])] for i in range(1, 2001)]
    text = ",".join(PROGRESS_HEADER) + "\n" + "".join(",".join(r) + "\n" for r in rows)
    (tmp_path / "progress.csv").write_text(text + "20010,0.5,0.")  # half a row
    assert len(text) > 50_000
    row = last_progress_row(tmp_path)
    assert row["step"] == "20000" and list(row) == PROGRESS_HEADER
    (tmp_path / "progress.csv").write_text(",".join(PROGRESS_HEADER) + "\n")
    assert last_progress_row(tmp_path) is None
    assert last_progress_row(tmp_path / "nowhere") is None


def test_params_toml_records_what_the_run_was_made_from(small_run, tmp_path, small_tissue):
    path, _ = small_run
    rd = RunDirectory.open(path)
    assert rd.source == {"tissue_name": "small ellipsoid", "angiogram": "/data/tof.nii.gz"}
    assert rd.tissue.name == "small ellipsoid"  # not ".../tissue.nii.gz"
    # a run made without it (savo run, older versions): the tissue is named after the folder
    plain = RunDirectory.create(
        tmp_path / "20261201-101010-old-run", small_tissue, rd.root_mm, rd.params, seed=2
    )
    assert plain.source == {}
    assert "[source]" not in (plain.path / "params.toml").read_text()
    assert RunDirectory.open(plain.path).tissue.name == "old-run"
    # the source does not make another run of the same one
    again = RunDirectory.create(path, small_tissue, rd.root_mm, rd.params, seed=2, source={})
    assert again.source == rd.source


def test_a_folder_of_runs_is_listed_newest_first_with_state_steps_and_best_terms(
    small_run, tmp_path
):
    path, reports = small_run
    cost = json.loads((path / "cost.json").read_text())
    run = summarise_run(path)
    assert (run.state, run.step, run.steps, run.n_end) == ("stopped", 20_000, 200_000, 16)
    assert run.resumable and run.tissue_name == "small ellipsoid"
    t = run.terms
    assert t.source == "cost.json" and t.supply == cost["C_s"]
    assert t.uncovered_voxels == cost["uncovered_voxels"]
    assert t.uncovered_fraction == pytest.approx(cost["uncovered_voxels"] / cost["n_tissue_voxels"])
    m_b = RunDirectory.open(path).params.m_b_w_per_m3
    assert t.volume_ml == pytest.approx(cost["C_v"] / m_b * 1e6)

    # killed while running: interrupted, and its terms are the last progress row's
    st = json.loads((path / "status.json").read_text())
    (path / "status.json").write_text(json.dumps(dict(st, state="running")))
    run = summarise_run(path)
    assert run.state == "interrupted" and run.resumable
    assert run.terms.source == "progress.csv" and run.terms.supply == reports[-1].best.c_s
    # running in a live process: running, not resumable
    lock = DirectoryLock(path, LockOwner.current("a test"))
    lock.acquire()
    try:
        assert read_status(path)["state"] == "running"
        assert summarise_run(path).state == "running" and not summarise_run(path).resumable
    finally:
        lock.release()

    newer = tmp_path / "newer"
    newer.mkdir()
    toml = (path / "params.toml").read_text()
    (newer / "params.toml").write_text(
        toml.replace(toml.split("created_utc = ")[1].split("\n")[0], '"2099-01-01T00:00:00+00:00"')
    )
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "params.toml").write_text("this is not toml [")
    (tmp_path / "not-a-run").mkdir()
    runs = list_runs(tmp_path, extra=[path, tmp_path / "not-a-run"])
    names = [r.name for r in runs]
    assert sorted(names) == sorted(["newer", "broken", path.name])  # each once, runs only
    assert names.index("newer") < names.index(path.name)  # newest first
    bad = runs[names.index("broken")]
    assert "params.toml" in bad.problem and bad.terms is None
    assert runs[names.index("newer")].state == "unknown"  # no status.json yet
    assert list_runs(tmp_path / "no such folder") == []
