"""vo-train faults (issue 12 items 3, 8, 9, 11; issue 13's checkpoint hygiene; issue 16's one-line
fine-tuning): damaged checkpoints, Ctrl-C, killed saves, unwritable or unreadable paths, the
weights-only stage files, a machine-independent model card, and training on a clip without a YAML."""

import gzip
import io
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
from jointgeo.cli import main as vo_train
from jointgeo.config import TRAIN_CONFIG_DIR, TrainConfig, deep_merge
from jointgeo.data import TripletDataset
from jointgeo.model_card import render_model_card
from jointgeo.train import Trainer
from vo_app.errors import InputError
from vo_app.frontends.network_runner import DEFAULT_WEIGHTS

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
    assert not torch.equal(torch.load(path, weights_only=False)["models"]["depth"]["w"], payload["models"]["depth"]["w"])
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


# --- E: checkpoint hygiene (issue 13) --------------------------------------------------------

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


