"""Tables, CSV and plots: the protocol beside every number, n/a with reasons, one row per run."""

import csv

import numpy as np
import pytest

from eval.config import TrajectoryMetricsConfig
from eval.evaluate import evaluate_trajectory
from eval.matching import match_by_frame_index
from eval.report import metrics_table, plot_errors, plot_trajectories, results_markdown, write_results_csv
from eval.suite import SuiteRow
from vo_core.trajectory import from_poses
from support import turning_drive


def _drive(n):
    return turning_drive(n, 0.01, 0.03, [0.0, 0.0, 1.0])


def _row(method, n, noise, seq="01"):
    gt = _drive(n)
    est = gt.copy()
    est[:, :3, 3] += noise * np.sin(np.arange(n) * 0.1)[:, None]
    ev = evaluate_trajectory(match_by_frame_index(from_poses(gt), from_poses(est[2:], frame_indices=np.arange(2, n))),
                             TrajectoryMetricsConfig(align="7dof"))
    return SuiteRow(seq, method, method, "none", "ok", ev, fps=12.5, note=ev.reasons_line())


def test_table_and_markdown_name_the_protocol(tmp_path):
    rows = [_row("a", 250, 0.2), _row("b", 250, 0.5),
            SuiteRow("01", "learned", "learned", "none", "unavailable", note="front end 'learned' is not available")]
    table = metrics_table(rows[0].evaluation)
    assert "KITTI devkit 100-800 m" in table and "RMSE of positions, 7dof" in table and "2 missing" in table
    md = results_markdown(rows, "7dof")
    assert md.count("| a |") == 1 and "| unavailable |" in md and "Sim(3) Umeyama" in md
    header = next(line for line in md.splitlines() if line.startswith("| method"))
    assert header.count("7dof") >= 5 and "SfMLearner 5-frame" in header
    write_results_csv(tmp_path / "r.csv", rows)
    got = list(csv.DictReader(open(tmp_path / "r.csv")))
    assert [r["method"] for r in got] == ["a", "b", "learned"]
    assert float(got[0]["ate_rmse_m"]) == pytest.approx(rows[0].evaluation.ate_rmse_m, rel=1e-15)
    assert got[0]["frames_missing"] == "2" and got[0]["fps"] == "12.5" and got[2]["t_err_pct"] == ""
    assert "never interpolated" in got[0]["protocol"]


def test_plots_are_written(tmp_path):
    rows = [_row("a", 250, 0.2), _row("b", 250, 0.5)]
    assert plot_trajectories(tmp_path / "t.png", "01", rows, "7dof")
    assert plot_errors(tmp_path / "e.png", "01", rows, "7dof")
    for name in ("t.png", "e.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (tmp_path / name).stat().st_size > 20000
    short = [_row("a", 60, 0.2)]  # 59 m: no devkit segment; the figure says why
    assert short[0].evaluation.devkit is None
    assert not plot_errors(tmp_path / "s.png", "01", short, "7dof") and (tmp_path / "s.png").is_file()
