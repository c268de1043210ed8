"""DepthNet and FlowNet's decoder with int8 convolutions under ONNX Runtime (``engine: onnx-int8``).

Why: at v2's 416×128 DepthNet bounds ``learned``, and FlowNet's decoder bounds ``hybrid``
(``benchmarks/bench_frontends.py``). On this AMD EPYC (AVX-512 VNNI), one thread, ONNX Runtime's static
int8 convolutions ran v2's DepthNet in 39.6 ms against 61.9 ms in fp32, and v1's FlowNet decoder (both
directions of a 208×64 pair) in 13.8 ms against 32.3 ms in torch (29.9 in ONNX Runtime fp32).

The recipe (each part measured on frames neither the networks nor the calibration saw, KITTI 03
701-800 and KITTI 01):

* static quantisation, QDQ, weights int8 per output channel, activations uint8 with their MinMax
  range over calibration frames;
* DepthNet: the encoder and the decoder's two coarsest stages; the decoder convolutions whose output
  is H/4 or finer stay fp32 (:func:`fp32_convolutions`): each stage concatenates the disparity of the
  one below with its features, and one uint8 scale for that concatenation crushed the disparity
  channel (everything int8: 28 ms, but 8.7 % off per pixel, 23 % in scale). Kept so, the depth is
  0.9 % off per pixel and the per-frame scale 0.2 % apart, which the trajectory does not see;
* FlowNet: the whole decoder (estimators, cost-volume inputs, context network) in int8; the flow is
  0.06-0.11 px from fp32's at 208×64 (flows of 3-5 px), a guess that hybrid's Lucas-Kanade refines;
  the feature pyramid stays in torch (each frame's is reused by the next pair);
* the calibration ranges are a small JSON beside the weights (``<weights stem>.int8.json``), measured
  once on real frames the weights were trained on (:func:`calibrate_graph`, ``python -m
  vo_app.cli.calibrate_int8``): depth ranges from the synthetic drive alone put the depth 2.2 % off.

The quantised graphs are made from the fp32 exports (:mod:`.onnx_engine`) and the ranges at first
use, in a second or two, and cached beside them.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path

import numpy as np

from vo_core.atomic import atomic_write_text
from vo_core.errors import InputError

__all__ = ["RANGES_SUFFIX", "GRAPHS", "ranges_path", "read_ranges", "calibrate_graph", "ranges_file",
           "quantized_depth_bytes", "quantized_flow_decoder_bytes", "fp32_convolutions", "ranges_fit"]

#: The ranges file of ``weights.pt`` is ``weights`` + this.
RANGES_SUFFIX = ".int8.json"
FORMAT = "monovo-int8-ranges/2"
#: The graphs a ranges file covers.
GRAPHS = ("depth", "flow_decoder")
#: Decoder convolutions whose output height is at least ``H / FP32_FROM`` stay in fp32.
FP32_FROM = 4


def ranges_path(weights: Path) -> Path:
    """Where the int8 calibration ranges of checkpoint ``weights`` live."""
    weights = Path(weights)
    return weights.with_name(weights.stem + RANGES_SUFFIX)


def read_ranges(path: Path) -> dict:
    """The ranges file's content; a missing or foreign file is a one-line InputError."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no int8 calibration ranges at {path}",
                         "make them with python -m vo_app.cli.calibrate_int8 --weights W <frames>, or use engine: onnx")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise InputError(f"{path} is not a ranges file ({type(err).__name__})",
                         "make it again with python -m vo_app.cli.calibrate_int8") from None
    if data.get("format") != FORMAT:
        raise InputError(f"{path} is not a monovo int8 ranges file (format {data.get('format')!r})",
                         "make it again with python -m vo_app.cli.calibrate_int8")
    return data


def ranges_fit(data: dict, weights_sha256: str, input_size: tuple[int, int]) -> str | None:
    """Why ranges ``data`` do not fit these weights at this input size (None: they fit)."""
    if data.get("weights_sha256") != weights_sha256:
        return "they were measured for other weights"
    if tuple(data.get("input_size", ())) != tuple(input_size):
        W, H = data.get("input_size", ("?", "?"))
        return f"they were measured at {W}x{H}, the networks run at {input_size[0]}x{input_size[1]}"
    return None


def _prepared(fp32_bytes: bytes):
    """The fp32 graph after ONNX Runtime's pre-processing (shape inference, folding): what both the
    calibration and the quantisation read, so that their tensor names agree."""
    import onnx
    from onnxruntime.quantization.shape_inference import quant_pre_process

    with tempfile.TemporaryDirectory(prefix="monovo-int8-") as tmp:
        src, dst = Path(tmp) / "fp32.onnx", Path(tmp) / "prepared.onnx"
        src.write_bytes(fp32_bytes)
        quant_pre_process(str(src), str(dst))
        return onnx.load(str(dst))


def fp32_convolutions(model, height: int) -> list[str]:
    """The names of the decoder convolutions kept in fp32: those in the decoder's scope (the exporter's
    ``pkg.torch.onnx.name_scopes``) whose output is at least ``height / FP32_FROM`` rows high."""
    from onnx import shape_inference

    inferred = shape_inference.infer_shapes(model)
    rows = {v.name: v.type.tensor_type.shape.dim[2].dim_value
            for v in list(inferred.graph.value_info) + list(inferred.graph.output)
            if len(v.type.tensor_type.shape.dim) == 4}
    keep = []
    for node in model.graph.node:
        if node.op_type != "Conv":
            continue
        scopes = next((p.value for p in node.metadata_props if p.key == "pkg.torch.onnx.name_scopes"), "")
        if ".decoder" in scopes and rows.get(node.output[0], 0) * FP32_FROM >= height:
            keep.append(node.name)
    if not keep:
        raise InputError("the DepthNet graph names no decoder convolutions (an exporter other than torch's dynamo one?)",
                         "use engine: onnx")
    return keep


def calibrate_graph(fp32_bytes: bytes, feeds: list[list[np.ndarray]]) -> dict:
    """The MinMax range of every tensor of an fp32 graph over ``feeds`` (each the graph's inputs in
    order, float32 arrays as the runner feeds them): ``{tensor: [lowest, highest]}``."""
    from onnxruntime.quantization import CalibrationDataReader, CalibrationMethod, create_calibrator

    if not feeds:
        raise InputError("no frames to calibrate on", "give a source with frames (see --every / --max-frames)")
    model = _prepared(fp32_bytes)
    names = [i.name for i in model.graph.input]

    class Feeds(CalibrationDataReader):
        def __init__(self):
            self._it = iter(feeds)

        def get_next(self):
            arrays = next(self._it, None)
            return None if arrays is None else dict(zip(names, arrays))

    with tempfile.TemporaryDirectory(prefix="monovo-int8-") as tmp:
        path = Path(tmp) / "prepared.onnx"
        path.write_bytes(model.SerializeToString())
        calibrator = create_calibrator(str(path), ["Conv"], augmented_model_path=str(Path(tmp) / "augmented.onnx"),
                                       calibrate_method=CalibrationMethod.MinMax)
        calibrator.collect_data(Feeds())
        tensors = calibrator.compute_data()
    # Each bound is one value (per-tensor activations), stored as ORT gives it (shape () or (1,)).
    return {k: [np.asarray(v.range_value[0]).tolist(), np.asarray(v.range_value[1]).tolist()]
            for k, v in tensors.data.items()}


def ranges_file(graphs: dict[str, dict], weights_sha256: str, input_size: tuple[int, int], source: dict) -> dict:
    """A ranges file's content: ``graphs`` maps names of :data:`GRAPHS` to :func:`calibrate_graph` results."""
    unknown = set(graphs) - set(GRAPHS)
    if unknown:
        raise ValueError(f"unknown graphs {sorted(unknown)}")
    return {"format": FORMAT, "weights_sha256": weights_sha256, "input_size": list(input_size),
            "source": source, "method": "MinMax", "graphs": graphs}


def quantized_depth_bytes(fp32_bytes: bytes, data: dict) -> bytes:
    """The int8 DepthNet graph made from its fp32 export and a ranges file's ``data``."""
    model = _prepared(fp32_bytes)
    return _quantized(model, _graph_ranges(data, "depth"), fp32_convolutions(model, int(data["input_size"][1])),
                      "DepthNet")


def quantized_flow_decoder_bytes(fp32_bytes: bytes, data: dict) -> bytes:
    """The int8 FlowNet decoder graph made from its fp32 export and a ranges file's ``data``."""
    return _quantized(_prepared(fp32_bytes), _graph_ranges(data, "flow_decoder"), [], "FlowNet decoder")


def _graph_ranges(data: dict, graph: str) -> dict:
    ranges = data.get("graphs", {}).get(graph)
    if ranges is None:
        raise InputError(f"the int8 ranges file has no {graph} ranges",
                         "make it again with python -m vo_app.cli.calibrate_int8, or use engine: onnx")
    return ranges


def _quantized(model, ranges: dict, keep: list[str], what: str) -> bytes:
    """``model`` with its convolutions but ``keep`` in int8, from ``ranges``."""
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.calibrate import TensorsData, save_tensors_data

    missing = [t for n in model.graph.node if n.op_type == "Conv" and n.name not in keep
               for t in (n.input[0], n.output[0]) if t not in ranges]
    if missing:
        raise InputError(f"the int8 ranges do not cover this {what} graph ({len(missing)} convolution tensors unknown, "
                         "the graph was exported by another torch or monovo version?)",
                         "make them again with python -m vo_app.cli.calibrate_int8, or use engine: onnx")
    tensors = TensorsData(CalibrationMethod.MinMax, {k: (np.asarray(lo, np.float32), np.asarray(hi, np.float32))
                                                     for k, (lo, hi) in ranges.items()})
    with tempfile.TemporaryDirectory(prefix="monovo-int8-") as tmp:
        src, dst, cache = Path(tmp) / "prepared.onnx", Path(tmp) / "int8.onnx", Path(tmp) / "ranges.json"
        src.write_bytes(model.SerializeToString())
        save_tensors_data(tensors, cache)
        quantize_static(str(src), str(dst), calibration_data_reader=None, calibration_cache_path=str(cache),
                        quant_format=QuantFormat.QDQ, per_channel=True, activation_type=QuantType.QUInt8,
                        weight_type=QuantType.QInt8, op_types_to_quantize=["Conv"], nodes_to_exclude=keep,
                        calibrate_method=CalibrationMethod.MinMax)
        return dst.read_bytes()


def ranges_digest(data: dict, graph: str) -> str:
    """Names one graph's ranges in the graph cache."""
    return hashlib.sha256(json.dumps(_graph_ranges(data, graph), sort_keys=True).encode()).hexdigest()[:12]


def write_ranges(path: Path, data: dict) -> None:
    atomic_write_text(Path(path), json.dumps(data, indent=1, sort_keys=True) + "\n")
