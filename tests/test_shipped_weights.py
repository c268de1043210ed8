"""The shipped weights: each front end loads its own by default (hybrid v1, vo_app/weights/default.pt;
learned v2, vo_app/weights/v2_416x128.pt), each file fits its metadata and card, and drives its front end
on the real KITTI 00 frames and on the synthetic drive.

The ATE bounds: a twentieth of what a camera that never moves scores on the same frames (computed
here), and an absolute bound about twice what the shipped weights measured (2 % of the path). Note
that Sim(3) alignment forgives much on a near-straight drive: the true path played backwards
aligns to 0.52 m on these KITTI frames, so these bounds catch a broken pipeline (lost tracking,
no scale chain, wrong motions), not a mediocre one — the comparison table says how good it is. Protocol: ATE RMSE after Sim(3) Umeyama alignment (tests/vo_accuracy.py).
"""

import numpy as np
import pytest

from jointgeo.checkpoint import load_checkpoint
from vo_app import registry
from jointgeo.model_card import card_paths
from vo_app.frontends.network_runner import DEFAULT_WEIGHTS, ROADS_WEIGHTS
from vo_core.sources.factory import open_source
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig
from vo_accuracy import ate_sim3_m, path_length_m

pytestmark = [pytest.mark.skipif(not (DEFAULT_WEIGHTS.is_file() and ROADS_WEIGHTS.is_file()),
                                 reason="no shipped weights in this checkout"),
              pytest.mark.usefixtures("one_torch_thread")]
#: the checkpoint each network front end loads without --weights
SHIPPED = {"learned": ROADS_WEIGHTS, "hybrid": DEFAULT_WEIGHTS}

# Measured with the shipped weights: KITTI 00 frames 0-79 learned (v2) 0.75 m (v1 0.58 m: v2 wins on the whole
# 151 frames, 3.4 against 5.8 m), hybrid (v1) 0.19 m (klt 0.24 m on the same frames: hybrid's bound sits near
# klt's, not near learned's); synthetic seed 2024 learned 0.49 m (v1 0.57), hybrid 0.14 m (klt 0.17 m). A still
# camera scores 22.0 m / 17.4 m.
ATE_BOUND = {"kitti00": {"learned": 1.5, "hybrid": 0.3}, "drive": {"learned": 1.2, "hybrid": 0.3}}


def _still_camera_ate(gt: np.ndarray) -> float:
    """ATE of a camera that never moves: Umeyama's scale collapses it onto the centroid."""
    return float(np.sqrt(np.mean(np.sum((gt[:, :3, 3] - gt[:, :3, 3].mean(0)) ** 2, axis=1))))


@pytest.fixture(scope="module")
def kitti00(shared_data):
    src = open_source(images=shared_data / "kitti00_f000-150_gray",
                      calib=shared_data / "kitti00_f000-150_gray" / "calib_P0P1.txt",
                      gt=shared_data / "kitti00_f000-150_gray" / "poses.txt", max_frames=80)
    frames = list(src)
    return frames, np.stack([f.T_world_cam for f in frames])


@pytest.fixture(scope="module")
def drive():
    source = SyntheticSource(SyntheticConfig(seed=2024, num_frames=60))  # a drive never trained on
    frames = list(source)
    return frames, source.ground_truth()


@pytest.mark.parametrize("name", ["learned", "hybrid"])
def test_shipped_weights_fit_their_metadata_and_have_a_model_card(name):
    path = SHIPPED[name]
    ckpt = load_checkpoint(path)
    assert path.stat().st_size <= 40e6
    assert ckpt["architecture"]["dtype"] == "float16" and "optimizer" not in ckpt
    assert "kitti01" not in str(ckpt["data"]).lower()  # KITTI 01 is the held-out real clip
    for src in ckpt["data"]["sources"]:  # the KITTI 03 video's last 100 frames are held back
        if src["source"] == "video":
            assert src["frames_used"] <= src["container_frames"] - 100
    card = card_paths(path.parent, path.name)[0].read_text()
    W, H = ckpt["architecture"]["input_size"]
    assert f"{W}×{H}" in card and "never saw" in card and f"`vo-run --frontend {name}`" in card
    front = registry.build_frontend(name, device="cpu")  # no --weights: its shipped ones
    assert front.provider.input_size == (W, H) and front.provider.metadata["path"] == str(path)


@pytest.mark.parametrize("name", ["learned", "hybrid"])
@pytest.mark.parametrize("data", ["kitti00", "drive"])
def test_shipped_weights_track_real_kitti00_and_a_synthetic_drive(request, data, name):
    frames, gt = request.getfixturevalue(data)
    result = registry.build_frontend(name, device="cpu").run(frames)
    assert result.posed_indices == list(range(len(frames)))
    ate, still = ate_sim3_m(result.poses, gt), _still_camera_ate(gt)
    print(f"{name} on {data} ({len(frames)} frames): ATE {ate:.3f} m over {path_length_m(gt):.1f} m; "
          f"still camera {still:.2f} m; notes {result.notes.get('counts')}")
    assert ate < 0.05 * still
    assert ate < ATE_BOUND[data][name]
    if name == "hybrid":
        assert result.notes["fallback_frames"] == 0 and result.tracking_lost_frames == []
