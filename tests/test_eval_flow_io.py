"""KITTI flow PNG and .flo readers/writers on the devkit sample."""

import cv2
import numpy as np
import pytest

from eval.flow_io import read_flo, read_kitti_flow_png, write_flo, write_kitti_flow_png
from vo_core.errors import InputError


def test_kitti_png_decoding_by_hand(shared_data):
    path = shared_data / "kitti2015_devkit_flow_disp_sample" / "flow_gt.png"
    flow, valid = read_kitti_flow_png(path)
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)  # B, G, R order
    assert flow.shape == (375, 1242, 2) and valid.sum() == 111326  # PROVENANCE.md
    v, u = np.argwhere(valid)[1000]
    assert flow[v, u, 0] == (int(raw[v, u, 2]) - 32768) / 64.0
    assert flow[v, u, 1] == (int(raw[v, u, 1]) - 32768) / 64.0
    assert not valid[raw[..., 0] == 0].any()


def test_kitti_png_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    flow = np.round(rng.uniform(-300, 300, (20, 30, 2)) * 64) / 64  # on the 1/64 px grid
    valid = rng.random((20, 30)) > 0.3
    write_kitti_flow_png(tmp_path / "f.png", flow, valid)
    back, vback = read_kitti_flow_png(tmp_path / "f.png")
    assert np.array_equal(vback, valid) and np.array_equal(back, flow)


def test_flo_round_trip_and_bad_files(tmp_path):
    flow = np.random.default_rng(1).normal(0, 5, (7, 11, 2)).astype(np.float32)
    write_flo(tmp_path / "f.flo", flow)
    data = (tmp_path / "f.flo").read_bytes()
    assert data[:4] == b"PIEH" and len(data) == 12 + 7 * 11 * 8
    assert np.array_equal(read_flo(tmp_path / "f.flo"), flow.astype(np.float64))
    (tmp_path / "bad.flo").write_bytes(b"XXXX" + data[4:])
    with pytest.raises(InputError, match="bad tag"):
        read_flo(tmp_path / "bad.flo")
    (tmp_path / "short.flo").write_bytes(data[:-8])
    with pytest.raises(InputError, match="truncated"):
        read_flo(tmp_path / "short.flo")
    with pytest.raises(InputError, match="not a KITTI flow PNG"):
        cv2.imwrite(str(tmp_path / "g.png"), np.zeros((4, 4), np.uint8))
        read_kitti_flow_png(tmp_path / "g.png")
