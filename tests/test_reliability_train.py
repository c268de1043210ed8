"""vo-train faults (issue 12 items 3, 8, 9, 11; issue 13's checkpoint hygiene; issue 16's one-line
fine-tuning): damaged checkpoints, Ctrl-C, killed saves, unwritable or unreadable paths, the
weights-only stage files, a machine-independent model card, and training on a clip without a YAML."""

import json
import os
import shlex
import signal
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml

import jointgeo.config
from jointgeo.checkpoint import export_half, load_checkpoint, load_networks, save_checkpoint
from vo_app.cli.train import main as vo_train
from jointgeo.config import TRAIN_CONFIG_DIR, TrainConfig, deep_merge
from jointgeo.data import TripletDataset
from jointgeo.model_card import render_model_card
from jointgeo.train import Trainer
from vo_core.errors import InputError
from vo_app.frontends.network_runner import DEFAULT_WEIGHTS
from support import deny

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py

TINY = {  # as tests/test_train.py's: a three-stage run of 10 iterations at 96x48, in seconds
    "seed": 0, "threads": 1, "model": {"preset": "lite"},
    "data": {"width": 96, "height": 48, "sources": [{"synthetic": {"seed": 0, "num_frames": 8}}],
             "static_flow_px": 0.0},
    "validation": {"sources": [{"synthetic": {"seed": 1000, "num_frames": 3}}], "max_triplets": 1},
    "optim": {"lr": 2.0e-4, "batch_size": 2, "depth_frozen_iterations": 2, "weight_ramp_iterations": 2},
    "log": {"every": 1, "checkpoint_every": 3, "keep_stage_checkpoints": False, "tensorboard": False},
    "stages": [{"name": "independent", "iterations": 6, "loss": {"dynamic_mask": False}},
               {"name": "joint", "iterations": 2}, {"name": "epipolar", "iterations": 2}],
}


def tiny_config(**override) -> TrainConfig:
    base = yaml.safe_load((TRAIN_CONFIG_DIR / "base.yaml").read_text())
    return TrainConfig.from_dict(deep_merge(deep_merge(base, TINY), override))


def tiny_yaml(tmp_path, **override) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny_config(**override).to_dict(), sort_keys=False))
    return path


def train_iterations(out: Path) -> list[int]:
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines() if x.strip()]
    return [r["iteration"] for r in lines if r["kind"] == "train"]


def _small_payload() -> dict:
    w = torch.arange(4096, dtype=torch.float32) / 7.0
    return {"models": {"depth": {"w": w}}, "iteration": 7, "config": {"lr": 2e-4}}


# --- A: checkpoint digests (issue 12 item 8) --------------------------------------------------

def test_a_flipped_bit_in_the_weights_is_refused_with_one_line(tmp_path):
    path = tmp_path / "c.pt"
    payload = _small_payload()
    save_checkpoint(path, payload)
    assert len(load_checkpoint(path)["sha256"]) == 64
    raw = bytearray(path.read_bytes())
    at = bytes(raw).find(payload["models"]["depth"]["w"].numpy().tobytes())
    assert at > 0  # torch stores the tensor bytes uncompressed
    raw[at + 2001] ^= 0x10  # one bit of one weight: torch's zip reader does not notice
    path.write_bytes(bytes(raw))
    loaded = torch.load(path, weights_only=False)["models"]["depth"]["w"]
    assert not torch.equal(loaded, payload["models"]["depth"]["w"])
    with pytest.raises(InputError, match="damaged") as err:
        load_checkpoint(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_a_damaged_gzip_export_is_one_line_naming_the_file(tmp_path):
    save_checkpoint(tmp_path / "c.pt", _small_payload())
    export_half(tmp_path / "c.pt", tmp_path / "half.pt")
    blob = (tmp_path / "half.pt").read_bytes()
    (tmp_path / "cut.pt").write_bytes(blob[: len(blob) // 2])  # EOFError before
    flipped = bytearray(blob)
    flipped[len(blob) // 2] ^= 0x01  # CRC or inflate error before
    (tmp_path / "flip.pt").write_bytes(bytes(flipped))
    for name in ("cut.pt", "flip.pt"):
        with pytest.raises(InputError, match="damaged") as err:
            load_checkpoint(tmp_path / name)
        assert name in str(err.value) and "\n" not in str(err.value)


def test_a_checkpoints_without_a_digest_still_load(tmp_path):
    # The shipped v1 weights predate digests; they and any earlier run must keep loading.
    shipped = load_checkpoint(DEFAULT_WEIGHTS)
    assert "sha256" not in shipped and shipped["architecture"]["dtype"] == "float16"
    legacy = {"format": "monovo-jointgeo-checkpoint", "version": 1, **_small_payload()}
    torch.save(legacy, tmp_path / "old.pt")
    assert load_checkpoint(tmp_path / "old.pt")["iteration"] == 7


class _Thing:  # default repr: a memory address, different on every load
    pass


def test_a_digest_raises_no_false_alarm_on_sets_objects_and_arrays(tmp_path):
    payload = {**_small_payload(), "tags": {"a", "bb", "ccc"}, "when": np.float64(0.5),
               "array": np.arange(5), "thing": _Thing(),
               "half": torch.ones(3, dtype=torch.bfloat16), "empty": torch.zeros(0)}
    save_checkpoint(tmp_path / "c.pt", payload)
    assert load_checkpoint(tmp_path / "c.pt")["tags"] == {"a", "bb", "ccc"}


# --- B: Ctrl-C and killed saves (issue 12 item 11) -------------------------------------------

def test_b_ctrl_c_saves_a_checkpoint_and_prints_the_command_that_resumes(tmp_path, monkeypatch, capsys):
    cfg, out = tiny_yaml(tmp_path), tmp_path / "run"
    original, handler = Trainer._step, signal.getsignal(signal.SIGINT)

    def step(self, stage):
        if self.iteration == 4:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, mid-stage and between two checkpoints
        return original(self, stage)

    monkeypatch.setattr(Trainer, "_step", step)
    try:
        assert vo_train(["--config", str(cfg), "--out", str(out), "--no-progress"]) == 130
    except KeyboardInterrupt:
        pytest.fail("Ctrl-C escaped vo-train as a KeyboardInterrupt")
    err = capsys.readouterr().err
    assert "Traceback" not in err and "interrupted at iteration 5/10" in err
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert (ckpt["iteration"], ckpt["stage"]["iteration"]) == (5, 5)  # the iteration it was in finished
    command = err.split("resume with: ")[1].strip()
    assert command == shlex.join(["vo-train", "--out", str(out), "--resume"])  # the run's own config.yaml
    monkeypatch.setattr(Trainer, "_step", original)
    assert signal.getsignal(signal.SIGINT) is handler  # the previous handler is back
    stale = out / ".checkpoint.pt.k1ll3d.tmp"  # as a save killed by SIGKILL leaves it
    stale.write_bytes(b"\0" * 1000)
    assert vo_train(shlex.split(command)[1:] + ["--no-progress"]) == 0
    assert not stale.exists() and ".checkpoint.pt.k1ll3d.tmp" in capsys.readouterr().err
    assert train_iterations(out) == list(range(1, 11))
    assert load_checkpoint(out / "checkpoint.pt")["iteration"] == 10


def test_b_a_run_started_before_a_config_key_existed_still_resumes(tmp_path, monkeypatch):
    out = tmp_path / "run"
    original = Trainer._step

    def dying(self, stage):
        if self.iteration == 3:
            raise KeyboardInterrupt  # killed right after the checkpoint at 3
        return original(self, stage)

    monkeypatch.setattr(Trainer, "_step", dying)
    with pytest.raises(KeyboardInterrupt):
        Trainer(tiny_config(), out, progress=False).run()
    ckpt = load_checkpoint(out / "checkpoint.pt")
    del ckpt["config"]["log"]["previews"]  # as a checkpoint written before log.previews existed
    save_checkpoint(out / "checkpoint.pt", ckpt)
    assert Trainer(tiny_config(), out, resume=True, progress=False).iteration == 3


def test_b_stale_temporaries_of_a_killed_save_are_removed_at_start(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    for name in (".checkpoint.pt.abc123.tmp", ".stage1_independent.pt.x.tmp"):
        (out / name).write_bytes(b"\0" * 100)
    (out / "notes.tmp").write_text("not ours")
    trainer = Trainer(tiny_config(), out, progress=False)
    assert sorted(n for n, _ in trainer.removed_temporaries) == [".checkpoint.pt.abc123.tmp",
                                                                 ".stage1_independent.pt.x.tmp"]
    assert sorted(p.name for p in out.iterdir()) == ["notes.tmp"]


# --- C: --out and unreadable inputs (issue 12 items 3 and 9) -----------------------------------

@pytest.fixture
def no_data_reading(monkeypatch):
    """Reading the training data fails the test: an --out problem must be found before it."""
    def refuse(*a, **k):
        raise AssertionError("the training data was read before --out was checked")
    monkeypatch.setattr(TripletDataset, "from_config", refuse)


def test_c_out_that_is_a_file_is_refused_before_the_data_is_read(tmp_path, no_data_reading, capsys):
    (tmp_path / "taken").write_text("a file")
    assert vo_train(["--config", str(tiny_yaml(tmp_path)), "--out", str(tmp_path / "taken"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("vo-train: error: --out") and "is a file" in err and "\n" not in err


def test_c_unwritable_out_is_refused_before_the_data_is_read(tmp_path, no_data_reading, monkeypatch, capsys):
    # Tests run as root, where chmod does not stop a write: the OS's refusal is simulated.
    def refuse(*a, dir=None, **k):
        raise PermissionError(13, "Permission denied", str(dir))
    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    assert vo_train(["--config", str(tiny_yaml(tmp_path)), "--out", str(tmp_path / "ro"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot be written (Permission denied)" in err and "\n" not in err


def test_c_unreadable_config_and_init_are_one_line_errors(tmp_path, monkeypatch, capsys):
    cfg = tiny_yaml(tmp_path)
    deny(monkeypatch, "read_text", cfg)
    assert vo_train(["--config", str(cfg), "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"vo-train: error: cannot read the training config {cfg}") and "\n" not in err
    monkeypatch.undo()
    save_checkpoint(tmp_path / "w.pt", _small_payload())
    deny(monkeypatch, "read_bytes", tmp_path / "w.pt")
    with pytest.raises(InputError, match="cannot read checkpoint .*Permission denied"):
        load_checkpoint(tmp_path / "w.pt")


def test_c_unreadable_training_image_names_the_file(tmp_path, monkeypatch):
    import vo_core.sources.images as images

    folder = tmp_path / "frames"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for k in range(5):
        cv2.imwrite(str(folder / f"{k:06d}.png"), rng.integers(0, 255, (48, 96, 3), dtype=np.uint8))
    (tmp_path / "K.txt").write_text("80 0 48\n0 80 24\n0 0 1\n")
    locked = folder / "000003.png"
    original = images.read_image

    def read_image(path):
        if Path(path) == locked:
            raise PermissionError(13, "Permission denied", str(path))
        return original(path)

    monkeypatch.setattr(images, "read_image", read_image)
    cfg = tiny_config(data={"sources": [{"images": str(folder), "calib": str(tmp_path / "K.txt")}]})
    with pytest.raises(InputError, match="cannot read .*000003.png") as err:
        TripletDataset.from_config(cfg.data)
    assert "\n" not in str(err.value)


# --- E: checkpoint hygiene (issue 13) --------------------------------------------------------

def test_e_stage_files_hold_half_weights_only(tmp_path):
    config = tiny_config(log={"keep_stage_checkpoints": True})
    trainer = Trainer(config, tmp_path / "run", progress=False)
    trainer.out_dir.mkdir(exist_ok=True)
    trainer._save_stage_weights(config.stage(0))
    path = tmp_path / "run" / "stage1_independent.pt"
    weights = sum(t.numel() * t.element_size() for t in trainer.model.state_dict().values())
    print(f"stage file {path.stat().st_size / 1e6:.1f} MB, float32 weights {weights / 1e6:.1f} MB")
    assert path.stat().st_size < 0.55 * weights
    ckpt = load_checkpoint(path)
    assert "optimizer" not in ckpt and ckpt["architecture"]["dtype"] == "float16"
    depth, _, _, meta = load_networks(path)
    assert meta["stage"]["name"] == "independent" and next(depth.parameters()).dtype == torch.float32


def test_e_model_card_writes_paths_relative_to_the_data_root(tmp_path):
    root = tmp_path / "data"
    ckpt = {"config": {"model": {"preset": "lite"}, "stages": []}, "architecture": {"input_size": [208, 64]},
            "data": {"sources": [{"source": "images", "folder": str(root / "kitti00" / "image_0"),
                                  "ground_truth": str(root / "kitti00" / "poses.txt")},
                                 {"source": "video", "path": str(tmp_path / "elsewhere" / "clip.mp4")}]}}
    card = render_model_card(ckpt, "default.pt", 1000, {}, source=str(tmp_path / "runs" / "stage1.pt"),
                             data_root=root)
    assert "<data root>/kitti00/image_0" in card and "<data root>/kitti00/poses.txt" in card
    assert "…/clip.mp4" in card and "…/stage1.pt" in card
    assert str(tmp_path) not in card


def test_e_model_card_follows_the_init_chain_and_sums_it(tmp_path):
    from jointgeo.model_card import lineage

    def run(name, iterations, minutes, init=None):
        payload = {"models": {}, "iteration": iterations, "elapsed_s": 60.0 * minutes,
                   "architecture": {"input_size": [208, 64]},
                   "data": {"sources": [{"source": "synthetic", "seed": iterations}]}}
        if init is not None:
            payload["init"] = {"path": str(init), "iteration": 0}
        save_checkpoint(tmp_path / name, payload)
        return tmp_path / name

    first = run("a.pt", 100, 10)
    second = run("b.pt", 50, 5, init=first)
    third = run("c.pt", 20, 2, init=second)
    chain = lineage(load_checkpoint(third), third)
    assert [(r["path"], r["iterations"], r["data"]) for r in chain] == [
        (str(third), 20, ["synthetic seed 20"]), (str(second), 50, ["synthetic seed 50"]),
        (str(first), 100, ["synthetic seed 100"])]
    card = render_model_card(load_checkpoint(third), "v9.pt", 1000, {}, chain=chain, data_root=tmp_path)
    assert "20 in this run, 170 over its 3 runs (0.3 CPU hours" in card and "Trained for 170 iterations (17 min" in card
    first.unlink()  # a link whose file is gone is named, not followed, and not counted
    chain = lineage(load_checkpoint(third), third)
    assert [r["iterations"] for r in chain] == [20, 50, None]
    assert "? (file not on this machine)" in render_model_card(load_checkpoint(third), "v9.pt", 1000, {}, chain=chain)


# --- F: fine-tuning in one line (issue 16) ---------------------------------------------------

def _write_clip(path: Path, frames: int = 14) -> None:
    from vo_core.sources.synthetic import SyntheticSource
    from vo_core.sources.base import SourceOptions
    from vo_core.synthetic import SyntheticConfig

    src = SyntheticSource(SyntheticConfig.from_dict({"seed": 5, "num_frames": frames}), SourceOptions(resize=(128, 64)))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (128, 64))
    for frame in src:
        img = frame.image if frame.image.ndim == 3 else cv2.cvtColor(frame.image, cv2.COLOR_GRAY2BGR)
        writer.write(img)
    writer.release()


def test_f_video_fov_init_default_trains_without_a_yaml(tmp_path, monkeypatch, capsys):
    # The finetune preset, cut to 3 iterations for the test, in a stand-in preset folder.
    presets = tmp_path / "presets"
    presets.mkdir()
    (presets / "finetune.yaml").write_text(yaml.safe_dump({
        "base": str(TRAIN_CONFIG_DIR / "finetune.yaml"), "data": {"width": 96, "height": 48},
        "validation": {"sources": [{"synthetic": {"seed": 1000, "num_frames": 3}}], "max_triplets": 6},
        "optim": {"batch_size": 1}, "stages": [{"name": "independent", "iterations": 3}]}))
    monkeypatch.setattr(jointgeo.config, "TRAIN_CONFIG_DIR", presets)
    clip = tmp_path / "clip.mp4"
    _write_clip(clip)
    out = tmp_path / "mine"
    assert vo_train(["--video", str(clip), "--fov", "80", "--init", "default", "--out", str(out),
                     "--holdout", "5", "--no-progress"]) == 0, capsys.readouterr().err
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert ckpt["init"]["path"] == str(DEFAULT_WEIGHTS) and ckpt["iteration"] == 3
    (train_src,) = ckpt["data"]["sources"]
    assert train_src["frames_used"] == 14 - 5  # the held-back end is not trained on
    assert ckpt["config"]["optim"]["depth_frozen_iterations"] == 0  # finetune: DepthNet starts trained
    previews = sorted(p.name for p in (out / "previews").glob("*.png"))
    assert previews == ["000000_initial.png", "000003_independent.png"]
    img = cv2.imread(str(out / "previews" / previews[1]))
    # trained at the shipped weights' resolution (208x64), not the preset's 96x48: fine-tuning at another
    # size would undo what they learnt; image | depth | flow, the clip's 3 held-back triplets
    assert ckpt["architecture"]["input_size"] == [208, 64]
    assert img.shape[1] == 3 * 208 and img.shape[0] == 3 * 64
    assert img[:, 208:].std() > 1.0  # depth and flow are drawn, not blank


def test_f_clip_with_a_missing_init_is_a_one_line_error(tmp_path, capsys):
    clip = tmp_path / "clip.mp4"
    _write_clip(clip)
    assert vo_train(["--video", str(clip), "--fov", "80", "--init", str(tmp_path / "mine.pt"),
                     "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--init checkpoint not found" in err and "'v2'" in err and "\n" not in err
    assert not (tmp_path / "o" / "checkpoint.pt").exists()


def test_f_init_mismatch_names_both_models(tmp_path):
    config = tiny_config(model={"flow": {"search_range": 3}})
    with pytest.raises(InputError) as err:
        Trainer(config, tmp_path / "run", progress=False, init=DEFAULT_WEIGHTS)
    msg = str(err.value)
    assert "is model preset 'lite' at 208x64" in msg and "asks for preset 'lite' at 96x48" in msg
    assert "flow.search_range" in msg and "\n" not in msg


@pytest.mark.parametrize("device, needle", [("cuda:7", "--device cuda:7"), ("tpu", "not a torch device")])
def test_f_device_accepts_cuda_n_like_vo_run(tmp_path, capsys, device, needle):
    if device.startswith("cuda") and torch.cuda.device_count() > 7:
        pytest.skip("this machine has a cuda:7")
    assert vo_train(["--config", str(tiny_yaml(tmp_path)), "--out", str(tmp_path / "o"), "--device", device]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("vo-train: error:") and needle in err and "\n" not in err
