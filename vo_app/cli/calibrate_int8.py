"""Measure DepthNet's int8 calibration ranges for a checkpoint (what ``engine: onnx-int8`` runs from).

    python -m vo_app.cli.calibrate_int8 --weights vo_app/weights/v2_416x128.pt \\
        --video ../shared/data/kitti03_f301-800_video/kitti03_f301-800.mp4 --stride 20 --max-frames 20 \\
        --data-root ../shared/data

Feeds the frames (any input ``vo-run`` reads) through DepthNet's fp32 ONNX graph at the checkpoint's
input size and writes the MinMax range of each tensor beside the weights
(``<weights stem>.depth-int8.json``, :mod:`vo_app.frontends.onnx_int8`). Calibrate on frames the
weights were trained on, from the roads they will run on; keep the frames that score them out.
Bad input prints ``calibrate_int8: error: <problem — fix>`` and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vo_core.errors import EXIT_USER_ERROR, InputError, error_line
from vo_core.sources import add_source_arguments, source_from_args

PROG = "calibrate_int8"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--weights", required=True, help="vo-train checkpoint (.pt)")
    parser.add_argument("--out", help="ranges file (default: beside the weights, <stem>.depth-int8.json)")
    parser.add_argument("--data-root", help="recorded as <data root>/... in the file where the frames lie under it")
    add_source_arguments(parser)
    return parser


def calibrate_int8(weights: Path, source, out: Path | None = None, data_root: Path | None = None,
                   source_args: dict | None = None) -> Path:
    """Measure and write the ranges of ``weights`` over the frames of ``source``; returns the file."""
    import torch

    from jointgeo.checkpoint import load_networks
    from jointgeo.model_card import portable
    from vo_app.frontends.network_runner import checkpoint_input_size, image_to_tensor
    from vo_app.frontends.onnx_engine import depth_graph, file_sha256, onnx_available
    from vo_app.frontends.onnx_int8 import calibrate, ranges_path, write_ranges

    if not onnx_available():
        raise InputError("calibration runs DepthNet in ONNX Runtime, which is not installed", "pip install onnxruntime")
    weights = Path(weights)
    if not weights.is_file():
        raise InputError(f"checkpoint not found: {weights}", "check the --weights path")
    depth_net, _, _, metadata = load_networks(weights, torch.device("cpu"))
    size = checkpoint_input_size(metadata, weights)
    key = file_sha256(weights)
    images = []
    for frame in source:
        images.append(image_to_tensor(frame.image, size, torch.device("cpu")).contiguous().numpy())
        if len(images) % 10 == 0:
            print(f"{PROG}: read {len(images)} frames", file=sys.stderr, flush=True)
    described = portable({k: str(Path(v).resolve()) if isinstance(v, str) and Path(v).exists() else v
                          for k, v in (source_args or {}).items() if v is not None}, data_root)
    data = calibrate(depth_graph(depth_net.eval(), size, key), images, key, size,
                     {"input": described, "frames": len(images), "source": source.name})
    path = Path(out) if out is not None else ranges_path(weights)
    write_ranges(path, data)
    return path


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        source = source_from_args(args)
        given = {k: getattr(args, k, None) for k in ("video", "images", "kitti", "kitti_raw", "euroc", "tum",
                                                       "seq", "calib", "fov", "stride", "max_frames", "resize")}
        path = calibrate_int8(Path(args.weights), source, args.out, args.data_root, given)
    except InputError as err:
        print(error_line(PROG, err), file=sys.stderr)
        return EXIT_USER_ERROR
    print(f"{PROG}: wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
