"""vo-train: config, data, checkpoints, validation protocol, a tiny three-stage run, and resuming."""

import gzip
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from jointgeo.checkpoint import export_half, load_checkpoint, load_networks, save_checkpoint
from vo_app.cli.train import main as vo_train
from jointgeo.config import (TRAIN_CONFIG_DIR, LossWeights, TrainConfig, deep_merge, load_train_config)
from jointgeo.data import (FrameStore, TripletDataset, augment_triplet, flip_intrinsics,
                           is_static_triplet, open_training_source)
from jointgeo.config import AugmentConfig
from jointgeo.factory import build_networks
from jointgeo.geometry import rigid_flow
from jointgeo.train import Trainer, learning_rate
from jointgeo.validation import ValidationSet, validate
from jointgeo_truth import render_truth
from vo_core.errors import InputError

PAPER_LAMBDAS = ([1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0],
                 [1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.0],
                 [1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.1])


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


# --- config -------------------------------------------------------------------------------------

def test_base_yaml_mirrors_the_dataclass_defaults():
    loaded = load_train_config(TRAIN_CONFIG_DIR / "base.yaml").to_dict()
    defaults = TrainConfig().to_dict()
    loaded.pop("root")
    defaults.pop("root")
    assert loaded == defaults


@pytest.mark.parametrize("name", ["base", "paper", "smoke", "cpu_hour"])
def test_presets_resolve_the_papers_three_stages(name):
    cfg = load_train_config(name)
    assert [s.name for s in cfg.stages] == ["independent", "joint", "epipolar"]
    for i, lam in enumerate(PAPER_LAMBDAS):
        stage = cfg.stage(i)
        if name == "cpu_hour" and i > 0:  # λ_c^df = 0.1 (measured: 1 collapses a short run; cpu_hour.yaml)
            lam = lam[:4] + [0.1] + lam[5:]
        assert stage.loss.weights.as_vector() == lam
        assert stage.loss.dynamic_mask == (i > 0)  # stage 1 trains the frameworks independently
        assert stage.optim.betas == (0.9, 0.999)
    assert cfg.loss.occlusion_delta == 0.48 and cfg.loss.dynamic_alpha1 == 0.01 and cfg.loss.dynamic_alpha2 == 0.5
    assert cfg.loss.beta1 == 0.15 and cfg.loss.beta2 == 0.85 and cfg.loss.num_scales == 4


def test_paper_preset_is_the_papers_setting():
    cfg = load_train_config("paper")
    assert (cfg.data.width, cfg.data.height, cfg.optim.batch_size) == (832, 256, 8)
    assert cfg.optim.lr == 1e-4 and list(cfg.optim.lr_milestones) == [200000] and cfg.optim.lr_gamma == 0.1
    assert cfg.model_config()["flow"]["lite"] is False and cfg.model_config()["pose"]["attention"] is True


def test_learning_rate_drops_tenfold_after_200k():
    assert learning_rate(1e-4, 199999, [200000], 0.1) == 1e-4
    assert learning_rate(1e-4, 200000, [200000], 0.1) == pytest.approx(1e-5)


def test_ablation_switches_are_one_override_each(tmp_path):
    f = tmp_path / "ablation.yaml"
    f.write_text(f"base: {TRAIN_CONFIG_DIR / 'base.yaml'}\n"
                 "model: {pose: {attention: false}}\n"
                 "loss: {epipolar: false, flow_direction_consistency: false, dynamic_mask: false}\n")
    cfg = load_train_config(f)
    assert cfg.model_config()["pose"]["attention"] is False
    for i in range(3):
        loss = cfg.stage(i).loss
        assert not (loss.epipolar or loss.flow_direction_consistency or loss.dynamic_mask)


@pytest.mark.parametrize("text, needle", [
    ("loss: {wieghts: [1, 1, 0.1, 0.01, 0, 10, 0.5, 0]}", "wieghts"),
    ("loss: {weights: [1, 1, 0.1]}", "8"),
    ("loss: {dynamic_mask: 1}", "dynamic_mask"),
    ("optim: {lr: fast}", "optim.lr"),
    ("stages: [{name: a, iterations: 3, loss: {bogus: 1}}]", "bogus"),
    ("stages: [{name: a, iterations: 3}, {name: a, iterations: 3}]", "repeat"),
    ("loss: {rotation_aug_max_deg: [1, 3]}", "rotation_aug_max_deg"),
    ("loss: {rotation_equivariance_weight: -1}", "rotation_equivariance_weight"),
])
def test_bad_configs_fail_with_one_line_naming_the_key(tmp_path, text, needle):
    f = tmp_path / "bad.yaml"
    f.write_text(f"base: {TRAIN_CONFIG_DIR / 'base.yaml'}\n{text}\n")
    with pytest.raises(InputError) as err:
        load_train_config(f)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_weights_accept_the_vector_or_the_names():
    w = LossWeights.from_value([1, 2, 3, 4, 5, 6, 7, 8])
    assert w.epipolar == 8 and w.photometric_depth == 1
    assert LossWeights.from_value({"epipolar": 0.1}).as_vector() == PAPER_LAMBDAS[0][:7] + [0.1]
    assert deep_merge({"a": {"b": 1, "c": 2}}, {"a": {"c": 3}}) == {"a": {"b": 1, "c": 3}}


# --- data ---------------------------------------------------------------------------------------

def test_flip_with_adjusted_K_keeps_the_geometry_exact():
    """Mirroring image, depth and K, with the pose conjugated by the mirror, gives the mirrored GT
    flow (u negated) as rigid flow: the flipped K is the right K of the flipped image."""
    t = render_truth(index=15, width=208, height=64)
    M = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0]))
    K_f = flip_intrinsics(t.K, 208)
    flow_f = rigid_flow(t.depth[1].flip(-1), K_f, M @ t.pose_fwd @ M)
    gt_f = t.flow_fwd.flip(-1) * torch.tensor([-1.0, 1.0]).view(1, 2, 1, 1)
    static = (~t.dynamic & ~t.sky).flip(-1).expand(1, 2, -1, -1)
    assert float((flow_f - gt_f).abs()[static].max()) < 0.05
    assert torch.equal(flip_intrinsics(K_f, 208), t.K)


def test_augmentation_flips_everything_and_jitters_only_the_network_inputs():
    g = torch.Generator().manual_seed(0)
    images = torch.rand(3, 3, 16, 32, generator=g)
    K = torch.tensor([[20.0, 0, 10.0], [0, 20.0, 8.0], [0, 0, 1]])
    always = AugmentConfig(flip_prob=1.0, jitter_prob=1.0, reverse_prob=0.0)
    out, net, K2 = augment_triplet(images, K, always, g)
    assert torch.equal(out, images.flip(-1)) and K2[0, 2] == 31 - 10.0
    assert not torch.allclose(net, out)
    # Time reversal: the frames in the order t+1, t, t-1, for both image sets; K untouched.
    reverse = AugmentConfig(flip_prob=0.0, jitter_prob=1.0, reverse_prob=1.0)
    out, net, K4 = augment_triplet(images, K, reverse, g)
    assert torch.equal(out, images[[2, 1, 0]]) and torch.equal(K4, K)
    assert not torch.allclose(net, out) and torch.allclose(net.mean((1, 2, 3)).argsort(), out.mean((1, 2, 3)).argsort())
    never = AugmentConfig(flip_prob=0.0, jitter_prob=0.0, reverse_prob=0.0)
    out, net, K3 = augment_triplet(images, K, never, g)
    assert torch.equal(out, images) and torch.equal(net, images) and torch.equal(K3, K)
    # One jitter for the three frames: a constant image stays equal across the frames.
    flat = torch.full((3, 3, 4, 4), 0.4)
    _, net, _ = augment_triplet(flat, K, AugmentConfig(flip_prob=0.0, jitter_prob=1.0, reverse_prob=0.0), g)
    assert torch.allclose(net[0], net[1]) and torch.allclose(net[1], net[2])


def test_static_frame_filter_drops_a_standing_camera():
    moving = TripletDataset([(FrameStore(src), c) for src, c in
                             open_training_source({"synthetic": {"seed": 3, "num_frames": 6}}, (128, 64))], 0.5)
    assert moving.num_static == 0 and len(moving) == 4
    with pytest.raises(InputError, match="no usable triplet"):
        TripletDataset([(FrameStore(src), c) for src, c in open_training_source(
            {"synthetic": {"seed": 3, "num_frames": 6, "speed": 0.002, "num_moving_objects": 0}}, (128, 64))], 0.5)
    src, _ = open_training_source({"synthetic": {"seed": 3, "num_frames": 6}}, (128, 64))[0]
    store = FrameStore(src)
    static, median = is_static_triplet(store.image(1), store.image(3), 0.5)
    assert not static and median > 0.5


def test_dataset_over_real_kitti_frames(shared_data):
    clip = shared_data / "kitti00_f000-150_gray"
    pairs = open_training_source({"images": str(clip), "calib": str(clip / "calib_P0P1.txt"), "max_frames": 6},
                                 (208, 64))
    ds = TripletDataset([(FrameStore(s), c) for s, c in pairs], static_flow_px=0.5)
    assert len(ds) == 4
    batch = ds.batch([0, 3])
    assert batch["images"].shape == (2, 3, 3, 64, 208)
    # K rescaled from 1241x376: fx 718.856 → 718.856·208/1241.
    assert float(batch["K"][0, 0, 0]) == pytest.approx(718.856 * 208 / 1241, rel=1e-4)
    # Gray frames become three equal channels.
    assert torch.equal(batch["images"][0, 0, 0], batch["images"][0, 0, 2])


def test_kitti_raw_split_gives_the_listed_centres_read_lazily(shared_data, tmp_path):
    """A stand-in KITTI raw drive (KITTI 00 frames as image_02) and a split file in monodepth2's
    format: the listed frames become triplet centres, read from disk per sample."""
    clip = shared_data / "kitti00_f000-150_gray"
    folder = "2011_10_03/2011_10_03_drive_0027_sync"
    data = tmp_path / "raw" / folder / "image_02" / "data"
    data.mkdir(parents=True)
    for k in range(8):
        os.symlink(clip / "image_0" / f"{k:06d}.png", data / f"{k:010d}.png")
    (tmp_path / "raw" / "2011_10_03" / "calib_cam_to_cam.txt").write_text(
        "S_rect_02: 1.241000e+03 3.760000e+02\n"
        "P_rect_02: 7.188560e+02 0.000000e+00 6.071928e+02 0.000000e+00 0.000000e+00 7.188560e+02 "
        "1.852157e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00\n")
    split = tmp_path / "train_files.txt"
    split.write_text(f"{folder} 2 l\n{folder} 5 l\n{folder} 7 l\n")  # 7 has no successor: unusable
    pairs = open_training_source({"kitti_raw_split": str(split), "data_root": str(tmp_path / "raw")}, (208, 64))
    ds = TripletDataset([(FrameStore(s, cache=False), c) for s, c in pairs])
    assert [ds.stores[n].indices[k] for n, k in ds.items] == [2, 5]
    images, K = ds.triplet(1)
    assert images.shape == (3, 3, 64, 208) and float(K[0, 0]) == pytest.approx(718.856 * 208 / 1241, rel=1e-4)
    with pytest.raises(InputError, match="data_root"):
        open_training_source({"kitti_raw_split": str(split)}, (208, 64))


# --- validation protocol ------------------------------------------------------------------------

class _Oracle(torch.nn.Module):
    """Networks that answer with the validation set's ground truth (keyed by the centre image)."""

    def __init__(self, val_set, kind):
        super().__init__()
        self.kind = kind
        self.lookup = {float(t.images[1].sum()): t for t in val_set.triplets}
        self.lookup_prev = {float(t.images[0].sum()): t for t in val_set.triplets}

    def forward(self, *args):
        if self.kind == "pose":
            t = self.lookup[float(args[1].sum())]
            w = torch.from_numpy(t.gt_window).float()
            inv = torch.linalg.inv
            return (inv(w[1]) @ w[0])[None], (inv(w[1]) @ w[2])[None]
        t = self.lookup[float(args[0].sum())]
        if self.kind == "depth":
            return [torch.from_numpy(t.gt_depth)[None, None].float()]
        return [torch.from_numpy(t.gt_flow).permute(2, 0, 1)[None].float()]


def test_validation_scores_perfect_predictions_as_zero_and_untrained_ones_as_poor():
    from jointgeo.config import ValidationConfig
    val = ValidationSet(ValidationConfig(sources=({"synthetic": {"seed": 1000, "num_frames": 6}},),
                                         max_triplets=3), (128, 64))
    assert len(val) == 3
    perfect = validate(_Oracle(val, "depth"), _Oracle(val, "pose"), _Oracle(val, "flow"), val, "cpu")
    assert perfect["depth_abs_rel"] < 1e-6 and perfect["flow_epe_all"] < 1e-5 and perfect["ate3_mean"] < 1e-6
    assert perfect["pose_t_cos"] == pytest.approx(1.0, abs=1e-9)
    assert perfect["num_depth"] == perfect["num_flow"] == perfect["num_pose"] == 3
    torch.manual_seed(0)
    nets = build_networks("lite")
    poor = validate(nets["depth"], nets["pose"], nets["flow"], val, "cpu")
    assert poor["depth_abs_rel"] > 0.1 and poor["flow_epe_all"] > 0.5 and poor["ate3_mean"] > 0.05
    assert poor["pose_t_cos"] < 0.9


def test_translation_direction_score_sees_a_constant_motion_that_the_snippet_ate_forgives():
    """A PoseNet that answers one constant motion for both neighbours (what training without time
    reversal learnt): the snippet ATE, whose per-window scale may be negative, scores it 0.67 m,
    better than the untrained networks; the direction score puts it at chance."""
    from jointgeo.config import ValidationConfig
    val = ValidationSet(ValidationConfig(sources=({"synthetic": {"seed": 1000, "num_frames": 6}},),
                                         max_triplets=3), (128, 64))
    oracle = _Oracle(val, "pose")

    class Constant(torch.nn.Module):
        def forward(self, prev, cur, nxt):
            T_bwd, _ = oracle(prev, cur, nxt)
            return T_bwd, T_bwd  # T_t_{t+1} := T_t_{t-1}

    scores = validate(_Oracle(val, "depth"), Constant(), _Oracle(val, "flow"), val, "cpu")
    print("constant motion:", scores["ate3_mean"], scores["pose_t_cos"])
    assert scores["pose_t_cos"] == pytest.approx(0.0, abs=0.05)  # one neighbour right, one reversed


# --- checkpoints --------------------------------------------------------------------------------

def test_checkpoint_roundtrip_atomic_and_half_export_under_40mb(tmp_path):
    torch.manual_seed(0)
    model_cfg = {"depth": {}, "pose": {"attention": True, "attention_dim": 64}, "flow": {"lite": True}}
    nets = build_networks(model_cfg)
    path = tmp_path / "c.pt"
    save_checkpoint(path, {"models": {k: v.state_dict() for k, v in nets.items()},
                           "iteration": 7, "stage": {"index": 1, "name": "joint", "iteration": 2},
                           "architecture": {"model": model_cfg, "input_size": [128, 64]}, "config": {}})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pt"]  # no temporary file left behind
    depth, pose, flow, meta = load_networks(path)
    assert meta["iteration"] == 7 and meta["architecture"]["input_size"] == [128, 64]
    assert not depth.training
    x = torch.rand(1, 3, 64, 128, generator=torch.Generator().manual_seed(1))
    nets["depth"].eval()
    assert torch.equal(depth(x)[0], nets["depth"](x)[0])

    size = export_half(path, tmp_path / "half.pt")
    print(f"half-precision export of the lite networks: {size / 1e6:.1f} MB")
    assert size <= 40e6 and size == (tmp_path / "half.pt").stat().st_size
    d16, p16, f16, meta16 = load_networks(tmp_path / "half.pt")
    assert meta16["architecture"]["dtype"] == "float16"
    with torch.no_grad():
        rel = (d16(x)[0] - depth(x)[0]).abs().max() / depth(x)[0].abs().max()
    assert float(rel) < 5e-3
    assert next(f16.parameters()).dtype == torch.float32


def test_loading_a_foreign_file_is_an_input_error(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(gzip.compress(b"not a checkpoint"))
    with pytest.raises(InputError):
        load_checkpoint(bad)
    with pytest.raises(InputError, match="not found"):
        load_checkpoint(tmp_path / "missing.pt")


# --- a tiny three-stage run ---------------------------------------------------------------------

TINY = {
    "seed": 0, "threads": 1,
    "model": {"preset": "lite"},
    "data": {"width": 96, "height": 48, "sources": [{"synthetic": {"seed": 0, "num_frames": 8}}],
             "static_flow_px": 0.0},
    "validation": {"sources": [{"synthetic": {"seed": 1000, "num_frames": 3}}], "max_triplets": 1},
    "optim": {"lr": 2.0e-4, "batch_size": 2, "depth_frozen_iterations": 2,
              "weight_ramp_iterations": 2},
    "log": {"every": 1, "checkpoint_every": 3, "keep_stage_checkpoints": False, "tensorboard": False},
    "stages": [
        {"name": "independent", "iterations": 6, "loss": {"dynamic_mask": False, "weights": PAPER_LAMBDAS[0]}},
        {"name": "joint", "iterations": 2, "loss": {"weights": PAPER_LAMBDAS[1]}},
        {"name": "epipolar", "iterations": 2, "loss": {"weights": PAPER_LAMBDAS[2]}},
    ],
}


def tiny_config() -> TrainConfig:
    base = yaml.safe_load((TRAIN_CONFIG_DIR / "base.yaml").read_text())
    return TrainConfig.from_dict(deep_merge(base, TINY))


def read_metrics(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "metrics.jsonl").read_text().splitlines() if line.strip()]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny_run")
    summary = Trainer(tiny_config(), out, device="cpu", progress=False).run()
    return out, summary


def test_tiny_run_runs_all_stages_and_logs_every_term(tiny_run):
    out, summary = tiny_run
    assert summary["iterations"] == 10
    lines = read_metrics(out)
    train = [r for r in lines if r["kind"] == "train"]
    assert [r["iteration"] for r in train] == list(range(1, 11))
    assert [r["stage"] for r in train] == ["independent"] * 6 + ["joint"] * 2 + ["epipolar"] * 2
    for r in train:
        assert {"total", "lr", "time", "stage", "iteration"} <= set(r)
        assert r["lr"] == 2.0e-4
        assert (r["depth_flow_consistency"] is None) == (r["stage"] == "independent")
        assert (r["epipolar"] is None) == (r["stage"] != "epipolar")
        assert all(np.isfinite(r[k]) for k in ("total", "photometric_depth", "photometric_flow",
                                               "depth_consistency", "flow_consistency", "smooth_depth", "smooth_flow"))
    val = [r for r in lines if r["kind"] == "validation"]
    assert [r["label"] for r in val] == ["untrained", "independent", "joint", "epipolar"]
    assert all(r["depth_abs_rel"] is not None and r["flow_epe_all"] is not None for r in val)
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert ckpt["iteration"] == 10 and ckpt["stage"]["index"] == 3
    assert "optimizer" not in ckpt  # nothing left to resume: the finished run's checkpoint is weights only
    assert ckpt["data"]["triplets"] == 6 and ckpt["architecture"]["input_size"] == [96, 48]
    assert ckpt["config"]["stages"][2]["name"] == "epipolar"
    assert (out / "config.yaml").is_file()
    assert not list(out.glob("stage*.pt"))  # keep_stage_checkpoints is off here
    previews = sorted(p.name for p in (out / "previews").glob("*.png"))  # one per validation
    assert previews == ["000000_untrained.png", "000006_independent.png", "000008_joint.png", "000010_epipolar.png"]


def test_tiny_run_total_loss_falls_in_stage_one(tiny_run):
    out, _ = tiny_run
    totals = [r["total"] for r in read_metrics(out) if r["kind"] == "train" and r["stage"] == "independent"]
    print("stage-1 total loss:", [round(v, 3) for v in totals])
    assert np.mean(totals[-2:]) < 0.8 * np.mean(totals[:2])


def test_rotation_equivariance_runs_in_training_and_is_logged(tmp_path):
    stages = [{"name": "independent", "iterations": 2,
               "loss": {"dynamic_mask": False, "weights": PAPER_LAMBDAS[0], "rotation_equivariance_weight": 1.0}}]
    base = yaml.safe_load((TRAIN_CONFIG_DIR / "base.yaml").read_text())
    config = TrainConfig.from_dict(deep_merge(base, {**TINY, "stages": stages}))
    Trainer(config, tmp_path / "rot", progress=False).run()
    logged = [r["rotation_equivariance"] for r in read_metrics(tmp_path / "rot") if r.get("kind") == "train"
              and r.get("rotation_equivariance") is not None]
    # PoseNet at its start reports ~no turn: the term is about the turns' mean L1 (<= 1/3/1 deg), not a zero
    assert len(logged) == 2 and all(0.005 < v < 0.2 for v in logged)


def test_depth_net_is_held_for_the_frozen_iterations_then_trains(tmp_path):
    trainer = Trainer(tiny_config(), tmp_path / "frozen", progress=False)
    stage = trainer.config.stage(0)
    assert stage.optim.depth_frozen_iterations == 2

    def snapshot(net):
        return [p.detach().clone() for p in net.parameters()]

    depth0, pose0 = snapshot(trainer.model.depth), snapshot(trainer.model.pose)
    for it in range(2):
        trainer.iteration = it
        trainer._step(stage)
    assert all(torch.equal(a, b) for a, b in zip(depth0, snapshot(trainer.model.depth)))
    assert not all(torch.equal(a, b) for a, b in zip(pose0, snapshot(trainer.model.pose)))
    trainer.iteration = 2
    trainer._step(stage)
    assert not all(torch.equal(a, b) for a, b in zip(depth0, snapshot(trainer.model.depth)))


def test_killed_run_resumes_at_its_checkpoint_and_ends_identically(tiny_run, tmp_path, monkeypatch):
    reference, _ = tiny_run
    out = tmp_path / "killed"
    original_step = Trainer._step

    def dying_step(self, stage):
        if self.iteration == 4:  # one iteration past the checkpoint at 3, mid-stage
            raise KeyboardInterrupt("killed")
        return original_step(self, stage)

    monkeypatch.setattr(Trainer, "_step", dying_step)
    with pytest.raises(KeyboardInterrupt):
        Trainer(tiny_config(), out, progress=False).run()
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert (ckpt["iteration"], ckpt["stage"]["name"], ckpt["stage"]["iteration"]) == (3, "independent", 3)
    monkeypatch.setattr(Trainer, "_step", original_step)
    with pytest.raises(InputError, match="--resume"):
        Trainer(tiny_config(), out, progress=False)  # an existing run is never overwritten
    summary = Trainer(tiny_config(), out, resume=True, progress=False).run()
    assert summary["iterations"] == 10
    resumed = [r for r in read_metrics(out) if r["kind"] == "train"]
    assert [r["iteration"] for r in resumed] == list(range(1, 11))  # each iteration once
    ref = [r for r in read_metrics(reference) if r["kind"] == "train"]
    # Batches, augmentation and RANSAC are seeded by the iteration: the same run, step for step.
    for a, b in zip(ref, resumed):
        assert a["total"] == pytest.approx(b["total"], rel=1e-4, abs=1e-6)


def test_resume_refuses_another_config(tiny_run, tmp_path):
    out, _ = tiny_run
    other = TrainConfig.from_dict(deep_merge(tiny_config().to_dict(), {"optim": {"lr": 1e-3}}))
    with pytest.raises(InputError, match="differs"):
        Trainer(other, out, resume=True, progress=False)


def test_cli_errors_exit_2_with_one_line(tmp_path, capsys):
    assert vo_train(["--config", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("vo-train: error: training config not found") and "\n" not in err
    assert vo_train(["--config", "smoke", "--out", str(tmp_path / "o"), "--resume"]) == 2
    assert "no checkpoint.pt" in capsys.readouterr().err


# --- the real presets (slow) --------------------------------------------------------------------

def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "vo_app.cli.train", *args]


@pytest.mark.slow
def test_smoke_preset_finishes_in_two_minutes_with_falling_loss(tmp_path, repo_root):
    start = time.time()
    proc = subprocess.run(_cli("--config", "configs/train/smoke.yaml", "--out", str(tmp_path / "smoke"),
                               "--no-progress"), cwd=repo_root, capture_output=True, text=True, timeout=600)
    wall = time.time() - start
    print(f"smoke run: {wall:.1f} s; {proc.stdout.strip()}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = read_metrics(tmp_path / "smoke")
    train = [r for r in lines if r["kind"] == "train"]
    assert {r["stage"] for r in train} == {"independent", "joint", "epipolar"}
    stage1 = [r["total"] for r in train if r["stage"] == "independent"]
    assert np.mean(stage1[-3:]) < 0.7 * np.mean(stage1[:3])
    assert wall < 120.0
    snapshots = sorted(p.name for p in (tmp_path / "smoke").glob("stage*.pt"))
    assert snapshots == ["stage1_independent.pt", "stage2_joint.pt", "stage3_epipolar.pt"]
    stage1 = load_checkpoint(tmp_path / "smoke" / "stage1_independent.pt")
    assert "optimizer" not in stage1 and stage1["architecture"]["dtype"] == "float16"  # weights only
    sizes = {p.name: p.stat().st_size for p in (tmp_path / "smoke").glob("*.pt")}
    print("smoke run checkpoint sizes (MB):", {k: round(v / 1e6, 1) for k, v in sizes.items()})
    assert sum(sizes.values()) < 250e6  # 508 MB with float32 stage files and the final Adam state
    depth, _, _, meta = load_networks(tmp_path / "smoke" / "stage1_independent.pt")
    assert meta["stage"]["name"] == "independent" and meta["iteration"] == 12


@pytest.mark.slow
def test_sigkilled_run_resumes_with_the_same_iteration_count(tmp_path, repo_root):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({"base": str(TRAIN_CONFIG_DIR / "base.yaml"), **TINY}))
    out = tmp_path / "run"
    proc = subprocess.Popen(_cli("--config", str(cfg), "--out", str(out), "--no-progress"), cwd=repo_root,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None:
            if (out / "checkpoint.pt").exists():
                break
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert 0 < ckpt["iteration"] < 10
    done = subprocess.run(_cli("--config", str(cfg), "--out", str(out), "--resume", "--no-progress"),
                          cwd=repo_root, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["iterations"] == 10
    train = [r["iteration"] for r in read_metrics(out) if r["kind"] == "train"]
    assert train == list(range(1, 11))


@pytest.mark.slow
def test_torchrun_two_processes_train_one_model(tmp_path, repo_root):
    """DistributedDataParallel on CPU (gloo): two ranks, one log, one checkpoint."""
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({"base": str(TRAIN_CONFIG_DIR / "base.yaml"), **TINY}))
    torchrun = Path(sys.executable).with_name("torchrun")
    proc = subprocess.run([str(torchrun), "--nproc_per_node", "2", "--master_port", "29517", "-m", "vo_app.cli.train",
                           "--config", str(cfg), "--out", str(tmp_path / "ddp"), "--device", "cpu", "--no-progress"],
                          cwd=repo_root, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    reports = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    assert len(reports) == 1 and json.loads(reports[0])["iterations"] == 10
    train = [r["iteration"] for r in read_metrics(tmp_path / "ddp") if r["kind"] == "train"]
    assert train == list(range(1, 11))
    assert load_checkpoint(tmp_path / "ddp" / "checkpoint.pt")["iteration"] == 10


# --- shipping a checkpoint: half-precision weights and the model card ---------------------------

def test_model_card_ships_half_weights_with_measured_unseen_metrics(tiny_run, tmp_path, shared_data):
    from jointgeo.model_card import main as model_card

    out, _ = tiny_run
    assert model_card(["--checkpoint", str(out / "checkpoint.pt"), "--out", str(tmp_path / "w"),
                       "--data-root", str(shared_data)]) == 0
    weights, card = tmp_path / "w" / "default.pt", (tmp_path / "w" / "MODEL_CARD.md").read_text()
    assert load_checkpoint(weights)["architecture"]["dtype"] == "float16"
    unseen = json.loads((tmp_path / "w" / "unseen_metrics.json").read_text())
    syn, kitti = unseen["synthetic seed 2024 (60 frames)"], unseen["KITTI 01 frames 0-50"]
    # the synthetic set has GT depth, flow and poses; KITTI 01 poses only
    assert syn["trained"]["depth_abs_rel"] > 0 and syn["trained"]["flow_epe_all"] > 0
    assert kitti["trained"]["depth_abs_rel"] is None and kitti["trained"]["ate3_mean"] > 0
    assert syn["trained"] != syn["untrained"]  # the trained networks are the ones scored
    for needle in ("## Training", "stage 1 `independent`: 6 iterations", "Training time", "Machine: platform",
                   "## Metrics on data the model never saw", "KITTI 01 frames 0-50 | trained", "median scaling",
                   '"source": "synthetic"'):
        assert needle in card, needle


def test_model_card_scores_real_frames_beside_the_weights_it_replaces(tiny_run, tmp_path, shared_data):
    from jointgeo.model_card import main as model_card
    from vo_app.frontends.network_runner import DEFAULT_WEIGHTS

    if not DEFAULT_WEIGHTS.is_file():
        pytest.skip("no shipped weights to compare against")
    out, _ = tiny_run
    assert model_card(["--checkpoint", str(out / "checkpoint.pt"), "--out", str(tmp_path / "w"),
                       "--data-root", str(shared_data), "--baseline", str(DEFAULT_WEIGHTS),
                       "--baseline-label", "shipped"]) == 0
    card = (tmp_path / "w" / "MODEL_CARD.md").read_text()
    real = json.loads((tmp_path / "w" / "unseen_metrics.json").read_text())["real frames"]
    ours, base = real["weights"], real["baseline"]
    assert ours["kitti03_held_back"]["pose_pairs"] == base["kitti03_held_back"]["pose_pairs"] == 98
    assert ours["lidar"]["lidar_frames"] == base["lidar"]["lidar_frames"] == 3
    # two different networks on the same frames, each in its own column of the card
    assert ours["lidar"]["lidar_abs_rel"] != base["lidar"]["lidar_abs_rel"]
    row = next(line for line in card.splitlines() if line.startswith("| KITTI object LiDAR frames: depth AbsRel"))
    assert row.split("|")[2:5] == [f" {ours['lidar']['lidar_abs_rel']:.3f} ", f" {base['lidar']['lidar_abs_rel']:.3f} ",
                                   " ≤ 0.20 "]
    assert "| measure | these weights | shipped | target |" in card and str(tmp_path) not in json.dumps(real)


def test_model_card_ships_metadata_without_machine_paths(tiny_run, tmp_path, shared_data):
    from jointgeo.checkpoint import save_checkpoint
    from jointgeo.model_card import main as model_card

    out, _ = tiny_run
    ckpt = load_checkpoint(out / "checkpoint.pt")
    ckpt["data"] = {**ckpt["data"], "sources": [
        {"source": "images", "folder": str(shared_data / "kitti00_f000-150_gray" / "image_0")},
        {"source": "video", "path": str(tmp_path / "elsewhere" / "clip.mp4")}]}
    save_checkpoint(tmp_path / "run.pt", {k: v for k, v in ckpt.items() if k not in ("format", "version", "sha256")})
    assert model_card(["--checkpoint", str(tmp_path / "run.pt"), "--out", str(tmp_path / "w"),
                       "--data-root", str(shared_data)]) == 0
    shipped = load_checkpoint(tmp_path / "w" / "default.pt")
    assert [s["folder" if "folder" in s else "path"] for s in shipped["data"]["sources"]] == [
        "<data root>/kitti00_f000-150_gray/image_0", "…/clip.mp4"]
    meta = json.dumps({k: v for k, v in shipped.items() if k != "models"}, default=str)
    assert str(tmp_path) not in meta and str(shared_data.resolve()) not in meta
    assert shipped["models"].keys() == ckpt["models"].keys()


def test_model_card_refuses_a_missing_checkpoint(tmp_path, capsys):
    from jointgeo.model_card import main as model_card

    assert model_card(["--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path)]) == 2
    assert "checkpoint not found" in capsys.readouterr().err


def test_model_card_card_only_rewrites_the_card_and_keeps_the_weights(tiny_run, tmp_path, capsys):
    from jointgeo.model_card import main as model_card

    out, _ = tiny_run
    assert model_card(["--checkpoint", str(out / "checkpoint.pt"), "--out", str(tmp_path / "w"),
                       "--name", "v9.pt", "--data-root", str(tmp_path / "no_data")]) == 0
    weights = tmp_path / "w" / "v9.pt"
    before = weights.read_bytes()
    assert "`vo-run --frontend learned|hybrid`" in (tmp_path / "w" / "MODEL_CARD_v9.md").read_text()
    assert model_card(["--checkpoint", str(weights), "--card-only", "--default-for", "hybrid",
                       "--data-root", str(tmp_path / "no_data")]) == 0
    card = (tmp_path / "w" / "MODEL_CARD_v9.md").read_text()
    assert "`vo-run --frontend hybrid`" in card and "Skipped: no kitti03_f301-800_video" in card
    assert weights.read_bytes() == before and not (tmp_path / "w" / "MODEL_CARD.md").exists()
    capsys.readouterr()
    assert model_card(["--checkpoint", str(out / "checkpoint.pt"), "--card-only"]) == 2  # float32: not shipped
    assert "not a shipped (float16) export" in capsys.readouterr().err


def test_model_card_refuses_a_missing_baseline(tiny_run, tmp_path, capsys):
    from jointgeo.model_card import main as model_card

    out, _ = tiny_run
    assert model_card(["--checkpoint", str(out / "checkpoint.pt"), "--out", str(tmp_path / "w"),
                       "--baseline", str(tmp_path / "v1.pt")]) == 2
    assert "baseline weights not found" in capsys.readouterr().err
    assert not (tmp_path / "w" / "MODEL_CARD.md").exists()


def test_stage_weights_ramp_in_from_the_previous_stage(tmp_path):
    trainer = Trainer(tiny_config(), tmp_path / "ramp", progress=False)
    joint = trainer.config.stage(1)
    assert joint.optim.weight_ramp_iterations == 2
    ramped = []
    for k in range(3):
        trainer.stage_iteration = k
        ramped.append(trainer._stage_weights(joint).depth_flow_consistency)
    assert ramped == [0.5, 1.0, 1.0]  # λ_c^df: 0 in stage 1 → 1 over two iterations
    trainer.stage_iteration = 0
    assert trainer._stage_weights(trainer.config.stage(0)) == trainer.config.stage(0).loss.weights


def test_init_and_first_stage_continue_from_a_stage_checkpoint(tiny_run, tmp_path):
    reference, _ = tiny_run
    ckpt = load_checkpoint(reference / "checkpoint.pt")
    out = tmp_path / "continued"
    assert vo_train(["--config", str(_tiny_yaml(tmp_path)), "--out", str(out), "--init",
                     str(reference / "checkpoint.pt"), "--first-stage", "joint", "--no-progress"]) == 0
    lines = read_metrics(out)
    assert lines[0]["label"] == "initial" and lines[0]["iteration"] == 6
    assert [r["stage"] for r in lines if r["kind"] == "train"] == ["joint"] * 2 + ["epipolar"] * 2
    final = load_checkpoint(out / "checkpoint.pt")
    assert final["iteration"] == 10 and final["init"]["path"] == str(reference / "checkpoint.pt")
    assert final["init"]["iteration"] == ckpt["iteration"]
    with pytest.raises(InputError, match="first-stage"):
        Trainer(tiny_config(), tmp_path / "bad", progress=False, first_stage="fourth")


def _tiny_yaml(tmp_path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny_config().to_dict(), sort_keys=False))
    return path


# --- issue 13: the joint stages' collapse, and the v1 weights -----------------------------------

def _joint_from_v1(tmp_path, name, **loss) -> list[dict]:
    """The smoke drive's joint stage for 8 iterations from the shipped v1 weights (a stage-1
    checkpoint), λ_c^df = 1 at once; the train lines."""
    from vo_app.frontends.network_runner import DEFAULT_WEIGHTS

    cfg = deep_merge(load_train_config("smoke").to_dict(), {
        "optim": {"depth_frozen_iterations": 0, "weight_ramp_iterations": 0}, "loss": loss,
        "log": {"previews": False, "keep_stage_checkpoints": False}})
    cfg["stages"] = [{"name": "independent", "iterations": 1, "loss": {"dynamic_mask": False}},
                     {"name": "joint", "iterations": 8, "loss": {"weights": PAPER_LAMBDAS[1]}}]
    out = tmp_path / name
    Trainer(TrainConfig.from_dict(cfg), out, progress=False, init=DEFAULT_WEIGHTS, first_stage="joint").run()
    return [r for r in read_metrics(out) if r["kind"] == "train"]


@pytest.mark.slow
def test_fixed_joint_stage_keeps_the_motion_that_the_papers_setting_collapses(tmp_path):
    """Measured (jointgeo/config.py): the paper's L_c^df drags FlowNet's flow from 1.80 to 0.53 px and
    PoseNet's translation from 0.0106 to 0.0058 in 8 iterations; relative + flow-as-target keeps the
    flow (1.85 px) and most of the translation (0.0076; 0.0121 without the term) and lowers its loss."""
    paper = _joint_from_v1(tmp_path, "paper", depth_flow_consistency_form="paper", depth_flow_consistency_detach="none")
    fixed = _joint_from_v1(tmp_path, "fixed")  # the defaults
    for name, run in (("paper", paper), ("fixed", fixed)):
        print(name, [(round(r["mask_flow_px"], 2), round(r["mask_rigid_px"], 2), round(r["mask_pose_t"], 4)) for r in run])
    assert paper[-1]["mask_flow_px"] < 0.5 * paper[0]["mask_flow_px"]  # the collapse
    assert fixed[-1]["mask_flow_px"] > 0.8 * fixed[0]["mask_flow_px"]
    assert fixed[-1]["mask_rigid_px"] > 0.6 * fixed[0]["mask_rigid_px"]
    assert fixed[-1]["mask_pose_t"] > 0.6 * fixed[0]["mask_pose_t"]
    totals = [r["total"] for r in fixed]
    assert np.mean(totals[-3:]) < np.mean(totals[:3])


def test_v1_weights_load_and_fine_tune_with_the_keys_added_since(tmp_path):
    """v1 (vo_app/weights/default.pt) was stored before the warm start and the L_c^df switch: its
    networks load, its stored config reads with the paper's L_c^df (what it was trained with), and
    it initialises a run of this version."""
    from jointgeo.config import TrainConfig as TC
    from vo_app.frontends.network_runner import DEFAULT_WEIGHTS

    if not DEFAULT_WEIGHTS.is_file():
        pytest.skip("no shipped weights in this checkout")
    depth, pose, flow, meta = load_networks(DEFAULT_WEIGHTS)
    assert meta["architecture"]["input_size"] == [208, 64]
    stored = load_checkpoint(DEFAULT_WEIGHTS)["config"]
    assert "depth_flow_consistency_form" not in stored["loss"]
    old = TC.from_stored(stored)
    assert old.loss.depth_flow_consistency_form == "paper" and old.loss.depth_flow_consistency_detach == "none"
    assert not any(s.supervised for s in old.stages)
    cfg = deep_merge(tiny_config().to_dict(), {"model": {"preset": "lite"}})
    trainer = Trainer(TC.from_dict(cfg), tmp_path / "v1", progress=False, init=DEFAULT_WEIGHTS, first_stage="joint")
    assert trainer.init_info["iteration"] == meta["iteration"]
    for a, b in zip(trainer.model.depth.state_dict().values(), depth.state_dict().values()):
        assert torch.equal(a, b)
