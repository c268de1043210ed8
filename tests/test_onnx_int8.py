"""``engine: onnx-int8``: DepthNet and FlowNet's decoder with int8 convolutions give fp32's depth and flow on
real frames the weights and the calibration never saw, and say clearly when their ranges are missing or
belong to other weights."""

import json

import numpy as np
import pytest

from vo_core.errors import InputError
from vo_core.sources.base import SourceOptions
from vo_core.sources.images import ImageFolderSource
from vo_app.cli import calibrate_int8 as cli
from vo_app.frontends.hybrid import HybridFrontEnd
from vo_app.frontends.learned import LearnedFrontEnd
from vo_app.frontends.network_runner import DEFAULT_WEIGHTS, ROADS_WEIGHTS, NetworkRunner, image_to_tensor
from vo_app.frontends.onnx_engine import cache_dir, depth_graph, file_sha256, onnx_available
from vo_app.frontends.onnx_int8 import (calibrate_graph, fp32_convolutions, quantized_depth_bytes, ranges_file,
                                        ranges_path, read_ranges, _prepared)

pytestmark = [pytest.mark.usefixtures("one_torch_thread"),
              pytest.mark.skipif(not onnx_available(), reason="onnxruntime is not installed")]


@pytest.fixture(scope="module")
def kitti01_frames(shared_data):
    """KITTI 01 (a highway): neither v2's training nor its int8 calibration (KITTI 03) saw it."""
    source = ImageFolderSource(shared_data / "kitti01_f000-050_gray", options=SourceOptions(max_frames=12))
    return list(source)


@pytest.fixture(scope="module", autouse=True)
def graph_cache(tmp_path_factory):
    """One fresh ONNX cache for the module: a copy of a checkpoint has its sha256, so its graphs are reused."""
    mp = pytest.MonkeyPatch()
    mp.setenv("MONOVO_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()


@pytest.fixture(scope="module")
def v2_runners():
    """v2 in fp32 and, from its shipped ranges, int8 (what ``auto`` picks)."""
    return (NetworkRunner.from_checkpoint(ROADS_WEIGHTS, engine="onnx"),
            NetworkRunner.from_checkpoint(ROADS_WEIGHTS, engine="auto"))


def test_shipped_ranges_fit_v2_and_auto_picks_int8(v2_runners):
    data = read_ranges(ranges_path(ROADS_WEIGHTS))
    assert tuple(data["input_size"]) == (416, 128)
    assert data["source"]["input"]["video"].startswith("<data root>/")  # no machine path in a shipped file
    fp32, int8 = v2_runners
    assert (fp32.engine, int8.engine) == ("onnx", "onnx-int8")
    graphs = {p.name for p in cache_dir().glob(f"{file_sha256(ROADS_WEIGHTS)[:16]}-*depth-int8-*.onnx")}
    assert len(graphs) == 1  # made once from the fp32 export and the ranges, and cached


def test_int8_depth_is_fp32_depth_on_unseen_real_frames(kitti01_frames, v2_runners):
    fp32, int8 = v2_runners
    log_err, scales = [], []
    for frame in kitti01_frames[::3]:
        d32, d8 = fp32.depth(frame), int8.depth(frame)
        assert d8.shape == d32.shape == (128, 416)
        ratio = np.log(d8 / d32)
        log_err.append(np.std(ratio))
        scales.append(np.exp(np.median(ratio)))
    assert min(log_err) > 0  # it is another graph, not the fp32 one under another name
    assert max(log_err) < 0.02  # measured 0.9 % per pixel; with the fine decoder in int8 too, 8.7 %
    assert np.ptp(scales) < 0.01  # the per-frame scale, which the front end reads, moves together
    assert abs(np.mean(scales) - 1) < 0.02


def test_learned_trajectory_int8_follows_fp32(kitti01_frames, v2_runners):
    fp32, int8 = v2_runners
    P32 = LearnedFrontEnd(provider=fp32).run(kitti01_frames).poses
    P8 = LearnedFrontEnd(provider=int8).run(kitti01_frames).poses
    path = np.linalg.norm(np.diff(P32[:, :3, 3], axis=0), axis=1).sum()
    assert np.abs(P8[:, :3, 3] - P32[:, :3, 3]).max() < 0.01 * path


def test_fp32_convolutions_are_the_fine_decoder_ones(v2_runners):
    fp32, _ = v2_runners
    model = _prepared(depth_graph(fp32.depth_net, (416, 128), None))
    names = fp32_convolutions(model, 128)
    convs = [n for n in model.graph.node if n.op_type == "Conv"]
    scopes = {n.name: next(p.value for p in n.metadata_props if p.key == "pkg.torch.onnx.name_scopes") for n in convs}
    assert all(".decoder" in scopes[n] for n in names)
    # iconv 2-4, upconv 3-4 and the three finest disparity heads: outputs at H/4, H/2 and H
    assert sorted(s.split("'net.decoder.")[1].split("'")[0] for n, s in scopes.items() if n in names) == sorted(
        ["iconv.2", "iconv.3", "iconv.4", "upconv.3", "upconv.4", "dispconv.0", "dispconv.1", "dispconv.2"])
    assert len(convs) - len(names) == 26  # the whole encoder and the decoder's coarse stages are int8


def test_ranges_that_do_not_cover_the_graph_are_refused(v2_runners, kitti01_frames):
    fp32, _ = v2_runners
    graph = depth_graph(fp32.depth_net, (416, 128), None)
    images = [[image_to_tensor(f.image, (416, 128), fp32.device).numpy()] for f in kitti01_frames[:2]]
    data = ranges_file({"depth": calibrate_graph(graph, images)}, "x" * 64, (416, 128), {"input": "test"})
    assert len(quantized_depth_bytes(graph, data)) < len(graph) / 2  # int8 weights: under half of fp32's bytes
    first = sorted(data["graphs"]["depth"])[0]
    del data["graphs"]["depth"][first]
    with pytest.raises(InputError, match="do not cover"):
        quantized_depth_bytes(graph, data)


@pytest.fixture(scope="module")
def v1_runners():
    """v1 (hybrid's) with FlowNet in torch (fp32) and in int8 (its decoder in ONNX Runtime)."""
    return NetworkRunner.from_checkpoint(engine="onnx"), NetworkRunner.from_checkpoint()


def test_int8_flow_is_fp32_flow_on_unseen_real_pairs(kitti01_frames, v1_runners):
    fp32, int8 = v1_runners
    assert int8.engine == "onnx-int8" and fp32._onnx.flow_decoder is None  # fp32 leaves FlowNet to torch
    for a, b in zip(kitti01_frames[:6:2], kitti01_frames[1:7:2]):
        (f32, b32), (f8, b8) = fp32.flow_pair(a, b), int8.flow_pair(a, b)
        assert f8.shape == f32.shape == (64, 208, 2)
        for flow_8, flow_32 in ((f8, f32), (b8, b32)):
            epe = np.linalg.norm(flow_8 - flow_32, axis=-1).mean()
            assert 0 < epe < 0.3  # px at 208x64 (measured 0.06-0.11); Lucas-Kanade refines the guess
            assert np.linalg.norm(flow_32, axis=-1).mean() > 10 * epe  # against flows of real motion
    assert len(list(cache_dir().glob("*flowdec-int8-*.onnx"))) == 1  # v1's, made on first use


def test_int8_forward_flow_is_the_pairs_forward_half(kitti01_frames, v1_runners):
    """``flow(a, b)`` (hybrid's backward seeds other than the network's) runs the int8 decoder traced at a
    batch of one, from the same ranges: the forward half of ``flow_pair``'s batch of two, to float rounding."""
    _, int8 = v1_runners
    for a, b in zip(kitti01_frames[:4:2], kitti01_frames[1:5:2]):
        forward, pair = int8.flow(a, b), int8.flow_pair(a, b)[0]
        assert forward.shape == pair.shape == (64, 208, 2)
        np.testing.assert_allclose(forward, pair, atol=1e-4 * np.abs(pair).max())
    assert len(list(cache_dir().glob("*flowdec1-int8-*.onnx"))) == 1


def test_hybrid_trajectory_int8_follows_fp32(kitti01_frames, v1_runners):
    fp32, int8 = v1_runners
    t32 = HybridFrontEnd(provider=fp32).run(kitti01_frames).poses[:, :3, 3]
    t8 = HybridFrontEnd(provider=int8).run(kitti01_frames).poses[:, :3, 3]
    # A monocular run's unit is its first baseline's, which other inliers set a little differently (measured
    # 2.5 % here): compare the paths' shapes, each in units of its own length.
    length_32, length_8 = (np.linalg.norm(np.diff(t, axis=0), axis=1).sum() for t in (t32, t8))
    assert abs(length_8 / length_32 - 1) < 0.05
    assert np.abs(t8 / length_8 - t32 / length_32).max() < 0.01


def test_int8_without_fitting_ranges_is_a_clear_error(tmp_path):
    weights = tmp_path / "v1.pt"
    weights.write_bytes(DEFAULT_WEIGHTS.read_bytes())  # without the ranges that ship beside it
    with pytest.raises(InputError, match="no int8 calibration ranges"):
        NetworkRunner.from_checkpoint(weights, engine="onnx-int8")
    assert NetworkRunner.from_checkpoint(weights).engine == "onnx"
    ranges_path(weights).write_text(ranges_path(ROADS_WEIGHTS).read_text())  # v2's, beside v1
    with pytest.raises(InputError, match="do not fit: they were measured for other weights"):
        NetworkRunner.from_checkpoint(weights, engine="onnx-int8")
    assert NetworkRunner.from_checkpoint(weights).engine == "onnx"  # auto passes them over
    ranges_path(weights).write_text("{}")
    with pytest.raises(InputError, match="not a monovo int8 ranges file"):
        NetworkRunner.from_checkpoint(weights, engine="onnx-int8")


def test_calibrate_cli_writes_ranges_that_load(tmp_path, capsys):
    weights = tmp_path / "v1.pt"
    weights.write_bytes(DEFAULT_WEIGHTS.read_bytes())
    assert cli.main(["--weights", str(weights), "--max-frames", "4", "--every", "2"]) == 0  # the synthetic drive
    data = json.loads(ranges_path(weights).read_text())
    assert (data["source"]["depth_frames"], data["source"]["flow_pairs"]) == (2, 2)
    assert tuple(data["input_size"]) == (208, 64) and set(data["graphs"]) == {"depth", "flow_decoder"}
    runner = NetworkRunner.from_checkpoint(weights)
    assert runner.engine == "onnx-int8"
    assert cli.main(["--weights", str(tmp_path / "missing.pt"), "--max-frames", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("calibrate_int8: error: checkpoint not found")
