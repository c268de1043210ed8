"""Reading what vo-eval is given: formats, frame naming, NaN poses, and the refusals."""

import numpy as np
import pytest

from eval.trajectory_files import match_files, read_for_eval
from vo_core.errors import InputError


def _kitti(path, n, index=None, nan_rows=()):
    rows = []
    for k in range(n):
        vals = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, float(k)]
        if k in nan_rows:
            vals = [float("nan")] * 12
        rows.append(([index[k]] if index is not None else []) + vals)
    np.savetxt(path, np.array(rows, dtype=float))
    return path


def test_formats_and_frame_naming(tmp_path, shared_data):
    k12 = read_for_eval(_kitti(tmp_path / "a.txt", 5))
    assert k12.fmt == "kitti" and not k12.names_frames
    k13 = read_for_eval(_kitti(tmp_path / "b.txt", 3, index=[4, 5, 9]))
    assert k13.names_frames and k13.traj.meta["frame_index"].tolist() == [4, 5, 9]
    tum = read_for_eval(shared_data / "evo_testdata" / "fr2_desk_ORB.txt")
    assert tum.fmt == "tum" and tum.names_frames


def test_12_column_estimate_of_other_length_is_refused(tmp_path):
    gt = read_for_eval(_kitti(tmp_path / "gt.txt", 20), role="ground truth")
    with pytest.raises(InputError, match="cannot be matched; nothing was computed") as e:
        match_files(gt, read_for_eval(_kitti(tmp_path / "est.txt", 15)))
    assert "\n" not in str(e.value) and "13-column" in str(e.value)
    # the same poses with frame indices are fine: 5 frames missing
    m = match_files(gt, read_for_eval(_kitti(tmp_path / "e13.txt", 15, index=list(range(15)))))
    assert m.frames_missing == 5


def test_not_a_trajectory(tmp_path, shared_data):
    with pytest.raises(InputError, match="not a trajectory"):
        read_for_eval(shared_data / "evo_testdata" / "PROVENANCE.md")
    (tmp_path / "w.txt").write_text("1 2 3 4 5\n")
    with pytest.raises(InputError, match="5 numbers a line"):
        read_for_eval(tmp_path / "w.txt")
    with pytest.raises(InputError, match="not found"):
        read_for_eval(tmp_path / "missing.txt")
    with pytest.raises(InputError, match="not the TUM format"):
        read_for_eval(_kitti(tmp_path / "k.txt", 3), fmt="tum")


def test_nan_estimate_poses_become_missing_frames_but_nan_ground_truth_aborts(tmp_path):
    gt = read_for_eval(_kitti(tmp_path / "gt.txt", 20), role="ground truth")
    est = read_for_eval(_kitti(tmp_path / "est.txt", 20, nan_rows=(3, 4)))
    assert est.dropped_nonfinite == [3, 4]
    m = match_files(gt, est)
    assert m.frames_missing == 2 and 3 not in m.grid_index
    with pytest.raises(InputError, match="ground truth .* NaN"):
        read_for_eval(_kitti(tmp_path / "gtn.txt", 20, nan_rows=(0,)), role="ground truth")


def test_kitti_and_tum_do_not_mix(tmp_path, shared_data):
    gt = read_for_eval(_kitti(tmp_path / "gt.txt", 20))
    with pytest.raises(InputError, match="cannot be paired"):
        match_files(gt, read_for_eval(shared_data / "evo_testdata" / "fr2_desk_ORB.txt"))
