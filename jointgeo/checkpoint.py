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
    sha256        digest of everything above (:func:`content_digest`), checked on load

``architecture`` lets a loader rebuild the networks exactly and check that its input size fits
(:func:`load_networks` returns it as metadata). Files are written to a temporary file in the target
folder and renamed over the target (``os.replace``, atomic on POSIX), so a run killed while
saving leaves the previous checkpoint intact. :func:`save_weights` writes the float16
weights without the optimiser (each stage's snapshot); :func:`export_half` the gzip-compressed form
shipped as default weights.

The digest covers the loaded content (every tensor's dtype, shape and bytes, every other value),
not the file's bytes, so it is the same however torch lays out the file, and a flipped bit in the
weights or the metadata is found on load (torch's zip reader does not check its CRCs).
"""

from __future__ import annotations

import gzip
import hashlib
import io
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vo_core.atomic import atomic_output, atomic_write_bytes
from vo_core.errors import InputError

__all__ = ["CHECKPOINT_FORMAT", "save_checkpoint", "remove_stale_temporaries", "load_checkpoint",
           "load_networks", "save_weights", "export_half", "content_digest"]

CHECKPOINT_FORMAT = "monovo-jointgeo-checkpoint"
CHECKPOINT_VERSION = 1
_GZIP_MAGIC = b"\x1f\x8b"


def content_digest(obj: Any) -> str:
    """sha256 (hex) of a checkpoint's content without its ``sha256`` entry: tensors by dtype, shape
    and bytes, mappings by sorted keys, other values by type and ``repr`` (exact for floats)."""
    h = hashlib.sha256()

    def feed(x):
        if isinstance(x, torch.Tensor):
            t = x.detach().cpu().contiguous()
            h.update(f"T{t.dtype}{tuple(t.shape)}".encode())
            h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
        elif isinstance(x, dict):
            keys = sorted((k for k in x if not (x is obj and k == "sha256")), key=repr)
            h.update(f"D{len(keys)}".encode())
            for k in keys:
                feed(k)
                feed(x[k])
        elif isinstance(x, (list, tuple)):
            h.update(f"L{type(x).__name__}{len(x)}".encode())
            for v in x:
                feed(v)
        elif isinstance(x, (set, frozenset)):
            h.update(f"S{len(x)}:{sorted(map(repr, x))!r};".encode())  # repr order of a set varies
        elif isinstance(x, np.ndarray):
            h.update(f"A{x.dtype}{x.shape}".encode() + np.ascontiguousarray(x).tobytes())
        elif x is None or isinstance(x, (bool, int, float, complex, str, bytes, np.generic)):
            h.update(f"V{type(x).__name__}:{x!r};".encode())
        else:  # any other object: its type only (a default repr holds a memory address)
            h.update(f"O{type(x).__module__}.{type(x).__qualname__};".encode())

    feed(obj)
    return h.hexdigest()


def _with_digest(payload: dict[str, Any]) -> dict[str, Any]:
    payload = {k: v for k, v in payload.items() if k != "sha256"}
    payload["sha256"] = content_digest(payload)
    return payload


def remove_stale_temporaries(folder: str | Path) -> list[tuple[str, int]]:
    """Delete the temporary files of saves that never finished (``.NAME.pt.*.tmp``, left by a
    process killed mid-save) in ``folder``; returns ``[(name, bytes)]`` of those removed."""
    removed = []
    for tmp in sorted(Path(folder).glob(".*.pt.*.tmp")):
        try:
            size = tmp.stat().st_size
            tmp.unlink()
        except FileNotFoundError:
            continue
        removed.append((tmp.name, size))
    return removed


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` (see the module docstring) atomically to ``path``, with its digest."""
    payload = _with_digest({"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload})
    with atomic_output(path, "wb") as fh:
        torch.save(payload, fh)


def load_checkpoint(path: str | Path, map_location="cpu") -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint` or :func:`export_half`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"checkpoint not found: {path}", "pass the checkpoint.pt a vo-train run wrote")
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise InputError(f"cannot read checkpoint {path} ({err.strerror})", "check the file's permissions") from None
    if raw[:2] == _GZIP_MAGIC:
        try:
            raw = gzip.decompress(raw)
        except (EOFError, gzip.BadGzipFile, zlib.error) as err:
            raise InputError(f"checkpoint {path} is damaged (truncated or corrupt gzip: {type(err).__name__})",
                             "copy or export it again (python -m jointgeo.model_card)") from None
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
    # Files written before digests existed (the shipped v1 vo_app/weights/default.pt among them)
    # have none: they are accepted as they are, since refusing them would break the shipped weights
    # and every earlier run; everything written since carries one and is checked.
    if "sha256" in ckpt and ckpt["sha256"] != content_digest(ckpt):
        raise InputError(f"checkpoint {path} is damaged: its content does not match the sha256 digest stored in it",
                         "restore the file from a copy, or use an earlier checkpoint (e.g. a stage*.pt of the run)")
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


def save_weights(path: str | Path, payload: dict[str, Any], compress: bool = False) -> int:
    """Write the weights-only form of a checkpoint payload; returns the file's size (bytes).

    No optimiser state; floating-point weights as float16 (``load_networks`` casts them back to
    float32; the relative change of a depth map is < 5e-3), integer buffers (BatchNorm's
    ``num_batches_tracked``) kept; the metadata as in the payload. ``compress``: gzip (level 6),
    a further ~8 % on float16 weights, worth its seconds only for a file that ships.
    """
    ckpt = {k: v for k, v in payload.items() if k not in ("optimizer", "sha256")}
    ckpt["models"] = {name: {k: (v.half() if v.is_floating_point() else v) for k, v in state.items()}
                      for name, state in ckpt["models"].items()}
    ckpt["architecture"] = {**(ckpt.get("architecture") or {}), "dtype": "float16"}
    ckpt = _with_digest({"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **ckpt})
    buf = io.BytesIO()
    torch.save(ckpt, buf)
    blob = gzip.compress(buf.getvalue(), compresslevel=6) if compress else buf.getvalue()
    atomic_write_bytes(path, blob)
    return len(blob)


def export_half(path_in: str | Path, path_out: str | Path) -> int:
    """Write a float16, optimiser-free, gzip-compressed copy of a checkpoint; returns its size (bytes).

    The form shipped as default weights (:func:`save_weights`); gzip keeps the lite model (DepthNet
    + PoseNet + lite PWC, 21 M parameters) under 40 MB.
    """
    return save_weights(path_out, load_checkpoint(path_in), compress=True)
