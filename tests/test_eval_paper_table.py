"""vo-eval --table: layout, the mean block, the best marked, fixed decimals, and re-tabulating results.csv."""

import csv
import io

import numpy as np
import pytest

from eval.paper_table import TableRecord, parse_columns, render_table
from vo_core.errors import InputError

COLS = parse_columns("t_err,r_err,ate,snippet_5,fps", (5, 3))


def _rec(seq, method, t, r, ate, sn, fps, status="ok"):
    return TableRecord(seq, method, status, {"t_err_pct": t, "r_err_deg_per_100m": r, "ate_rmse_m": ate,
                                             "snippet_ate_5_mean": sn, "snippet_ate_5_std": None if sn is None
                                             else sn / 2, "fps": fps})


@pytest.fixture
def records():
    return [
        _rec("09", "orb", 2.613, 0.29, 10.7291, 0.0142, 13.7),
        _rec("09", "klt", 1.234, 0.31, 7.686e-15, 0.0151, 19.2),
        _rec("09", "mine", 0.981, 0.12, 1.732, 0.0110, None),
        _rec("10", "orb", 2.221, 0.37, 3.356, 0.0121, 12.1),
        _rec("10", "klt", None, None, 4.012, 0.0117, 18.0),   # t_err/r_err not computed for klt on 10
        _rec("10", "mine", 1.463, 0.58, 1.646, 0.0113, None),
        _rec("short", "orb", None, None, 0.3191, 0.0300, 12.5),  # no 100 m segment: nobody has t_err
        _rec("short", "klt", None, None, 0.3112, 0.0090, 13.0),
        _rec("short", "mine", None, None, 0.2000, 0.0100, None),
    ]


def _md_rows(text):
    """{(block, method): [cells]} of a Markdown table (the block name carried down)."""
    out, block = {}, None
    for line in text.splitlines():
        if not line.startswith("| ") or line.startswith("| sequence"):
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        block = cells[0] or block
        out[(block, cells[1])] = cells[2:]
    return out


def _num(cell):
    return None if cell == "n/a" else float(cell.replace("*", "").split(" ± ")[0])


def test_markdown_mean_block_is_the_mean_of_the_rows_and_best_is_the_minimum(records):
    md = render_table(records, "md", COLS, "7dof")
    rows = _md_rows(md)
    assert [k for k in rows] == [(b, m) for b in ("09", "10", "short", "mean") for m in ("orb", "klt", "mine")]
    for k, c in enumerate(COLS):
        for m in ("orb", "klt", "mine"):
            vals = [r.values[c.key] for r in records if r.method == m]
            defined = [v for r, v in zip([r for r in records if r.method == m], vals)
                       if any(x.values[c.key] is not None for x in records if x.sequence == r.sequence)]
            mean = _num(rows[("mean", m)][k])
            if any(v is None for v in defined) or not defined:
                assert mean is None, (c.name, m)  # lacks a value where others have one: no mean
            else:
                assert mean == pytest.approx(round(float(np.mean(defined)), c.decimals), abs=1e-12), (c.name, m)
        for block in ("09", "10", "short", "mean"):
            cells = {m: rows[(block, m)][k] for m in ("orb", "klt", "mine")}
            vals = {m: _num(v) for m, v in cells.items() if _num(v) is not None}
            bold = {m for m, v in cells.items() if v.startswith("**")}
            if len(vals) >= 2:
                target = max(vals.values()) if c.higher_is_better else min(vals.values())
                assert bold == {m for m, v in vals.items() if v == target}, (block, c.name)
            else:
                assert not bold
    # r_err's mean covers 09 and 10 only (nobody has it on "short"); klt lacks 10 → n/a
    assert rows[("mean", "orb")][1] == f"**{np.mean([0.29, 0.37]):.2f}**" and rows[("mean", "klt")][1] == "n/a"
    assert "r_err over 09, 10" in md
    # fixed decimals per metric, never an exponent
    assert rows[("09", "klt")][2] == "**0.000**" and not any("e-" in c for r in rows.values() for c in r)
    assert rows[("09", "orb")][:3] == ["2.61", "0.29", "10.729"] and rows[("09", "orb")][3] == "0.014 ± 0.007"
    assert rows[("09", "orb")][4] == "13.7" and rows[("09", "klt")][4] == "**19.2**"  # fps: highest is best
    header = md.splitlines()[0]
    assert header == "| sequence | method | t_err [%] | r_err [deg/100 m] | ATE [m] | snippet ATE 5 [m] | fps [frames/s] |"
    assert "KITTI devkit" in md and "Sim(3) Umeyama" in md and md.count("SfMLearner") == 1  # protocol once


def test_latex_and_csv(records):
    tex = render_table(records, "latex", COLS, "6dof")
    assert r"\toprule" in tex and r"\bottomrule" in tex and "SE(3) Umeyama" in tex
    line = next(ln for ln in tex.splitlines() if ln.startswith("09 & orb"))
    assert line.count("&") == 6 and r"\textbf{13.7}" not in line and r"0.014 $\pm$ 0.007" in line
    assert r"t\_err [\%]" in tex and r"\textbf{0.98}" in tex
    got = list(csv.DictReader(io.StringIO(render_table(records, "csv", COLS, "7dof"))))
    assert [(r["sequence"], r["method"]) for r in got][-3:] == [("mean", "orb"), ("mean", "klt"), ("mean", "mine")]
    ate = [float(r["ATE [m]"]) for r in got if r["method"] == "orb" and r["sequence"] != "mean"]
    mean_orb = next(r for r in got if r["sequence"] == "mean" and r["method"] == "orb")
    assert float(mean_orb["ATE [m]"]) == pytest.approx(round(np.mean([10.7291, 3.356, 0.3191]), 3))
    assert ate == [10.729, 3.356, 0.319] and mean_orb["snippet ATE 5 std [m]"] != ""


def test_unavailable_rows_and_bad_columns(records):
    recs = records + [TableRecord("09", "colmap", "unavailable"), TableRecord("10", "colmap", "unavailable"),
                      TableRecord("short", "colmap", "unavailable")]
    rows = _md_rows(render_table(recs, "md", COLS, "7dof"))
    assert rows[("09", "colmap (unavailable)")] == ["n/a"] * 5 and rows[("mean", "colmap")] == ["n/a"] * 5
    no_fps = [TableRecord(r.sequence, r.method, r.status, {**r.values, "fps": None}) for r in records]
    assert "fps" not in render_table(no_fps, "md", COLS, "7dof").splitlines()[0]  # scored files: no speed column
    with pytest.raises(InputError, match="unknown --table-columns entry 'snippet_7'"):
        parse_columns("ate,snippet_7", (5, 3))


def test_lost_and_fallback_columns_are_counts_with_their_protocol():
    from eval.paper_table import TableRecord, parse_columns, render_table

    recs = [TableRecord("s1", "klt", "ok", {"ate_rmse_m": 0.5, "lost_frames": 5.0, "fallback_frames": 0.0}),
            TableRecord("s1", "hybrid", "ok", {"ate_rmse_m": 0.4, "lost_frames": 0.0, "fallback_frames": 2.0})]
    text = render_table(recs, "md", parse_columns("ate,lost,fallback", (5, 3)), "7dof")
    rows = [line for line in text.splitlines() if line.startswith("|") and ("klt" in line or "hybrid" in line)]
    assert "| 5 |" in rows[0] and "**0** |" in rows[0].replace(" ", " ")  # klt: 5 lost, no fallback (best)
    assert "**0**" in rows[1] and "| 2 |" in rows[1]
    assert "fallback: frames posed by a fallback" in text


def test_rows_that_could_be_misread_are_named_in_the_footnote():
    from eval.paper_table import TableRecord, parse_columns, render_table

    cols = parse_columns("ate", (5, 3))
    with_orb = render_table([TableRecord("s1", "orb+gtsam", "ok", {"ate_rmse_m": 0.5})], "md", cols, "7dof")
    assert "not ORB-SLAM" in with_orb
    without = render_table([TableRecord("s1", "klt", "ok", {"ate_rmse_m": 0.5})], "md", cols, "7dof")
    assert "ORB-SLAM" not in without
    assert "+gtsam: online ISAM2" in with_orb and "bundle adjustment (GTSAM)" not in with_orb
    with_ba = render_table([TableRecord("s1", "klt+gtsam-ba", "ok", {"ate_rmse_m": 0.5}),
                            TableRecord("s1", "orb-map", "ok", {"ate_rmse_m": 0.4})], "md", cols, "7dof")
    assert "+gtsam-ba: sliding-window bundle adjustment" in with_ba and "orb-map: ORB features tracked" in with_ba
    assert "not ORB-SLAM" not in with_ba and "+gtsam: online" not in with_ba
