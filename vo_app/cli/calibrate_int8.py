"""Measure the int8 calibration ranges of a checkpoint's DepthNet and FlowNet decoder (what ``engine: onnx-int8`` runs from).

    python -m vo_app.cli.calibrate_int8 --weights vo_app/weights/v2_416x128.pt \\
        --video ../shared/data/kitti03_f301-800_video/kitti03_f301-800.mp4 \\
        --calib ../shared/data/kitti03_f301-800_video/K.txt --max-frames 400 --every 20 --data-root ../shared/data

Reads the frames (any input ``vo-run`` reads) and, at every ``--every``-th frame, feeds that frame
through DepthNet's fp32 ONNX graph and the pair (that frame, the next) through FlowNet's decoder, at
the checkpoint's input size; writes the MinMax range of each tensor beside the weights
(``<weights stem>.int8.json``, :mod:`vo_app.frontends.onnx_int8`). Calibrate on frames the weights
were trained on, from the roads they will run on; keep the frames that score them out.
Bad input prints ``calibrate_int8: error: <problem — fix>`` and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vo_core.errors import EXIT_USER_ERROR, InputError, error_line
from vo_core.sources import add_source_arguments, source_from_args

PROG = "calibrate_int8"
#: The input flags recorded (portably) in the ranges file.
RECORDED = ("video", "images", "kitti", "kitti_raw", "euroc", "tum", "seq", "calib", "fov", "stride", "max_frames",
            "resize")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--weights", required=True, help="vo-train checkpoint (.pt)")
    parser.add_argument("--every", type=int, default=20,
                        help="calibrate on every N-th frame (and its successor, for the flow); default 20")
    parser.add_argument("--out", help="ranges file (default: beside the weights, <stem>.int8.json)")
    parser.add_argument("--data-root", help="recorded as <data root>/... in the file where the frames lie under it")
    add_source_arguments(parser)
    return parser


def calibrate_int8(weights: Path, source, every: int = 20, out: Path | None = None, data_root: Path | None = None,
                   source_args: dict | None = None) -> Path:
    """Measure and write the ranges of ``weights`` over the frames of ``source``; returns the file."""
    import torch

    from jointgeo.checkpoint import load_networks
    from jointgeo.model_card import portable
    from vo_app.frontends.network_runner import checkpoint_input_size, image_to_tensor
    from vo_app.frontends.onnx_engine import (depth_graph, file_sha256, flow_decoder_feed, flow_decoder_graph,
                                              input_array, onnx_available)
    from vo_app.frontends.onnx_int8 import calibrate_graph, ranges_file, ranges_path, write_ranges

    if not onnx_available():
        raise InputError("calibration runs the networks in ONNX Runtime, which is not installed", "pip install onnxruntime")
    if every < 1:
        raise InputError(f"--every {every} is not a positive frame count", "give e.g. --every 20")
    weights = Path(weights)
    if not weights.is_file():
        raise InputError(f"checkpoint not found: {weights}", "check the --weights path")
    cpu = torch.device("cpu")
    depth_net, _, flow_net, metadata = load_networks(weights, cpu)
    depth_net, flow_net = depth_net.eval(), flow_net.eval()
    size = checkpoint_input_size(metadata, weights)
    key = file_sha256(weights)

    depth_feeds, flow_feeds, waiting = [], [], None
    with torch.inference_mode():
        for k, frame in enumerate(source):
            if waiting is None and k % every != 0:
                continue
            image = image_to_tensor(frame.image, size, cpu)
            if waiting is None:
                depth_feeds.append([input_array(image)])
                waiting = image
                continue
            # The decoder's inputs as the runner gives them: both directions of (frame k, frame k + 1).
            pyramid = flow_net.features(torch.cat([waiting, image]))
            flow_feeds.append(flow_decoder_feed([p[:1] for p in pyramid], [p[1:] for p in pyramid]))
            waiting = None
            if len(depth_feeds) % 10 == 0:
                print(f"{PROG}: read {len(depth_feeds)} frames", file=sys.stderr, flush=True)
    if not flow_feeds:
        raise InputError("the source gave fewer than two frames to calibrate on", "give a longer source (--max-frames)")
    described = portable({k: str(Path(v).resolve()) if isinstance(v, str) and Path(v).exists() else v
                          for k, v in (source_args or {}).items() if v is not None}, data_root)
    graphs = {"depth": calibrate_graph(depth_graph(depth_net, size, key), depth_feeds),
              "flow_decoder": calibrate_graph(flow_decoder_graph(flow_net, size, key), flow_feeds)}
    data = ranges_file(graphs, key, size, {"input": described, "every": every, "depth_frames": len(depth_feeds),
                                           "flow_pairs": len(flow_feeds), "source": source.name})
    path = Path(out) if out is not None else ranges_path(weights)
    write_ranges(path, data)
    return path


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        source = source_from_args(args)
        given = {k: getattr(args, k, None) for k in RECORDED}
        path = calibrate_int8(Path(args.weights), source, args.every, args.out, args.data_root, given)
    except InputError as err:
        print(error_line(PROG, err), file=sys.stderr)
        return EXIT_USER_ERROR
    print(f"{PROG}: wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
