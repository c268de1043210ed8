"""Training checkpoints: atomic save, resume, network loading and a half-precision export.

A checkpoint is a ``torch.save`` mapping::

    format        "monovo-jointgeo-checkpoint", version 1
    models        {"depth": state_dict, "pose": state_dict, "flow": state_dict}
    optimizer     Adam state (absent in exported files)
    config        the full training config (TrainConfig.to_dict())
    stage         {"index", "name", "iteration"}: the stage and the iterations done in it
    iteration     global iterations done
    data          description of the training data (sources, triplets, size)
    architecture  {"model": the factory's model sections, "input_size": [W, H], "dtype"}
    validation    the validation records so far

``architecture`` lets a loader rebuild the networks exactly and check that its input size fits
(:func:`load_networks` returns it as metadata). Files are written to a temporary file in the target
folder and renamed over the target (``os.replace``, atomic on POSIX), so a run killed while
saving leaves the previous checkpoint intact. :func:`export_half` writes a gzip-compressed
float16 copy without the optimiser, the form shipped as default weights.
"""

from __future__ import annotations

import gzip
import io
import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from vo_app.errors import InputError

__all__ = ["CHECKPOINT_FORMAT", "save_checkpoint", "load_checkpoint", "load_networks", "export_half"]

CHECKPOINT_FORMAT = "monovo-jointgeo-checkpoint"
CHECKPOINT_VERSION = 1
_GZIP_MAGIC = b"\x1f\x8b"


def _atomic_write(path: Path, data_writer) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            data_writer(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` (see the module docstring) atomically to ``path``."""
    payload = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload}
    _atomic_write(Path(path), lambda fh: torch.save(payload, fh))


def load_checkpoint(path: str | Path, map_location="cpu") -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint` or :func:`export_half`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"checkpoint not found: {path}", "pass the checkpoint.pt a vo-train run wrote")
    raw = path.read_bytes()
    if raw[:2] == _GZIP_MAGIC:
        raw = gzip.decompress(raw)
    try:
        ckpt = torch.load(io.BytesIO(raw), map_location=map_location, weights_only=False)
    except Exception as err:  # torch raises many types for a foreign or damaged file
        raise InputError(f"{path} is not a readable checkpoint ({type(err).__name__})",
                         "pass a file written by vo-train or export_half") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"{path} is not a jointgeo checkpoint", "pass a file written by vo-train or export_half")
    if ckpt.get("version", 0) > CHECKPOINT_VERSION:
        raise InputError(f"{path} has checkpoint version {ckpt['version']}, this monovo reads {CHECKPOINT_VERSION}",
                         "update monovo")
    return ckpt


def load_networks(path: str | Path, device: str | torch.device = "cpu"):
    """``(depth_net, pose_net, flow_net, metadata)`` in ``eval()`` mode, float32, on ``device``.

    ``metadata``: ``architecture`` (model sections, ``input_size`` [W, H] the networks were trained
    at), ``iteration``, ``stage``, ``data``, ``validation``, ``config``, ``elapsed_s`` and ``machine``
    of the run. The networks
    are rebuilt from the stored model sections and the weights must fit them exactly.
    """
    from .factory import build_networks

    ckpt = load_checkpoint(path)
    arch = ckpt.get("architecture") or {}
    if "model" not in arch:
        raise InputError(f"{path} lacks its architecture metadata", "re-export it with this monovo")
    nets = build_networks(arch["model"])
    for name in ("depth", "pose", "flow"):
        state = {k: (v.float() if v.is_floating_point() else v) for k, v in ckpt["models"][name].items()}
        try:
            nets[name].load_state_dict(state, strict=True)
        except RuntimeError as err:
            raise InputError(f"{path}: the {name} weights do not fit the stored architecture "
                             f"({str(err).splitlines()[0]})", "the file is damaged or from another version") from None
        nets[name].to(device).eval()
    meta = {k: ckpt.get(k) for k in ("architecture", "iteration", "stage", "data", "validation", "config",
                                     "elapsed_s", "machine")}
    return nets["depth"], nets["pose"], nets["flow"], meta


def export_half(path_in: str | Path, path_out: str | Path) -> int:
    """Write a float16, optimiser-free, gzip-compressed copy of a checkpoint; returns its size (bytes).

    Floating-point weights are stored as float16 (``load_networks`` casts them back to float32);
    integer buffers (BatchNorm's ``num_batches_tracked``) are kept. gzip (level 6) saves a further
    ~8 % on float16 weights, which keeps the lite model (DepthNet + PoseNet + lite PWC, 21 M
    parameters) under 40 MB.
    """
    ckpt = load_checkpoint(path_in)
    ckpt.pop("optimizer", None)
    ckpt["models"] = {name: {k: (v.half() if v.is_floating_point() else v) for k, v in state.items()}
                      for name, state in ckpt["models"].items()}
    ckpt["architecture"] = {**(ckpt.get("architecture") or {}), "dtype": "float16"}
    buf = io.BytesIO()
    torch.save(ckpt, buf)
    blob = gzip.compress(buf.getvalue(), compresslevel=6)
    _atomic_write(Path(path_out), lambda fh: fh.write(blob))
    return len(blob)
