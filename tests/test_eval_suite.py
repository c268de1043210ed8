"""Suites run methods through the registry and the front-end interface; missing ones are 'unavailable'."""

import sys
import types

import numpy as np
import pytest

from eval.config import TrajectoryMetricsConfig
from eval.evaluate import evaluate_trajectory
from eval.matching import match_by_frame_index
from eval.suite import MethodSpec, SuiteSequence, evaluate_traj_dir, parse_methods
from vo_app import registry
from vo_app.suite import run_suite, unavailable_reason
from vo_core.camera import Camera
from vo_core.errors import InputError
from vo_core.frontend import FrontEnd, RelativePoseMeasurement, StepResult
from vo_core.sources.base import FrameSource, SourceOptions
from vo_core.trajectory import read_kitti
from support import turning_drive


def _drive(n):
    return turning_drive(n, 0.015, 0.05, [0.05, 0.0, 1.2])


class DriveSource(FrameSource):
    """Blank 32×24 frames with known ground truth."""

    name = "drive"

    def __init__(self, n=150, options=None):
        super().__init__(options)
        self.gt = _drive(n)

    def _num_total(self):
        return len(self.gt)

    def _load(self, index):
        return np.zeros((24, 32), np.uint8)

    def _raw_camera(self):
        return Camera.from_params(30.0, 30.0, 15.5, 11.5, 32, 24)

    def _gt_raw(self):
        return self.gt


class HalfScaleFrontEnd(FrontEnd):
    """Reports ground truth at half scale and loses every frame whose index is 5 mod 50."""

    name = "halfscale"

    def reset(self):
        self.last = None

    def step(self, frame):
        T = frame.T_world_cam.copy()
        T[:3, 3] *= 0.5
        meas = [] if self.last is None else [RelativePoseMeasurement(self.last[0], frame.index,
                                                                     np.linalg.inv(self.last[1]) @ T)]
        self.last = (frame.index, T)
        return StepResult(frame.index, frame.timestamp, T, measurements=meas)

    def run(self, frames, progress=None):
        res = super().run(frames, progress)
        res.steps = [s for s in res.steps if s.index % 50 != 5]
        return res


@pytest.fixture
def registered_fakes(monkeypatch):
    mod = types.ModuleType("monovo_test_frontends")
    mod.HalfScaleFrontEnd = HalfScaleFrontEnd
    monkeypatch.setitem(sys.modules, "monovo_test_frontends", mod)
    monkeypatch.setitem(registry.BUILTIN_FRONTENDS, "halfscale", "monovo_test_frontends:HalfScaleFrontEnd")
    monkeypatch.setitem(registry.BUILTIN_FRONTENDS, "notbuilt", "monovo_no_such_module:Nothing")


def test_run_suite_evaluates_through_the_front_end_interface(registered_fakes, tmp_path):
    seqs = [SuiteSequence("drive", lambda: DriveSource()),
            SuiteSequence("strided", lambda: DriveSource(options=SourceOptions(stride=2)))]
    methods = parse_methods("halfscale,notbuilt", "none,gtsam")
    rows = run_suite(seqs, methods, TrajectoryMetricsConfig(align="7dof"), tmp_path, progress_bar=False)
    by = {(r.sequence, r.method): r for r in rows}
    assert len(rows) == 8
    ok = by[("drive", "halfscale")]
    assert ok.status == "ok" and ok.fps > 0
    ev = ok.evaluation
    assert ev.frames_missing == 3 and ev.frames_evaluated == 147  # frames 5, 55, 105
    assert ev.t_err_pct == pytest.approx(0.0, abs=1e-9) and ev.ate_rmse_m == pytest.approx(0.0, abs=1e-9)
    # the written trajectory names its frames (13 columns) and re-scores identically
    back = read_kitti(ok.trajectory_file)
    assert 5 not in back.meta["frame_index"] and back.num_poses == 147
    assert by[("drive", "halfscale+gtsam")].status == "ok"  # the same pipeline, with the pose graph
    assert "not available" in by[("drive", "notbuilt")].note
    # with stride 2 the grid is the yielded frames: 75 frames, every odd source index dropped
    st = by[("strided", "halfscale")].evaluation
    assert st.frames_evaluated + st.frames_missing == 75 and st.snippets[5].num_windows > 0


def test_gtsam_back_end_rows_pair_refined_poses_with_their_frames(registered_fakes):
    pytest.importorskip("gtsam")
    rows = run_suite([SuiteSequence("drive", lambda: DriveSource(120))], parse_methods("halfscale", "none,gtsam"),
                     TrajectoryMetricsConfig(align="7dof"), progress_bar=False)
    raw, refined = rows
    assert refined.method == "halfscale+gtsam" and refined.status == "ok", refined.note
    # consistent odometry: the graph leaves it as it is, on the same 117 frames
    assert refined.evaluation.frames_evaluated == raw.evaluation.frames_evaluated == 117
    assert refined.evaluation.ate_rmse_m < 1e-6 and refined.evaluation.t_err_pct < 1e-4


def test_sources_that_fail_to_open_and_unknown_names(registered_fakes):
    def broken():
        raise InputError("KITTI root not found: /nowhere")

    rows = run_suite([SuiteSequence("x", broken)], [MethodSpec("halfscale")], TrajectoryMetricsConfig(),
                     progress_bar=False)
    assert rows[0].status == "failed" and "not found" in rows[0].note
    with pytest.raises(InputError, match="unknown front end"):
        run_suite([SuiteSequence("x", broken)], [MethodSpec("orbb")], TrajectoryMetricsConfig(), progress_bar=False)
    with pytest.raises(InputError, match="unknown back end"):  # a typo stops the suite before any run
        run_suite([SuiteSequence("x", broken)], parse_methods("halfscale", "none,ceres"), TrajectoryMetricsConfig(),
                  progress_bar=False)


def test_traj_dir_layout(shared_data, tmp_path):
    d = shared_data / "kitti_odom_gt"
    for m in ("LongruiDong_IMLS", "kitti-odom-eval_example_0"):
        (tmp_path / m).mkdir()
        (tmp_path / m / "10.txt").symlink_to(d / "peer_results" / m / "10.txt")
    seqs = [SuiteSequence("10", gt_path=d / "poses" / "10.txt"), SuiteSequence("09", gt_path=d / "poses" / "09.txt")]
    rows = evaluate_traj_dir(tmp_path, seqs, None, TrajectoryMetricsConfig(align="6dof"))
    by = {(r.sequence, r.method): r for r in rows}
    direct = evaluate_trajectory(
        match_by_frame_index(read_kitti(d / "poses" / "10.txt"), read_kitti(d / "peer_results" / "LongruiDong_IMLS" / "10.txt")),
        TrajectoryMetricsConfig(align="6dof"))
    assert by[("10", "LongruiDong_IMLS")].evaluation.t_err_pct == direct.t_err_pct
    assert by[("10", "kitti-odom-eval_example_0")].evaluation.frames_missing == 4
    assert by[("09", "LongruiDong_IMLS")].status == "failed" and "no result file" in by[("09", "LongruiDong_IMLS")].note
    rows = evaluate_traj_dir(tmp_path, seqs[:1], ["orb"], TrajectoryMetricsConfig())
    assert rows[0].status == "unavailable"


def test_online_back_end_after_an_offline_front_end_is_unavailable_not_failed():
    assert "offline" in unavailable_reason(MethodSpec("colmap", "gtsam"))
    assert unavailable_reason(MethodSpec("orb", "gtsam")) is None
