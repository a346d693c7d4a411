"""Members are ranked by the exact objective, never by a float total; spreads are per term."""

from __future__ import annotations

import json

from conftest import tiny_spec

from savo_gui.ensemble.summary import cost_key, read_members, write_tables


def _cost(c_s, c_w, c_v=0.0, c_o=0.0, a_wv=1e4, a_o=1e15, a_s=1e30):
    total = a_wv * (c_w + c_v) + a_o * c_o + a_s * c_s
    return {
        "C_w": c_w,
        "C_v": c_v,
        "C_o": c_o,
        "C_s": c_s,
        "total": total,
        "A_wv": a_wv,
        "A_o": a_o,
        "A_s": a_s,
        "uncovered_voxels": 0,
        "step": 1,
        "weighted": {
            "A_wv(C_w+C_v)": a_wv * (c_w + c_v),
            "A_o C_o": a_o * c_o,
            "A_s C_s": a_s * c_s,
        },
    }


def test_the_exact_key_resolves_what_a_float_total_cannot():
    a, b = _cost(5, 0.0300), _cost(5, 0.0301)
    assert a["total"] == b["total"]  # 5e30 swallows a difference of 1 in A_wv C_w
    assert cost_key(a) < cost_key(b)


def test_the_supply_count_comes_first_with_the_paper_weights():
    fewer_uncovered, cheaper = _cost(4, 9.0, c_o=1e-6), _cost(5, 0.001)
    assert cost_key(fewer_uncovered) < cost_key(cheaper)


def _fake_member(out, m, cost, state="finished", seconds=(1.0, 2.5)):
    d = out / m.relpath
    d.mkdir(parents=True)
    (d / "params.toml").write_text("")
    (d / "status.json").write_text(json.dumps({"state": state, "step": 10, "steps": 10}))
    (d / "cost.json").write_text(json.dumps(cost))
    rows = ["step,seconds"] + [f"{i},{s}" for i, s in enumerate(seconds)]
    (d / "progress.csv").write_text("\n".join(rows) + "\n")


def test_best_and_spread_per_parameter_set(small_tissue, tmp_path):
    spec = tiny_spec(small_tissue, seeds=[0, 1, 2], sweep={"gamma": [3.0, 3.2, 7.0]})
    ms = spec.members()
    costs = [_cost(5, 0.0301), _cost(5, 0.0300), _cost(6, 0.0001)]  # gamma=3.0: seed 1 best
    for m, c in zip(ms[:3], costs):
        _fake_member(tmp_path, m, c)
    _fake_member(tmp_path, ms[3], _cost(2, 0.05))
    _fake_member(tmp_path, ms[4], _cost(1, 0.05), state="running")  # unfinished: not ranked
    rows = write_tables(spec, tmp_path)
    assert [r.state for r in rows[6:]] == ["failed"] * 3  # gamma=7 is out of range
    assert "gamma must be at most" in rows[6].message
    assert rows[0].seconds == 3.5

    best = (tmp_path / "best.csv").read_text().splitlines()
    assert best[0].startswith("set,gamma,members,finished,best_member,best_seed,C_s,")
    assert best[1].startswith("gamma=3.0,3.0,3,3,members/gamma=3.0/seed-0001,1,5,")
    assert best[2].startswith("gamma=3.2,3.2,3,1,members/gamma=3.2/seed-0000,0,2,")
    assert best[3].startswith("gamma=7.0,7.0,3,0,,,")

    spread = [ln.split(",") for ln in (tmp_path / "spread.csv").read_text().splitlines()]
    cs = next(r for r in spread if r[0] == "gamma=3.0" and r[2] == "C_s")
    assert cs[3:] == ["3", "5", "5.0", "6", repr(1 / 5)]
    wv = next(r for r in spread if r[0] == "gamma=3.0" and r[2] == "A_wv(C_w+C_v)")
    assert [float(x) for x in wv[4:7]] == [0.0001 * 1e4, 0.03 * 1e4, 0.0301 * 1e4]

    summary = (tmp_path / "summary.csv").read_text().splitlines()
    assert summary[0].split(",")[:8] == [
        "member",
        "set",
        "seed",
        "gamma",
        "state",
        "step",
        "steps",
        "seconds",
    ]
    assert len(summary) == 1 + 9
    assert len(read_members(spec, tmp_path)) == 9
