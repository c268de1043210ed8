"""The three-stage self-supervised trainer behind ``vo-train`` (paper, "Training details").

One Adam optimiser over the three networks runs through the stages of the config (stage 1:
depth-pose and flow independently; 2: joint, with depth-flow consistency and the dynamic mask;
3: plus the epipolar constraint), each stage its base-config overrides; the learning rate follows
the global iteration (``optim.lr_milestones``).

Outputs in the run folder: ``metrics.jsonl`` (one JSON line per logged step — ``kind: "train"``
with stage, iteration, the total and every loss term averaged over the logging window, lr, time —
and ``kind: "validation"`` lines before training and after each stage), ``checkpoint.pt`` (latest,
atomic, :mod:`jointgeo.checkpoint`; without the optimiser once the schedule is done),
``stage{n}_{name}.pt`` (each stage's final weights, float16 without the optimiser, unless
``log.keep_stage_checkpoints`` is off), ``config.yaml`` (the resolved config),
``previews/{iteration}_{label}.png`` (depth and flow of held-back frames at each validation,
:mod:`jointgeo.preview`), TensorBoard scalars when ``torch.utils.tensorboard`` imports.

Ctrl-C (SIGINT) lets the current iteration finish, saves ``checkpoint.pt`` and raises
:class:`TrainingInterrupted` (a second Ctrl-C quits at once); the temporary files of a save that
was killed (``.checkpoint.pt.*.tmp``) are removed when a run starts or resumes.

Resuming: the batch of iteration ``i`` is drawn from a generator seeded by ``(seed, i, rank)``
(likewise the augmentation, the epipolar point subsets and OpenCV's RANSAC), so a resumed run
continues with the batches the killed one would have drawn; ``metrics.jsonl`` lines logged after
the checkpoint are dropped on resume, so the log has each iteration once.

Multi-GPU: under ``torchrun`` (``WORLD_SIZE > 1``) each process trains on its own batches of the same
size and DistributedDataParallel averages the gradients; rank 0 alone logs, validates and saves.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
import torch
import yaml
from torch import nn
from tqdm import tqdm

from vo_core.errors import InputError

from .checkpoint import load_checkpoint, load_networks, remove_stale_temporaries, save_checkpoint, save_weights
from .config import TrainConfig
from .data import TripletDataset
from .device import resolve_device
from .factory import build_networks
from .geometry.rotation_warp import centre_crop, random_rotations, rotated_view, valid_centre_crop
from .losses import TERM_NAMES, Predictions, total_loss
from .supervised import supervised_loss

__all__ = ["JointNetworks", "Trainer", "TrainingInterrupted", "learning_rate", "CHECKPOINT_NAME", "METRICS_NAME"]

CHECKPOINT_NAME = "checkpoint.pt"
METRICS_NAME = "metrics.jsonl"


class JointNetworks(nn.Module):
    """DepthNet, PoseNet and FlowNet as one module (one DDP wrapper, one state to save)."""

    def __init__(self, depth: nn.Module, pose: nn.Module, flow: nn.Module):
        super().__init__()
        self.depth, self.pose, self.flow = depth, pose, flow

    def forward(self, net_images: torch.Tensor, turned: torch.Tensor | None = None) -> Predictions:
        """``B×3×3×H×W`` triplets ``(t−1, t, t+1)`` → :class:`~jointgeo.losses.Predictions`.

        ``turned``, for the rotation-equivariance term: ``B×3×H×W``, a turned view of ``t+1`` (PoseNet also on
        ``(t−1, t, turned)``, the real triplet's motions its targets), or ``B×4×3×H×W`` ``(t−1, t, t+1, turned)``
        cropped alike (PoseNet on the cropped triplet gives the targets, on its turned one the predictions).
        One PoseNet pass either way (one forward, as DDP wants)."""
        prev, cur, nxt = net_images.unbind(1)
        B = cur.shape[0]
        depths = self.depth(torch.cat([prev, cur, nxt]))              # one batched pass, 3B
        extra = {}
        if turned is None:
            pose_bwd, pose_fwd = self.pose(prev, cur, nxt)
        elif turned.dim() == 4:
            T_bwd, T_fwd = self.pose(torch.cat([prev, prev]), torch.cat([cur, cur]), torch.cat([nxt, turned]))
            pose_bwd, pose_fwd = T_bwd[:B], T_fwd[:B]
            extra = dict(pose_bwd_turned=T_bwd[B:], pose_fwd_turned=T_fwd[B:])
        else:
            c_prev, c_cur, c_next, c_turned = turned.unbind(1)
            T_bwd, T_fwd = self.pose(torch.cat([prev, c_prev, c_prev]), torch.cat([cur, c_cur, c_cur]),
                                     torch.cat([nxt, c_next, c_turned]))
            pose_bwd, pose_fwd = T_bwd[:B], T_fwd[:B]
            extra = dict(pose_bwd_target=T_bwd[B:2 * B], pose_fwd_target=T_fwd[B:2 * B],
                         pose_bwd_turned=T_bwd[2 * B:], pose_fwd_turned=T_fwd[2 * B:])
        flows = self.flow(torch.cat([cur, cur]), torch.cat([prev, nxt]))  # t→t−1 and t→t+1, 2B
        return Predictions(depth_prev=[d[:B] for d in depths], depth_cur=[d[B:2 * B] for d in depths],
                           depth_next=[d[2 * B:] for d in depths], pose_bwd=pose_bwd, pose_fwd=pose_fwd,
                           flow_bwd=[f[:B] for f in flows], flow_fwd=[f[B:] for f in flows], **extra)


def learning_rate(base_lr: float, iteration: int, milestones, gamma: float) -> float:
    """``base_lr · gamma^(number of milestones ≤ iteration)`` (the paper: 1e-4, then 1e-5 after 200 K)."""
    return base_lr * gamma ** sum(1 for m in milestones if iteration >= m)


class TrainingInterrupted(Exception):
    """Ctrl-C: the run stopped after a whole iteration and saved its checkpoint."""

    def __init__(self, iteration: int, total: int, checkpoint: Path):
        super().__init__(f"interrupted at iteration {iteration}/{total}; checkpoint saved to {checkpoint}")
        self.iteration, self.total, self.checkpoint = iteration, total, checkpoint


class _StopOnSigint:
    """While active, the first SIGINT only sets ``requested`` (the loop saves and stops at the next
    whole iteration); the previous handler is back for a second one. Not installed off the main
    thread (Python allows handlers only there) nor under torchrun, where ranks seeing the signal at
    different iterations would deadlock in the checkpoint's barrier."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and threading.current_thread() is threading.main_thread()
        self.requested = False
        self._previous = None

    def _handle(self, signum, frame):
        self.requested = True
        signal.signal(signal.SIGINT, self._previous)
        print("\nvo-train: stopping after this iteration to save a checkpoint (Ctrl-C again to quit without)",
              file=sys.stderr, flush=True)

    def __enter__(self):
        if self.enabled:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc):
        if self.enabled and not self.requested:
            signal.signal(signal.SIGINT, self._previous)
        return False


def _seed_for(*parts: int) -> int:
    h = 1469598103934665603
    for p in parts:  # FNV-1a over the parts: distinct, stable seeds per (seed, iteration, rank, use)
        h = ((h ^ (int(p) & 0xFFFFFFFF)) * 1099511628211) % (1 << 63)
    return h


class _Distributed:
    """Rank/world size from the torchrun environment; single process otherwise."""

    def __init__(self, device: torch.device):
        self.world_size = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.enabled = self.world_size > 1
        self.device = device
        if self.enabled:
            import torch.distributed as dist

            if device.type == "cuda":
                self.device = torch.device("cuda", self.local_rank)
                torch.cuda.set_device(self.device)
            if not dist.is_initialized():
                dist.init_process_group("nccl" if device.type == "cuda" else "gloo")

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def wrap(self, model: nn.Module) -> nn.Module:
        if not self.enabled:
            return model
        from torch.nn.parallel import DistributedDataParallel

        ids = [self.device.index] if self.device.type == "cuda" else None
        return DistributedDataParallel(model, device_ids=ids)

    def barrier(self) -> None:
        if self.enabled:
            import torch.distributed as dist

            dist.barrier()

    def close(self) -> None:
        if self.enabled:
            import torch.distributed as dist

            if dist.is_initialized():
                dist.destroy_process_group()


class Trainer:
    """Runs (or resumes) the schedule of a :class:`TrainConfig` into ``out_dir``.

    Args:
        config: the training config.
        out_dir: run folder (created).
        device: ``"cpu"``, ``"cuda"`` or a torch device.
        resume: continue from ``out_dir/checkpoint.pt`` (an error if there is none, or if its config
            differs from ``config``).
        progress: show the tqdm bar (stderr).
        init: start the networks from this checkpoint's weights (fine-tuning, e.g. the shipped
            weights on your own data; fresh optimiser); it is recorded in every checkpoint.
        first_stage: begin the schedule at this stage (the global iteration count starts after the
            stages skipped, so the lr schedule and the λ ramp see where they are).
    """

    def __init__(self, config: TrainConfig, out_dir: str | Path, device: str | torch.device = "cpu",
                 resume: bool = False, progress: bool = True, init: str | Path | None = None,
                 first_stage: str | None = None):
        device = resolve_device(device)
        self.config = config
        self.out_dir = Path(out_dir)
        self.dist = _Distributed(device)
        self.device = self.dist.device
        self.progress = progress and self.dist.is_main
        if config.threads > 0:
            torch.set_num_threads(config.threads)
            cv2.setNumThreads(config.threads)
        torch.manual_seed(config.seed)

        ckpt = None
        ckpt_path = self.out_dir / CHECKPOINT_NAME
        if resume:
            if not ckpt_path.is_file():
                raise InputError(f"--resume: no {CHECKPOINT_NAME} in {self.out_dir}",
                                 "run without --resume to start, or pass the folder of the killed run")
            ckpt = load_checkpoint(ckpt_path)
            # Through from_dict, a key added since the run started takes its default on both sides.
            stored = TrainConfig.from_stored(ckpt["config"]).to_dict()
            if _comparable(stored) != _comparable(config.to_dict()):
                raise InputError(f"--resume: the config differs from the one {ckpt_path} was trained with",
                                 "pass the same --config, or start a new run in another --out folder")
        elif ckpt_path.exists():
            raise InputError(f"{self.out_dir} already holds a run ({CHECKPOINT_NAME})",
                             "add --resume to continue it, or choose another --out folder")

        _check_writable_folder(self.out_dir)  # before the data is read: minutes may go into that
        # A save killed by SIGKILL leaves its temporary file (a full checkpoint's size); no other
        # writer owns files of that name in a run folder, so they are stale by now.
        self.removed_temporaries = remove_stale_temporaries(self.out_dir) if self.dist.is_main else []
        self.dataset = TripletDataset.from_config(config.data)
        # The supervised warm start's frames, with their ground truth (only if a stage needs them).
        self.warm_dataset = (TripletDataset.from_config(config.data, supervised=True)
                             if any(s.supervised for s in config.stages) else None)
        self.model_config = config.model_config()
        nets = build_networks(self.model_config)
        self.model = JointNetworks(nets["depth"], nets["pose"], nets["flow"]).to(self.device)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.optim.lr,
                                          betas=tuple(config.optim.betas), weight_decay=config.optim.weight_decay)
        self.iteration = 0
        self.stage_index = 0
        self.stage_iteration = 0
        self.validation_records: list[dict] = []
        self.init_info = None
        if ckpt is None and init is not None:
            self.init_info = self._load_init(init)
        if ckpt is None and first_stage is not None:
            names = [st.name for st in config.stages]
            if first_stage not in names:
                raise InputError(f"--first-stage {first_stage!r} is not a stage of the config",
                                 f"choose one of {', '.join(names)}")
            self.stage_index = names.index(first_stage)
            self.iteration = sum(st.iterations for st in config.stages[:self.stage_index])
        if ckpt is not None:
            self.init_info = ckpt.get("init")
            for name in ("depth", "pose", "flow"):
                getattr(self.model, name).load_state_dict(ckpt["models"][name])
            if "optimizer" in ckpt:  # absent once the schedule is done (_save)
                self.optimizer.load_state_dict(ckpt["optimizer"])
            self.iteration = int(ckpt["iteration"])
            self.stage_index = int(ckpt["stage"]["index"])
            self.stage_iteration = int(ckpt["stage"]["iteration"])
            self.validation_records = list(ckpt.get("validation") or [])
        self.train_model = self.dist.wrap(self.model)
        self._val_set = None
        self._writer = None
        self._t0 = time.time()
        self._elapsed_before = float(ckpt.get("elapsed_s", 0.0)) if ckpt is not None else 0.0

    def _load_init(self, path) -> dict:
        # load_networks rebuilds the checkpoint's own architecture (one-line errors for a damaged or
        # foreign file, float16 exports cast back); it must be the one this config trains.
        *nets, meta = load_networks(path)
        theirs = meta["architecture"]["model"]
        if json.dumps(theirs, sort_keys=True) != json.dumps(self.model_config, sort_keys=True):
            preset = ((meta.get("config") or {}).get("model") or {}).get("preset", "?")
            W, H = meta["architecture"].get("input_size", ("?", "?"))
            differ = _differing(theirs, self.model_config)
            raise InputError(
                f"--init {path} is model preset {preset!r} at {W}x{H}; the config asks for preset "
                f"{self.config.model.get('preset', '?')!r} at {self.config.data.width}x{self.config.data.height} "
                f"(differing: {', '.join(differ[:4])}{' …' if len(differ) > 4 else ''})",
                f"train with model: {{preset: {preset}}} (and data {W}x{H}), or --init a checkpoint of this model")
        for name, net in zip(("depth", "pose", "flow"), nets):
            getattr(self.model, name).load_state_dict(net.state_dict())
        return {"path": str(path), **{k: meta.get(k) for k in ("iteration", "stage", "elapsed_s", "machine",
                                                               "validation", "data")}}

    # --- outputs --------------------------------------------------------------------------------
    def _prepare_outputs(self, resumed: bool) -> None:
        if not self.dist.is_main:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "config.yaml").write_text(yaml.safe_dump(self.config.to_dict(), sort_keys=False))
        metrics = self.out_dir / METRICS_NAME
        if resumed and metrics.exists():
            # Lines logged after the checkpoint describe iterations that will be run again.
            keep = [line for line in metrics.read_text().splitlines()
                    if line.strip() and json.loads(line).get("iteration", 0) <= self.iteration]
            metrics.write_text("".join(line + "\n" for line in keep))
        elif not resumed:
            metrics.write_text("")
        if self.config.log.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # the tensorboard package is optional: say so once, metrics.jsonl has it all
                self._writer = None
                if self.dist.is_main:
                    print("vo-train: TensorBoard is not installed (pip install tensorboard); the scalars are in "
                          f"{self.out_dir / 'metrics.jsonl'}", file=sys.stderr)
            else:
                self._writer = SummaryWriter(str(self.out_dir / "tensorboard"))

    def _log(self, record: dict) -> None:
        if not self.dist.is_main:
            return
        with open(self.out_dir / METRICS_NAME, "a") as fh:
            fh.write(json.dumps(record) + "\n")
        if self._writer is not None:
            prefix = record["kind"]
            for key, value in record.items():
                if isinstance(value, (int, float)) and not isinstance(value, bool) and key != "iteration":
                    self._writer.add_scalar(f"{prefix}/{key}", value, record["iteration"])

    def _elapsed(self) -> float:
        return self._elapsed_before + time.time() - self._t0

    def _payload(self, with_optimizer: bool) -> dict:
        stage = self.config.stages[min(self.stage_index, len(self.config.stages) - 1)]
        payload = {
            "models": {name: getattr(self.model, name).state_dict() for name in ("depth", "pose", "flow")},
            "config": self.config.to_dict(),
            "stage": {"index": self.stage_index, "name": stage.name, "iteration": self.stage_iteration},
            "iteration": self.iteration,
            "data": self.dataset.describe(),
            "warm_start_data": None if self.warm_dataset is None else self.warm_dataset.describe(),
            "architecture": {"model": self.model_config, "input_size": list(self.dataset.size),
                             "dtype": "float32"},
            "validation": self.validation_records,
            "elapsed_s": self._elapsed(),
            "machine": _machine(self.device),
            "init": self.init_info,
        }
        if with_optimizer:
            payload["optimizer"] = self.optimizer.state_dict()
        return payload

    def _save(self) -> None:
        # Adam's state (2x the weights: 170 of the lite checkpoint's 254 MB) serves only a resume;
        # the checkpoint of a finished schedule has nothing left to resume and drops it.
        finished = self.stage_index >= len(self.config.stages)
        if self.dist.is_main:
            save_checkpoint(self.out_dir / CHECKPOINT_NAME, self._payload(with_optimizer=not finished))
        self.dist.barrier()

    def _save_stage_weights(self, stage) -> None:
        if self.dist.is_main and self.config.log.keep_stage_checkpoints:
            save_weights(self.out_dir / f"stage{stage.index + 1}_{stage.name}.pt", self._payload(with_optimizer=False))

    def _validate(self, label: str) -> dict | None:
        if not self.dist.is_main:
            return None
        from .validation import ValidationSet, validate

        if self._val_set is None:
            self._val_set = ValidationSet(self.config.validation, self.dataset.size)
        scores = validate(self.model.depth, self.model.pose, self.model.flow, self._val_set, self.device)
        record = {"kind": "validation", "label": label, "stage": label, "iteration": self.iteration,
                  "time": round(self._elapsed(), 3), **scores}
        if self.config.log.previews:
            from .preview import write_preview

            write_preview(self.model.depth, self.model.flow, self._val_set, self.device,
                          self.out_dir / "previews", label, self.iteration)
        self.validation_records.append(record)
        self._log(record)
        return record

    # --- the loop -------------------------------------------------------------------------------
    def _batch(self, iteration: int, batch_size: int, supervised: bool = False) -> dict[str, torch.Tensor]:
        g = torch.Generator().manual_seed(_seed_for(self.config.seed, iteration, self.dist.rank, 1))
        dataset = self.warm_dataset if supervised else self.dataset
        indices = torch.randint(len(dataset), (batch_size,), generator=g)
        batch = dataset.batch(indices.tolist(), self.config.data.augment, g, targets=supervised)
        return {k: v.to(self.device, non_blocking=True) for k, v in batch.items()}

    def run(self) -> dict:
        """Train to the end of the schedule; returns ``{"iterations", "validation", "iter_per_s", ...}``."""
        cfg = self.config
        resumed = bool(self.validation_records) or (self.out_dir / CHECKPOINT_NAME).exists()
        self._prepare_outputs(resumed)
        bar = tqdm(total=cfg.total_iterations, initial=self.iteration, desc="vo-train", unit="it", file=sys.stderr,
                   disable=not self.progress, dynamic_ncols=True)
        run_start_iter, run_start_time = self.iteration, time.time()
        with _StopOnSigint(not self.dist.enabled) as stop:
            try:
                if not self.validation_records:
                    self._validate("untrained" if self.init_info is None else "initial")
                    run_start_time = time.time()
                self._stop_if(stop)
                while self.stage_index < len(cfg.stages):
                    stage = cfg.stage(self.stage_index)
                    bar.set_description(f"vo-train {stage.name}")
                    window: dict[str, list[float]] = {}
                    window_start = time.time()
                    while self.stage_iteration < stage.iterations:
                        record = self._step(stage)
                        for k, v in record.items():
                            window.setdefault(k, []).append(v)
                        self.iteration += 1
                        self.stage_iteration += 1
                        bar.update(1)
                        bar.set_postfix(loss=f"{record['total']:.4f}")
                        last = self.stage_iteration == stage.iterations
                        if self.stage_iteration % cfg.log.every == 0 or last:
                            n = len(window["total"])
                            line = {"kind": "train", "stage": stage.name, "stage_index": stage.index,
                                    "iteration": self.iteration, "stage_iteration": self.stage_iteration,
                                    "window": n}
                            line.update({k: float(sum(v) / n) for k, v in window.items()})
                            for name in TERM_NAMES:
                                line.setdefault(name, None)  # not computed in this stage (λ = 0 or switched off)
                            line.update({"lr": self.optimizer.param_groups[0]["lr"],
                                         "iter_per_s": n / max(time.time() - window_start, 1e-9),
                                         "time": round(self._elapsed(), 3)})
                            self._log(line)
                            window, window_start = {}, time.time()
                        if last:
                            break
                        if cfg.log.checkpoint_every and self.iteration % cfg.log.checkpoint_every == 0:
                            self._save()
                        if cfg.validation.every and self.iteration % cfg.validation.every == 0:
                            self._validate(f"{stage.name}@{self.iteration}")
                        self._stop_if(stop)
                    self._validate(stage.name)
                    self._save_stage_weights(stage)
                    self.stage_index += 1
                    self.stage_iteration = 0
                    self._save()
                    if self.stage_index < len(cfg.stages):
                        self._stop_if(stop, saved=True)
            finally:
                bar.close()
                if self._writer is not None:
                    self._writer.close()
                self.dist.close()
        done = self.iteration - run_start_iter
        return {"iterations": self.iteration, "validation": self.validation_records,
                "iter_per_s": done / max(time.time() - run_start_time, 1e-9),
                "checkpoint": str(self.out_dir / CHECKPOINT_NAME)}

    def _stop_if(self, stop: _StopOnSigint, saved: bool = False) -> None:
        """After Ctrl-C: save the state between two iterations and stop."""
        if stop.requested:
            if not saved:
                self._save()
            raise TrainingInterrupted(self.iteration, self.config.total_iterations, self.out_dir / CHECKPOINT_NAME)

    def _stage_weights(self, stage):
        """λ of this iteration: the stage's, ramped from the previous stage's over
        ``optim.weight_ramp_iterations`` (see :class:`jointgeo.config.OptimConfig`)."""
        ramp = stage.optim.weight_ramp_iterations
        if stage.index == 0 or ramp <= 0 or self.stage_iteration >= ramp:
            return stage.loss.weights
        previous = self.config.stage(stage.index - 1)
        if previous.supervised:  # a warm start's λ were not used: nothing to ramp from
            return stage.loss.weights
        before = previous.loss.weights
        a = (self.stage_iteration + 1) / ramp
        return dataclasses.replace(stage.loss.weights, **{
            name: (1 - a) * getattr(before, name) + a * getattr(stage.loss.weights, name) for name in TERM_NAMES})

    def _step(self, stage) -> dict[str, float]:
        cfg = self.config
        lr = learning_rate(stage.optim.lr, self.iteration, stage.optim.lr_milestones, stage.optim.lr_gamma)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        cv2.setRNGSeed(_seed_for(cfg.seed, self.iteration, self.dist.rank, 2) % (1 << 31))
        batch = self._batch(self.iteration, stage.optim.batch_size, supervised=stage.supervised)
        images = batch["images"].unbind(1)
        turned_next, rotation = None, None
        if not stage.supervised and stage.loss.rotation_equivariance_weight > 0:
            g_rot = torch.Generator().manual_seed(_seed_for(cfg.seed, self.iteration, self.dist.rank, 4))
            rotation = random_rotations(batch["K"].shape[0], stage.loss.rotation_aug_max_deg, g_rot).to(self.device)
            turned_next, valid = rotated_view(batch["net_images"][:, 2], batch["K"], rotation)
            if stage.loss.rotation_aug_crop:
                margins = valid_centre_crop(valid)
                stacked = torch.cat([batch["net_images"], turned_next[:, None]], dim=1)  # B×4×3×H×W
                turned_next, _ = centre_crop(stacked, batch["K"], *margins)
        pred = self.train_model(batch["net_images"], turned_next)
        pred.rotation_aug = rotation
        if stage.supervised:
            out = supervised_loss(pred, batch, stage.loss)
        else:
            g = torch.Generator().manual_seed(_seed_for(cfg.seed, self.iteration, self.dist.rank, 3))
            out = total_loss(images, batch["K"], pred, stage.loss, self._stage_weights(stage),
                             use_dynamic_mask=stage.loss.dynamic_mask, generator=g)
        if not torch.isfinite(out.total):
            raise FloatingPointError(f"non-finite total loss at iteration {self.iteration} "
                                     f"(terms: { {k: float(v) for k, v in out.terms.items()} })")
        self.optimizer.zero_grad(set_to_none=True)
        out.total.backward()
        if not stage.supervised and self.iteration < stage.optim.depth_frozen_iterations:
            for p in self.model.depth.parameters():  # Adam skips parameters without a gradient
                p.grad = None
        if stage.optim.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.model.parameters(), stage.optim.grad_clip)
        self.optimizer.step()
        record = {"total": float(out.total.detach())}
        record.update({k: float(v.detach()) for k, v in out.terms.items()})
        record.update({f"mask_{k}": v for k, v in out.stats.items() if not math.isnan(v)})
        return record


def _differing(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested mappings."""
    out = []
    for key in sorted(set(a) | set(b)):
        x, y = a.get(key), b.get(key)
        if isinstance(x, dict) and isinstance(y, dict):
            out += _differing(x, y, f"{prefix}{key}.")
        elif x != y:
            out.append(f"{prefix}{key}")
    return out


def _check_writable_folder(folder: Path) -> None:
    """``--out`` must be a folder this process can write: found now, not after the first stage."""
    if folder.exists() and not folder.is_dir():
        raise InputError(f"--out {folder} is a file, not a folder", "pass a folder for the run (it is created)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise InputError(f"--out {folder} cannot be written ({err.strerror or err})",
                         "choose a folder you may write, or fix its permissions") from None


def _machine(device: torch.device) -> dict:
    """Where the run trained (for the model card): platform, CPU cores, torch threads, device."""
    import platform

    info = {"platform": platform.platform(terse=True), "cpu_cores": os.cpu_count(),
            "torch_threads": torch.get_num_threads(), "device": str(device)}
    if device.type == "cuda":
        info["gpu"] = torch.cuda.get_device_name(device)
    return info


def _comparable(config_dict: dict) -> dict:
    """A config without ``root`` (the same YAML may be read from another folder on resume) and
    ``threads`` (a property of the machine)."""
    d = dict(config_dict)
    d.pop("root", None)
    d.pop("threads", None)
    return json.loads(json.dumps(d))
