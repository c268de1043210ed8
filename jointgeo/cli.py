"""``vo-train``: the three-stage self-supervised training of the joint networks.

    vo-train --config configs/train/smoke.yaml --out runs/smoke
    vo-train --config configs/train/cpu_hour.yaml --out runs/cpu_hour --resume
    vo-train --config my_data.yaml --out runs/mine --init vo_app/weights/default.pt   # fine-tune
    torchrun --nproc_per_node 4 -m jointgeo.cli --config configs/train/paper.yaml --out runs/paper --device cuda

Bad input (missing config, unknown key, no data) prints ``error: <problem — fix>`` and exits 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

from vo_app.errors import InputError

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vo-train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True, metavar="FILE",
                   help="training YAML (configs/train/{base,paper,smoke,cpu_hour}.yaml) or a preset name")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder: metrics.jsonl, checkpoint.pt, config.yaml")
    p.add_argument("--device", choices=("cpu", "cuda"), default=None,
                   help="default: cuda when available, else cpu")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    p.add_argument("--init", default=None, metavar="CKPT",
                   help="start from these weights (e.g. vo_app/weights/default.pt to fine-tune on your data)")
    p.add_argument("--first-stage", default=None, metavar="NAME",
                   help="begin the schedule at this stage (e.g. joint, with --init of a stage-1 checkpoint)")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="CPU threads (overrides the config's threads; 0 = torch's default)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        import torch

        from .config import load_train_config
        from .train import Trainer

        device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
        config = load_train_config(args.config)
        if args.threads is not None:
            if args.threads < 0:
                raise InputError(f"--threads {args.threads} is negative", "give 0 (default) or a thread count")
            config = dataclasses.replace(config, threads=args.threads)
        summary = Trainer(config, args.out, device=device, resume=args.resume,
                          progress=not args.no_progress, init=args.init, first_stage=args.first_stage).run()
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return InputError.exit_code
    if int(os.environ.get("RANK", "0")) != 0:
        return 0  # under torchrun only rank 0 reports (it alone validates and saves)
    last = summary["validation"][-1] if summary["validation"] else {}
    print(json.dumps({"iterations": summary["iterations"], "iter_per_s": round(summary["iter_per_s"], 4),
                      "checkpoint": summary["checkpoint"],
                      "validation": {k: last.get(k) for k in ("depth_abs_rel", "flow_epe_all", "ate3_mean")}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
