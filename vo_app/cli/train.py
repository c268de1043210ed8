"""``vo-train``: the three-stage self-supervised training of the joint networks.

    vo-train --video clip.mp4 --fov 80 --init default --out runs/mine          # fine-tune, no YAML
    vo-train --video clip.mp4 --fov 80 --init v2 --out runs/mine               # ... v2, at its 416x128
    vo-train --images frames/ --calib K.txt --init default --out runs/mine
    vo-train --config configs/train/smoke.yaml --out runs/smoke
    vo-train --out runs/cpu_hour --resume                                       # the run's own config
    vo-train --config my_data.yaml --out runs/mine --init vo_app/weights/default.pt
    torchrun --nproc_per_node 4 -m vo_app.cli.train --config configs/train/paper.yaml --out runs/paper --device cuda

Without ``--config``, ``--video``/``--images`` train on that clip with the ``finetune`` preset (with
``--init``) or ``cpu_hour`` (from scratch), the clip's last ``--holdout`` frames held back for
validation and its depth/flow previews. Ctrl-C saves a checkpoint and prints the command that
resumes it (exit 130). Bad input prints ``vo-train: error: <problem — fix>`` and exits 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import sys
from pathlib import Path

import yaml

from vo_core.errors import EXIT_USER_ERROR, InputError, error_line

__all__ = ["main", "build_parser"]

PROG = "vo-train"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=None, metavar="FILE",
                   help="training YAML (configs/train/{base,paper,smoke,cpu_hour,finetune}.yaml) or a preset name; "
                        "default: the run's own with --resume, else a preset over --video/--images")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder: metrics.jsonl, checkpoint.pt, config.yaml")
    p.add_argument("--device", default=None, metavar="DEV",
                   help="cpu, cuda or cuda:N (default: cuda when available, else cpu)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    p.add_argument("--init", default=None, metavar="CKPT",
                   help="start from these weights: a checkpoint, or a shipped one: 'default' (v1, 208x64, "
                        "hybrid's) or 'v2' (416x128, learned's); a clip is then trained at its resolution")
    p.add_argument("--first-stage", default=None, metavar="NAME",
                   help="begin the schedule at this stage (e.g. joint, with --init of a stage-1 checkpoint)")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="CPU threads (overrides the config's threads; 0 = torch's default)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    d = p.add_argument_group("training data without a YAML (instead of --config)")
    x = d.add_mutually_exclusive_group()
    x.add_argument("--video", metavar="PATH", help="a video clip")
    x.add_argument("--images", metavar="DIR", help="a folder of frames sorted by name")
    d.add_argument("--calib", metavar="FILE", help="calibration (as vo-run --calib)")
    d.add_argument("--fov", type=float, metavar="DEG", help="horizontal field of view for an uncalibrated clip")
    d.add_argument("--gt", metavar="FILE", help="KITTI poses of --images (scores the held-back frames' poses)")
    d.add_argument("--stride", type=int, default=None, metavar="N", help="use every N-th frame")
    d.add_argument("--holdout", type=int, default=20, metavar="N",
                   help="frames at the clip's end held back for validation (default 20)")
    return p


def _init_path(init: str | None) -> str | Path | None:
    """``--init``: a checkpoint path, or the name of a shipped one ('default': v1, 'v2')."""
    from vo_app.frontends.network_runner import DEFAULT_WEIGHTS, ROADS_WEIGHTS  # the shipped weights

    return {"default": DEFAULT_WEIGHTS, "v2": ROADS_WEIGHTS}.get(init, init)


def _init_size(init) -> tuple[int, int] | None:
    """The input size ``(W, H)`` the ``--init`` checkpoint was trained at (None if it records none)."""
    from jointgeo.checkpoint import load_checkpoint

    path = Path(init)
    if not path.is_file():
        raise InputError(f"--init checkpoint not found: {path}", "pass a vo-train checkpoint, 'default' or 'v2'")
    size = (load_checkpoint(path).get("architecture") or {}).get("input_size")
    return (int(size[0]), int(size[1])) if size else None


def _clip_config(args, cwd: Path):
    """The no-YAML config: a preset with the clip's frames as data and its end as validation."""
    from jointgeo.config import TRAIN_CONFIG_DIR, TrainConfig, deep_merge, load_train_config

    if args.holdout < 3:
        raise InputError(f"--holdout {args.holdout} leaves no validation triplet", "hold back at least 3 frames")
    kind = "video" if args.video else "images"
    spec = {kind: str((cwd / (args.video or args.images)).resolve())}
    for key in ("calib", "gt"):
        if getattr(args, key):
            spec[key] = str((cwd / getattr(args, key)).resolve())
    if args.fov is not None:
        spec["fov"] = args.fov
    if args.stride is not None:
        spec["stride"] = args.stride
    preset = load_train_config(TRAIN_CONFIG_DIR / ("finetune.yaml" if args.init else "cpu_hour.yaml")).to_dict()
    val_sources = [s for s in preset["validation"]["sources"] if "synthetic" in s]
    data = deep_merge(preset, {"data": {"sources": [{**spec, "stop": -args.holdout}]},
                               "validation": {"sources": val_sources + [{**spec, "start": -args.holdout}]}})
    size = _init_size(_init_path(args.init)) if args.init else None
    if size is not None:  # fine-tune at the resolution the weights learnt at (v2: 416x128), not the preset's
        data["data"]["width"], data["data"]["height"] = size
    data.pop("root", None)
    return TrainConfig.from_dict(data, root=str(cwd))


def _run_config(out: Path):
    from jointgeo.config import TrainConfig

    path = out / "config.yaml"
    if not path.is_file():
        raise InputError(f"--resume without --config: no config.yaml in {out}",
                         "pass --config, or --out the folder of the run to resume")
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise InputError(f"cannot read {path} ({type(err).__name__})", "pass the run's --config") from None
    return TrainConfig.from_stored(data, root=data.get("root", "."))


def _resume_command(args) -> str:
    cmd = [PROG, "--out", args.out, "--resume"]  # the run's config.yaml holds its config
    if args.device is not None:
        cmd += ["--device", args.device]
    if args.threads is not None:
        cmd += ["--threads", str(args.threads)]
    return shlex.join(cmd)


def _config(args):
    from jointgeo.config import load_train_config

    clip = args.video or args.images
    if args.config is not None:
        if clip:
            raise InputError("--config and --video/--images were both given",
                             "put the clip in the YAML's data.sources, or drop --config")
        return load_train_config(args.config)
    if args.resume:
        if clip:
            raise InputError("--resume continues the run's own data", "drop --video/--images")
        return _run_config(Path(args.out))
    if not clip:
        raise InputError("no training data given", "pass --config FILE, or --video CLIP / --images DIR")
    return _clip_config(args, Path.cwd())


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from jointgeo.device import resolve_device
        from jointgeo.train import Trainer, TrainingInterrupted

        device = resolve_device(args.device or "auto")
        config = _config(args)
        if args.threads is not None:
            if args.threads < 0:
                raise InputError(f"--threads {args.threads} is negative", "give 0 (default) or a thread count")
            config = dataclasses.replace(config, threads=args.threads)
        init = _init_path(args.init)
        trainer = Trainer(config, args.out, device=device, resume=args.resume, progress=not args.no_progress,
                          init=init, first_stage=args.first_stage)
        for name, size in trainer.removed_temporaries:
            print(f"{PROG}: removed {name} ({size / 1e6:.0f} MB), left by a save that was killed", file=sys.stderr)
        summary = trainer.run()
    except (InputError, PermissionError) as err:  # PermissionError: a file opened without a check of its own
        print(error_line(PROG, err), file=sys.stderr)
        return EXIT_USER_ERROR
    except TrainingInterrupted as stop:
        print(f"{PROG}: {stop}\nresume with: {_resume_command(args)}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        saved = Path(args.out) / "checkpoint.pt"
        hint = f"; resume its last checkpoint with: {_resume_command(args)}" if saved.is_file() else ""
        print(f"\n{PROG}: interrupted before a checkpoint could be saved{hint}", file=sys.stderr)
        return 130
    if int(os.environ.get("RANK", "0")) != 0:
        return 0  # under torchrun only rank 0 reports (it alone validates and saves)
    last = summary["validation"][-1] if summary["validation"] else {}
    print(json.dumps({"iterations": summary["iterations"], "iter_per_s": round(summary["iter_per_s"], 4),
                      "checkpoint": summary["checkpoint"],
                      "validation": {k: last.get(k) for k in ("depth_abs_rel", "flow_epe_all", "ate3_mean")}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
