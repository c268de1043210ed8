"""The supervised warm start (issue 13): its losses are zero on the truth, its ground truth follows
the augmentation, and on the smoke config it lowers its own loss and starts stage 1 with a better
validation depth than a cold start."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from jointgeo.config import LossConfig, TrainConfig, deep_merge, load_train_config
from jointgeo.data import TripletDataset, augment_targets, flip_intrinsics
from jointgeo.config import DataConfig
from jointgeo.geometry import rigid_flow
from jointgeo.supervised import (multiscale_epe, network_scale, pose_l1, scale_translation, silog_loss,
                                 supervised_loss)
from jointgeo.train import Trainer
from jointgeo_truth import render_truth, truth_predictions

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def truth():
    return render_truth(width=128, height=64)


def _batch(t):
    valid = ~t.sky
    return {"gt_depth": torch.where(valid, t.depth[1], torch.zeros_like(t.depth[1])),
            "gt_flow_bwd": t.flow_bwd, "gt_flow_fwd": t.flow_fwd,
            "gt_noc_bwd": (~t.occlusion_bwd).float(), "gt_noc_fwd": (~t.occlusion_fwd).float(),
            "gt_pose_bwd": t.pose_bwd, "gt_pose_fwd": t.pose_fwd}


def _finest(pred):
    """The truth at full resolution only (a coarser level resized back up is not exact at edges)."""
    return dataclasses.replace(pred, depth_cur=pred.depth_cur[:1], flow_bwd=pred.flow_bwd[:1],
                               flow_fwd=pred.flow_fwd[:1])


def test_supervised_terms_are_zero_on_the_truth_at_any_scale_and_positive_off_it(truth):
    batch = _batch(truth)
    cfg = LossConfig()
    assert float(supervised_loss(truth_predictions(truth), batch, cfg).total) < 0.2  # the pyramid's resizing
    out = supervised_loss(_finest(truth_predictions(truth)), batch, cfg)
    assert all(float(v) < 1e-4 for v in out.terms.values()), out.terms
    # The networks' own scale: depth x 0.02 and the translations x 0.02 are the truth there too.
    scaled = _finest(truth_predictions(truth, depth_scale=0.02, pose_bwd=scale_translation(truth.pose_bwd, torch.tensor([0.02])),
                               pose_fwd=scale_translation(truth.pose_fwd, torch.tensor([0.02]))))
    out = supervised_loss(scaled, batch, cfg)
    assert all(float(v) < 1e-4 for v in out.terms.values()), out.terms
    assert out.stats["gt_scale"] == pytest.approx(0.02, rel=1e-4)
    # ... but not in metres, where the depth's log error and the translation's L1 see the factor.
    metric = supervised_loss(scaled, batch, LossConfig(gt_scale="metric"))
    assert float(metric.terms["gt_depth"]) > 1.0 and float(metric.terms["gt_pose"]) > 0.1
    wrong = truth_predictions(truth, flow_fwd=torch.zeros_like(truth.flow_fwd), pose_fwd=torch.eye(4)[None])
    out = supervised_loss(wrong, batch, cfg)
    assert float(out.terms["gt_flow"]) > 0.5 and float(out.terms["gt_pose"]) > 0.01


def test_silog_is_eigens_and_the_other_terms_read_in_their_units():
    gt = torch.rand(2, 1, 8, 8) * 20 + 1
    mask = torch.ones_like(gt)
    assert float(silog_loss(gt * 3, gt, mask, lam=1.0)) == pytest.approx(0.0, abs=1e-6)  # fully scale-invariant
    d = float(np.log(3.0))
    assert float(silog_loss(gt * 3, gt, mask, lam=0.5)) == pytest.approx(d * d - 0.5 * d * d, rel=1e-5)
    assert float(network_scale(gt * 3, gt, mask)[0]) == pytest.approx(3.0, rel=1e-5)
    flow = torch.zeros(1, 2, 8, 8)
    gt_flow = torch.zeros(1, 2, 8, 8)
    gt_flow[:, 0] = 3.0
    gt_flow[:, 1] = 4.0
    assert float(multiscale_epe([flow, flow[..., ::2, ::2]], gt_flow, torch.ones(1, 1, 8, 8))) == pytest.approx(5.0)
    T = torch.eye(4)[None].clone()
    T[0, :3, 3] = torch.tensor([0.0, 0.0, 0.3])
    assert float(pose_l1(T, torch.eye(4)[None], rotation_weight=10.0)) == pytest.approx(0.1)


def test_flip_and_reversal_carry_the_ground_truth_with_the_images(truth):
    """Flipped depth, flipped K and the mirrored pose give the flipped (u-negated) rigid flow."""
    K = truth.K[0]
    W = truth.depth[1].shape[-1]
    targets = {"depth": truth.depth[1][0], "flow_bwd": truth.flow_bwd[0], "flow_fwd": truth.flow_fwd[0],
               "noc_bwd": (~truth.occlusion_bwd[0]).float(), "noc_fwd": (~truth.occlusion_fwd[0]).float(),
               "pose_bwd": truth.pose_bwd[0], "pose_fwd": truth.pose_fwd[0]}
    f = augment_targets(targets, reversed_=False, flipped=True)
    rig = rigid_flow(targets["depth"][None], K[None], targets["pose_fwd"][None])[0]
    rig_flipped = rigid_flow(f["depth"][None], flip_intrinsics(K, W)[None], f["pose_fwd"][None])[0]
    expected = rig.flip(-1).clone()
    expected[0] = -expected[0]
    assert torch.allclose(rig_flipped, expected, atol=1e-3)
    assert torch.equal(f["flow_fwd"][1], targets["flow_fwd"][1].flip(-1))
    r = augment_targets(targets, reversed_=True, flipped=False)
    assert torch.equal(r["pose_bwd"], targets["pose_fwd"]) and torch.equal(r["flow_fwd"], targets["flow_bwd"])


def test_warm_start_batches_carry_ground_truth_and_refuse_a_source_without_it(shared_data):
    data = DataConfig(width=128, height=64, static_flow_px=0.0,
                      warm_start_sources=({"synthetic": {"seed": 0, "num_frames": 5}},))
    ds = TripletDataset.from_config(data, supervised=True)
    b = ds.batch([0, 1], data.augment, torch.Generator().manual_seed(0), targets=True)
    assert b["gt_depth"].shape == (2, 1, 64, 128) and b["gt_flow_fwd"].shape == (2, 2, 64, 128)
    assert b["gt_pose_fwd"].shape == (2, 4, 4) and float(b["gt_pose_fwd"][:, 2, 3].mean()) > 0.1  # driving forward
    real = DataConfig(width=128, height=64, static_flow_px=0.0, warm_start_sources=(
        {"images": str(shared_data / "kitti00_f000-150_gray"), "calib": str(shared_data / "kitti00_f000-150_gray" / "calib_P0P1.txt"),
         "max_frames": 4},))
    from vo_core.errors import InputError
    with pytest.raises(InputError, match="ground truth"):
        TripletDataset.from_config(real, supervised=True).targets(0)


def _smoke_with_warm_start(iterations: int) -> TrainConfig:
    cfg = deep_merge(load_train_config("smoke").to_dict(), {
        "data": {"warm_start_sources": [{"synthetic": {"seed": 0, "num_frames": 12}}]},
        "optim": {"depth_frozen_iterations": 0}, "log": {"previews": False, "keep_stage_checkpoints": False}})
    cfg["stages"] = [{"name": "warm_start", "iterations": iterations, "supervised": True, "optim": {"lr": 5.0e-4}},
                     {"name": "independent", "iterations": 1, "loss": {"dynamic_mask": False}}]
    return TrainConfig.from_dict(cfg)


def test_warm_start_preset_puts_a_supervised_stage_before_the_papers_three():
    cfg = load_train_config("warm_start")
    assert [(s.name, s.supervised) for s in cfg.stages] == [("warm_start", True), ("independent", False),
                                                            ("joint", False), ("epipolar", False)]
    assert cfg.optim.depth_frozen_iterations == 0


@pytest.mark.slow
def test_warm_start_lowers_its_loss_and_starts_stage_one_with_better_depth(tmp_path):
    """Measured (smoke drive, 24 iterations, ~35 s on a shared 2-core CPU): the total falls ~0.7 -> ~0.3
    and the validation AbsRel before stage 1 from 0.51 (cold: the constant initial depth) to ~0.25."""
    out = tmp_path / "ws"
    Trainer(_smoke_with_warm_start(24), out, progress=False).run()
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines() if x.strip()]
    train = [r for r in lines if r["kind"] == "train" and r["stage"] == "warm_start"]
    totals = [r["total"] for r in train]
    assert np.mean(totals[-6:]) < 0.7 * np.mean(totals[:3])
    assert all(r["gt_depth"] is not None and r["photometric_depth"] is None for r in train)
    val = {r["label"]: r for r in lines if r["kind"] == "validation"}
    cold, warm = val["untrained"], val["warm_start"]  # stage 1 begins at these weights, cold or warm
    print("AbsRel cold", cold["depth_abs_rel"], "warm", warm["depth_abs_rel"])
    assert warm["depth_abs_rel"] < 0.8 * cold["depth_abs_rel"]
    assert warm["pose_t_cos"] > cold["pose_t_cos"]
