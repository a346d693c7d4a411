"""The engine describes itself: one move table, named state, checkpoints that name their fields.

The move table (``savo_gui.core.registry.MOVES``) is the one list of move kinds: the
parameters' weights, the loop's kind numbers, the probes, the counters, the progress.csv
columns and the GUI's acceptance plot all come from it. Checkpoints store the names of their
scalars and counters; a checkpoint written before (format 1, numbered slots, 17 or 23 of
them) is migrated and resumes bit-identically.
"""

from __future__ import annotations

import csv
import hashlib
import io
import shutil
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from savo_gui.cli import build_parser, main
from savo_gui.commands.run import params_from_args, tissue_and_root
from savo_gui.core import kernels as K
from savo_gui.core.annealer import Annealer, CheckpointError
from savo_gui.core.params import PRESETS, Params
from savo_gui.core.registry import MOVE_NAMES, MOVES, PROPOSALS
from savo_gui.io.rundir import PROGRESS_HEADER, RunDirectory

DATA = Path(__file__).resolve().parents[1] / "data"
#: written by the engine of 2026-12-16 (format 1, 23 integer slots): `savo run --demo --n-end
#: 64 --steps 2e5 --seed 7` (the default preset) stopped at step 100,000
FORMAT1 = DATA / "checkpoint-format1-demo64.npz"
ARGS = ["--demo", "--n-end", "64", "--steps", "2e5", "--seed", "7", "--quiet"]


def test_every_move_kind_has_a_weight_a_proposal_and_a_column():
    names = {f.name for f in fields(Params)}
    for m in MOVES:
        assert m.weight in names, m
        assert m.step is None or m.step in names, m
        assert m.proposal in PROPOSALS
        assert f"acc_{m.name}" in PROGRESS_HEADER
    assert Params().kind_weights == tuple(getattr(Params(), m.weight) for m in MOVES)
    # the paper's kinds first, in the order of its Table of move weights
    assert MOVE_NAMES[:5] == ("bif_small", "bif_large", "term_small", "term_large", "swap")
    for preset in PRESETS.values():  # every weight a preset sets is a kind's
        for k in preset:
            assert not k.startswith("w_") or k in {m.weight for m in MOVES}, k


def test_progress_csv_has_the_acceptance_of_every_kind_the_default_preset_draws(tmp_path):
    out = tmp_path / "run"
    assert main(["run", *ARGS[:4], "5e4", *ARGS[5:], "--out", str(out)]) == 0
    with open(out / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    params = RunDirectory.open(out).params
    for m, w in zip(MOVES, params.kind_weights):
        col = [r[f"acc_{m.name}"] for r in rows]
        if w > 0:  # local swaps and aimed terminal moves were missing before
            assert all(c != "" and 0.0 <= float(c) <= 1.0 for c in col), m.name
        else:
            assert all(c == "" for c in col), m.name


def test_the_probes_evaluate_exactly_the_kinds_that_cannot_change_supply():
    for m, probed in zip(MOVES, K.KIND_PROBED):
        assert bool(probed) == (not m.changes_supply) == ("C_s" not in m.terms)


def _stopped_like_the_fixture(d: Path) -> RunDirectory:
    args = build_parser().parse_args(["run", *ARGS, "--out", str(d)])
    tissue, root = tissue_and_root(args)
    return RunDirectory.create(d, tissue, root, params_from_args(args), args.seed)


def _rewrite(path: Path, change):
    """Edit a checkpoint's arrays and write it back with a valid checksum."""
    d = Annealer.read_checkpoint(path)
    change(d)
    buf = io.BytesIO()
    np.savez(buf, **d)
    payload = buf.getvalue()
    digest = hashlib.sha256(payload).hexdigest().encode()
    path.write_bytes(b"SAVOCKPT1\n" + digest + b"\n" + payload)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref") / "run"
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    return (d / "tree.csv").read_bytes()


@pytest.mark.parametrize("slots", [23, 17])
def test_a_format1_checkpoint_is_migrated_and_resumes_bit_identically(
    slots, uninterrupted, tmp_path, capsys
):
    d = tmp_path / "run"
    _stopped_like_the_fixture(d)
    shutil.copy(FORMAT1, d / "checkpoint.npz")
    if slots == 17:  # written before the options existed: no counters of theirs

        def drop_options(cp):
            cp["xs"] = cp["xs"][:17]

        _rewrite(d / "checkpoint.npz", drop_options)
    assert int(Annealer.read_checkpoint(d / "checkpoint.npz")["format"]) == 1
    ann = RunDirectory.open(d).resume()
    assert ann.step == 100_000
    if slots == 23:  # the counters arrive under their kinds' names
        assert ann.counts[K.C_PROPOSED].sum() == 100_000
    assert main(["run", *ARGS, "--out", str(d)]) == 0
    assert "resuming" in capsys.readouterr().err
    assert (d / "tree.csv").read_bytes() == uninterrupted
    assert int(Annealer.read_checkpoint(d / "checkpoint.npz")["format"]) == 2


def test_a_checkpoint_names_its_fields(tmp_path):
    d = tmp_path / "run"
    assert main(["run", *ARGS[:4], "2e4", *ARGS[5:], "--out", str(d)]) == 0
    cp = Annealer.read_checkpoint(d / "checkpoint.npz")
    assert [str(x) for x in cp["fs_names"]] == list(K.FS_NAMES)
    assert [str(x) for x in cp["xs_names"]] == list(K.XS_NAMES)
    assert [str(x) for x in cp["kind_names"]] == list(MOVE_NAMES)
    assert cp["counts"].shape == (2, len(MOVES))
    step = list(K.XS_NAMES).index("step")
    assert int(cp["xs"][step]) == 20_000


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda cp: cp.update(format=np.int64(3)), "format 3 is not supported"),
        (lambda cp: cp.update(kind_names=np.array([*MOVE_NAMES[:-1], "teleport"])), "teleport"),
        (lambda cp: cp.update(xs_names=np.array([*K.XS_NAMES[:-1], "spin"])), "spin"),
    ],
    ids=["newer format", "unknown move kind", "unknown scalar"],
)
def test_a_checkpoint_this_version_cannot_read_is_refused_saying_how_to_go_on(
    change, words, tmp_path, capsys
):
    d = tmp_path / "run"
    assert main(["run", *ARGS[:4], "2e4", *ARGS[5:], "--out", str(d)]) == 0
    _rewrite(d / "checkpoint.npz", change)
    with pytest.raises(CheckpointError, match=words):
        RunDirectory.open(d).resume()
    capsys.readouterr()
    assert main(["run", *ARGS[:4], "2e4", *ARGS[5:], "--out", str(d)]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert "version" in err or "delete" in err


def test_an_old_progress_csv_is_rewritten_under_todays_columns_on_resume(tmp_path):
    d = tmp_path / "run"
    rd = _stopped_like_the_fixture(d)
    old_head = [c for c in PROGRESS_HEADER if c not in ("acc_swap_local", "acc_bif_opt")]
    old_head = [c for c in old_head if c != "acc_term_aim"]
    rows = [[str(50_000 * (i + 1)) if c == "step" else "0.5" for c in old_head] for i in range(3)]
    (d / "progress.csv").write_text("\n".join(",".join(r) for r in [old_head, *rows]) + "\n")
    rd.trim_progress(100_000)
    with open(d / "progress.csv", newline="") as fh:
        got = list(csv.reader(fh))
    assert got[0] == PROGRESS_HEADER and len(got) == 3
    i = PROGRESS_HEADER.index
    assert got[1][i("acc_swap")] == "0.5" and got[1][i("acc_term_aim")] == ""
