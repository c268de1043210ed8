"""Ship a trained checkpoint: the half-precision weights and the model card beside them.

    python -m jointgeo.model_card --checkpoint runs/cpu_hour/stage1_independent.pt \\
        --out vo_app/weights [--comparison runs/comparison/results.csv]

writes ``OUT/default.pt`` (float16, as :func:`jointgeo.checkpoint.export_half`; ``--name``) and ``OUT/MODEL_CARD.md``
(:func:`card_paths`): the data the networks were trained on, the iterations of each stage, the config, the training time and
machine, the validation log of the run, and the metrics measured on data the run never saw —
scored with :func:`jointgeo.validation.validate` (depth AbsRel, flow EPE, 3-frame snippet ATE) for
the trained networks *and* for untrained ones of the same architecture, so the card says what the
training bought; and the real-frame scores of :func:`jointgeo.validation.real_scores` (depth slope
on the held-back KITTI 03 frames, LiDAR AbsRel, PoseNet's rotation), next to ``--baseline``'s (the
weights this export replaces) on the same frames. ``--comparison`` adds the ``learned``/``hybrid``
rows of a ``vo-eval`` suite.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

import torch
import yaml

from vo_core.atomic import atomic_write_text
from vo_core.errors import EXIT_USER_ERROR, InputError, error_line

from .checkpoint import load_checkpoint, load_networks, save_weights
from .config import ValidationConfig
from .factory import build_networks
from .validation import REAL_SETS, ValidationSet, real_scores, validate

__all__ = ["UNSEEN_SETS", "card_paths", "lineage", "real_frame_scores", "unseen_metrics", "render_model_card", "portable", "main"]

#: Held-out evaluation sets of the shipped model (never in a training config of this project):
#: a synthetic drive of another seed (GT depth, flow, poses) and the real KITTI 01 frames (GT poses).
UNSEEN_SETS: dict[str, dict] = {
    "synthetic seed 2024 (60 frames)": {"sources": [{"synthetic": {"seed": 2024, "num_frames": 60}}],
                                         "max_triplets": 40},
    "KITTI 01 frames 0-50": {"sources": [{"images": "kitti01_f000-050_gray",
                                          "calib": "kitti01_f000-050_gray/calib_P0P1.txt",
                                          "gt": "kitti01_f000-050_gray/poses.txt"}],
                             "max_triplets": 40, "needs_data_root": True},
}

_METRICS = (("depth_abs_rel", "depth AbsRel"), ("depth_a1", "depth δ<1.25"),
            ("flow_epe_all", "flow EPE all (px)"), ("flow_epe_noc", "flow EPE noc (px)"),
            ("ate3_mean", "snippet ATE-3 (m)"), ("pose_t_cos", "translation direction cos"))


def _resolve(spec: dict, data_root: Path | None) -> dict:
    out = {}
    for key, value in spec.items():
        if key in ("images", "calib", "gt") and data_root is not None:
            value = str(data_root / value)
        out[key] = value
    return out


def unseen_metrics(checkpoint: str | Path, data_root: str | Path | None = None,
                   sets: dict[str, dict] | None = None, device: str = "cpu") -> dict[str, dict]:
    """``{set name: {"trained": scores, "untrained": scores, "triplets": n}}`` of a checkpoint.

    Scores are :func:`jointgeo.validation.validate`'s at the checkpoint's input size; the untrained
    networks are built from the same architecture with seed 0. A set whose files need ``data_root``
    is skipped (and says so) when no data root is given or its files are missing.
    """
    depth, pose, flow, meta = load_networks(checkpoint, device)
    W, H = meta["architecture"]["input_size"]
    torch.manual_seed(0)
    fresh = build_networks(meta["architecture"]["model"])
    fresh = [fresh[k].to(device).eval() for k in ("depth", "pose", "flow")]
    root = Path(data_root) if data_root is not None else None
    results: dict[str, dict] = {}
    for name, spec in (sets or UNSEEN_SETS).items():
        spec = dict(spec)
        needs_root = spec.pop("needs_data_root", False)
        if needs_root and (root is None or not root.is_dir()):
            results[name] = {"skipped": "no --data-root folder given or found"}
            continue
        sources = tuple(_resolve(s, root) for s in spec.pop("sources"))
        val_set = ValidationSet(ValidationConfig(sources=sources, **spec), (W, H))
        results[name] = {"trained": validate(depth, pose, flow, val_set, device),
                         "untrained": validate(*fresh, val_set, device), "triplets": len(val_set)}
    return results


#: The real-frame scores of the card: (group in real_scores' dict, key, label, the issue's target).
_REAL_ROWS = (
    ("kitti03_held_back", "depth_slope", "KITTI 03 video, last 100 frames: depth log-log slope against "
                                         "GT-pose triangulation (1 = right up to scale)", "≥ 0.9"),
    ("kitti03_held_back", "depth_si_log", "… depth scale-invariant log error", ""),
    ("kitti03_held_back", "pose_rot_err_deg", "… PoseNet rotation error [deg/frame]", ""),
    ("kitti03_held_back", "pose_yaw_gain", "… PoseNet yaw gain (1 = reads every turn as it is, 0 = as straight)", ""),
    ("kitti03_held_back", "pose_t_cos", "… PoseNet translation direction cos", ""),
    ("lidar", "lidar_abs_rel", "KITTI object LiDAR frames: depth AbsRel (Eigen crop, median scaling, 80 m)", "≤ 0.20"),
    ("lidar", "lidar_a1", "… depth δ<1.25", ""),
    ("lidar", "lidar_slope", "… depth log-log slope", ""),
)


def real_frame_scores(weights: str | Path, data_root: str | Path, baseline: str | Path | None = None) -> dict:
    """``{"weights": real_scores, "baseline": real_scores or None}`` on the same frames (read once),
    or ``{"skipped": why}`` when the data root lacks the real sets."""
    missing = [name for name in REAL_SETS.values() if not (Path(data_root) / name).is_dir()]
    if missing:
        return {"skipped": f"no {', '.join(missing)} under the data root"}
    cache: dict = {}
    return {"weights": real_scores(weights, data_root, cache=cache),
            "baseline": real_scores(baseline, data_root, cache=cache) if baseline is not None else None}


def _source_name(src: dict) -> str:
    """A training source in a few words: the file or folder it read, or the synthetic seed."""
    if src.get("source") == "synthetic":
        return f"synthetic seed {src.get('seed')}"
    where = src.get("path") or src.get("folder") or "?"
    name = Path(str(where)).parent.name if Path(str(where)).name in ("image_0", "image_2") else Path(str(where)).name
    return f"{name} ({src.get('frames_used', '?')} frames)"


def lineage(ckpt: dict[str, Any], source: str | Path) -> list[dict]:
    """The chain of runs behind a checkpoint, newest first: each ``{"path", "iterations", "minutes",
    "input_size", "data"}``, following each run's ``--init`` while its file is on this machine (a run
    that continued another's weights owes its figures to the whole chain, not to its own iterations)."""
    chain, path, seen = [], str(source), set()
    while ckpt is not None and path not in seen:
        seen.add(path)
        chain.append({"path": path, "iterations": int(ckpt.get("iteration", 0)),
                      "minutes": float(ckpt.get("elapsed_s", 0.0)) / 60,
                      "input_size": (ckpt.get("architecture") or {}).get("input_size"),
                      "data": [_source_name(s) for s in (ckpt.get("data") or {}).get("sources") or []]})
        path = (ckpt.get("init") or {}).get("path")
        ckpt = load_checkpoint(path) if path and Path(path).is_file() else None
        if path and ckpt is None:
            chain.append({"path": path, "iterations": None, "minutes": None, "input_size": None, "data": []})
    return chain


def card_paths(folder: str | Path, weights_name: str) -> tuple[Path, Path]:
    """The model card and the metrics JSON beside ``folder/weights_name``: ``MODEL_CARD.md`` and
    ``unseen_metrics.json`` for ``default.pt``, ``MODEL_CARD_<stem>.md`` and ``unseen_metrics_<stem>.json``
    for any other (several shipped checkpoints share the folder)."""
    folder, stem = Path(folder), Path(weights_name).stem
    suffix = "" if stem == "default" else f"_{stem}"
    return folder / f"MODEL_CARD{suffix}.md", folder / f"unseen_metrics{suffix}.json"


def _fmt(value, missing: str = "–") -> str:
    """A metric to 3 decimals (a number, or a number read from a CSV cell); ``missing`` otherwise."""
    try:
        return f"{float(value):.3f}"
    except (TypeError, ValueError):
        return value or missing


def _comparison_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [r for r in rows if str(r.get("method", "")).split("+")[0] in ("learned", "hybrid")]


def portable(value: Any, data_root: str | Path | None = None, base: str | Path | None = None) -> Any:
    """``value`` (nested) with every absolute path made machine-independent: ``<data root>/REL``
    under ``data_root``, ``REL`` under ``base`` (default: the working folder), else ``…/NAME``.
    A card is read on other machines; the folder layout of the one that trained is noise there."""
    if isinstance(value, dict):
        return {k: portable(v, data_root, base) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [portable(v, data_root, base) for v in value]
    if not isinstance(value, str) or not Path(value).is_absolute():
        return value
    path = Path(value).resolve()
    for prefix, folder in (("<data root>/", data_root), ("", base if base is not None else Path.cwd())):
        if folder is not None:
            try:
                return prefix + path.relative_to(Path(folder).resolve()).as_posix()
            except ValueError:
                pass
    return f"…/{path.name}"


def render_model_card(ckpt: dict[str, Any], weights_name: str, size_bytes: int, unseen: dict[str, dict],
                      comparison: list[dict] | None = None, source: str = "", note: str = "",
                      data_root: str | Path | None = None, real: dict | None = None,
                      baseline_label: str = "baseline", default_for: str = "learned|hybrid",
                      chain: list[dict] | None = None) -> str:
    """The model card (Markdown) of a checkpoint dict (``load_checkpoint``'s) and its unseen scores;
    ``real``: :func:`real_frame_scores`' dict; ``chain``: :func:`lineage`'s. Paths are written relative to
    ``data_root`` (see :func:`portable`)."""
    source = portable(source, data_root)
    cfg = ckpt.get("config") or {}
    arch = ckpt.get("architecture") or {}
    stage = ckpt.get("stage") or {}
    machine = ckpt.get("machine") or {}
    W, H = arch.get("input_size", ["?", "?"])
    stages = cfg.get("stages") or []
    done_index = int(stage.get("index", len(stages)))
    lines = [f"# Model card: `{weights_name}`", "",
             f"The default weights of `vo-run --frontend {default_for}` (DepthNet, PoseNet with attention, "
             "FlowNet), trained self-supervised with `vo-train` (jointgeo). Written by "
             "`python -m jointgeo.model_card`; every number below was measured, none is copied.", "",
             "## What it is", "",
             f"- Architecture: model preset `{(cfg.get('model') or {}).get('preset', '?')}` "
             f"({json.dumps(arch.get('model', {}), sort_keys=True)})",
             f"- Input resolution: {W}×{H} (the front ends resize frames to it and rescale K)",
             f"- Stored as {arch.get('dtype', 'float32')}, {size_bytes / 1e6:.1f} MB; loaded as float32",
             f"- Trained from: `{source}`" if source else "- Trained from: (unknown file)",
             "", "## Training", ""]
    init = ckpt.get("init") or {}
    if init.get("path"):  # the run continued another's weights: its card's figures are not from scratch
        lines.append(f"- Initialised from: `{portable(init['path'], data_root)}` (after its "
                     f"{init.get('iteration', '?')} iterations)")
    chained = chain is not None and len(chain) > 1  # a run that continued others' weights
    total_its = sum(r["iterations"] or 0 for r in chain or [])
    total_min = sum(r["minutes"] or 0 for r in chain or [])
    if chained:
        lines.append(f"- Iterations: {ckpt.get('iteration', '?')} in this run, {total_its} over its {len(chain)} "
                     f"runs ({total_min / 60:.1f} CPU hours; lineage below)")
    else:
        lines.append(f"- Iterations: {ckpt.get('iteration', '?')} in all")
    for i, s in enumerate(stages):
        status = "done" if i < done_index else ("stopped here" if i == done_index else "not run")
        weights = (s.get("loss") or {}).get("weights")
        what = ("supervised warm start on the synthetic world's depth, flow and pose"
                if s.get("supervised") else f"λ = {weights}")
        lines.append(f"  - stage {i + 1} `{s.get('name')}`: {s.get('iterations')} iterations ({status}); {what}")
    loss = cfg.get("loss") or {}
    lines.append(f"- Depth-flow consistency L_c^df: form `{loss.get('depth_flow_consistency_form', 'paper')}`, "
                 f"fixed target `{loss.get('depth_flow_consistency_detach', 'none')}` (jointgeo/config.py)")
    stage_loss = {**loss, **((stages[min(done_index, len(stages) - 1)].get("loss") or {}) if stages else {})}
    if float(stage_loss.get("rotation_equivariance_weight") or 0) > 0:
        lines.append(f"- PoseNet rotation equivariance: weight {stage_loss['rotation_equivariance_weight']}, turns up to "
                     f"{stage_loss.get('rotation_aug_max_deg')}° about x, y, z, border cut "
                     f"{'yes' if stage_loss.get('rotation_aug_crop') else 'no'} (jointgeo/config.py)")
    optim = cfg.get("optim") or {}
    lines += [f"- Optimiser: Adam lr {optim.get('lr')}, batch {optim.get('batch_size')}, "
              f"DepthNet held for the first {optim.get('depth_frozen_iterations', 0)} iterations",
              f"- Training time: {float(ckpt.get('elapsed_s', 0.0)) / 60:.1f} min",
              "- Machine: " + (", ".join(f"{k} {v}" for k, v in machine.items()) if machine
                               else "not recorded in the checkpoint")]
    data = ckpt.get("data") or {}
    lines += ["", "### Data", "", f"{data.get('triplets', '?')} training triplets "
              f"({data.get('static_dropped', 0)} static triplets dropped) from:", ""]
    for src in data.get("sources") or []:
        lines.append("- " + json.dumps(portable(src, data_root), sort_keys=True, default=str, ensure_ascii=False))
    if chained:
        lines += ["", "### Lineage (each run initialised from the next row's weights)", "",
                  "| run | iterations | minutes | input | data |", "|---|---:|---:|---|---|"]
        for r in chain:
            size = "×".join(str(v) for v in r["input_size"]) if r["input_size"] else "?"
            its = r["iterations"] if r["iterations"] is not None else "? (file not on this machine)"
            minutes = f"{r['minutes']:.0f}" if r["minutes"] is not None else "?"
            lines.append(f"| `{portable(r['path'], data_root)}` | {its} | {minutes} | {size} | "
                         f"{', '.join(r['data']) or '?'} |")
    lines += ["", "### Validation during training (held-back synthetic drive)", "",
              "| when | iteration | " + " | ".join(label for _, label in _METRICS) + " |",
              "|---|---|" + "---|" * len(_METRICS)]
    for r in ckpt.get("validation") or []:
        lines.append(f"| {r.get('label')} | {r.get('iteration')} | "
                     + " | ".join(_fmt(r.get(k)) for k, _ in _METRICS) + " |")
    lines += ["", "## Metrics on data the model never saw", "",
              "Protocol (jointgeo.validation): depth — finest DepthNet map of each triplet's centre "
              "frame, GT depth < 80 m, per-image median scaling, mean AbsRel; flow — EPE of the finest "
              "forward flow t→t+1 over all / non-occluded pixels; pose — snippet ATE of 3-frame windows "
              "from PoseNet's triplet output, each window scaled by least squares (SfMLearner); translation "
              "direction cos — mean cosine of predicted and GT translation to both neighbours (1 right, "
              "−1 reversed). "
              "\"untrained\" is the same architecture at its initialisation.", "",
              "| data | networks | triplets | " + " | ".join(label for _, label in _METRICS) + " |",
              "|---|---|---|" + "---|" * len(_METRICS)]
    for name, res in unseen.items():
        if "skipped" in res:
            lines.append(f"| {name} | skipped: {res['skipped']} | | " + " | ".join("" for _ in _METRICS) + " |")
            continue
        for which in ("trained", "untrained"):
            scores = res[which]
            lines.append(f"| {name} | {which} | {res['triplets']} | "
                         + " | ".join(_fmt(scores.get(k)) for k, _ in _METRICS) + " |")
    if real:
        lines += ["", "## Real frames the networks never saw", ""]
        if "skipped" in real:
            lines.append(f"Skipped: {real['skipped']}.")
        else:
            base = real.get("baseline")
            lines += ["Protocol (jointgeo.validation.real_scores): the KITTI 03 video's last 100 frames (held back "
                      "from every training config); depth at FAST corners triangulated from each frame and the "
                      "one 3 frames on with the GT poses, per-frame slope and SI error averaged; PoseNet's "
                      "T_k_k+1 from its triplet output against GT over the 98 consecutive pairs; LiDAR: the "
                      "3 KITTI object frames, Velodyne projected into image 2. KITTI 2015 flow: the sample "
                      "holds one frame and no pair, so the networks' EPE cannot be measured here.", "",
                      "| measure | these weights | " + (f"{baseline_label} | " if base else "") + "target |",
                      "|---|---:|" + ("---:|" if base else "") + "---|"]
            for group, key, label, target in _REAL_ROWS:
                cells = [_fmt(real["weights"][group].get(key))]
                if base:
                    cells.append(_fmt(base[group].get(key)))
                lines.append(f"| {label} | " + " | ".join(cells) + f" | {target} |")
    if comparison:
        cols = [("sequence", "sequence"), ("method", "method"), ("ate_rmse_m", "ATE [m]"),
                ("rpe_rot_deg", "RPE rot [deg]"), ("snippet_ate_5_mean", "snippet ATE 5 [m]"),
                ("t_err_pct", "t_err [%]"), ("r_err_deg_per_100m", "r_err [deg/100 m]")]
        lines += ["", "## Odometry with these weights (vo-eval suite)", "",
                  "ATE: RMSE of positions after Sim(3) Umeyama alignment; RPE rot: mean rotation-vector "
                  "angle over consecutive frames; snippet ATE 5: SfMLearner 5-frame windows; t_err/r_err: "
                  "KITTI devkit 100-800 m segments (n/a: path too short). The suite's results.md has the "
                  "full protocol and the classical methods on the same frames; speed is not here (suite runs "
                  "share the machine), the README's speed table measures it on a quiet one.", "",
                  "| " + " | ".join(label for _, label in cols) + " |", "|" + "---|" * len(cols)]
        for r in comparison:
            lines.append("| " + " | ".join(str(r.get(k, "")) if k in ("sequence", "method") else _fmt(r.get(k), "n/a")
                                           for k, _ in cols) + " |")
    if note:
        lines += ["", "## Why this checkpoint", "", note.strip()]
    its = total_its if chained else ckpt.get("iteration", "?")
    minutes = total_min if chained else float(ckpt.get("elapsed_s", 0.0)) / 60
    lines += ["", "## Limits", "",
              f"Trained for {its} iterations ({minutes:.0f} min of CPU) at up to {W}×{H}: far from the paper's "
              "300 K iterations at 832×256. Use it to run the pipeline end to end and as a starting "
              "point (`vo-train --config ...` on your data); compare against the classical baselines "
              "before trusting it.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m jointgeo.model_card", description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, help="a vo-train checkpoint (checkpoint.pt or stage*.pt)")
    p.add_argument("--out", default="vo_app/weights", help="folder for default.pt and MODEL_CARD.md")
    p.add_argument("--name", default="default.pt", help="file name of the exported weights")
    p.add_argument("--data-root", default="../shared/data", help="folder holding kitti01_f000-050_gray")
    p.add_argument("--comparison", default=None, help="results.csv of a vo-eval suite run with these weights")
    p.add_argument("--note", default=None, help="a Markdown file: why this checkpoint was chosen (added to the card)")
    p.add_argument("--max-mb", type=float, default=40.0, help="refuse to ship a larger file")
    p.add_argument("--baseline", default=None,
                   help="the weights this export replaces (e.g. the last shipped default.pt, from git): "
                        "scored on the same real frames, beside the new ones")
    p.add_argument("--baseline-label", default="baseline", help="its column's name in the card")
    p.add_argument("--default-for", default="learned|hybrid", help="the front ends that load it by default (card text)")
    p.add_argument("--card-only", action="store_true",
                   help="rewrite the card of an already shipped file (--checkpoint, float16) in its folder; "
                        "the weights stay byte for byte as they are")
    args = p.parse_args(argv)
    try:
        src = Path(args.checkpoint)
        if not src.is_file():
            raise InputError(f"checkpoint not found: {src}", "pass the path of a vo-train checkpoint")
        if args.baseline is not None and not Path(args.baseline).is_file():
            raise InputError(f"baseline weights not found: {args.baseline}",
                             "pass the file of the weights being replaced, or leave --baseline out")
        src_ckpt = load_checkpoint(src)  # read once: the card-only check, the lineage and (card-only) the card
        if args.card_only:
            if (src_ckpt.get("architecture") or {}).get("dtype") != "float16":
                raise InputError(f"--card-only: {src} is not a shipped (float16) export",
                                 "drop --card-only to export it first")
            out, args.name, size = src.parent, src.name, src.stat().st_size
            weights = src
        else:
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
            weights = out / args.name
            # The shipped file's metadata (its data sources, config, init) names no machine path either:
            # the same rewriting as the card's (portable), the weights as export_half writes them.
            meta = portable({k: v for k, v in src_ckpt.items() if k != "models"}, args.data_root)
            size = save_weights(weights, {**meta, "models": src_ckpt["models"]}, compress=True)
        if size > args.max_mb * 1e6:
            if not args.card_only:  # never delete a file this call did not write
                weights.unlink()
            raise InputError(f"the exported weights are {size / 1e6:.1f} MB, over {args.max_mb} MB",
                             "ship a smaller model preset (lite)")
        unseen = unseen_metrics(weights, args.data_root)
        comparison = _comparison_rows(Path(args.comparison)) if args.comparison else None
        note = Path(args.note).read_text() if args.note else ""
        real = real_frame_scores(weights, args.data_root, args.baseline)
        chain = lineage(src_ckpt, src)
        card = render_model_card(src_ckpt if args.card_only else load_checkpoint(weights), args.name, size, unseen, comparison, source=str(src),
                                 note=note, data_root=args.data_root, real=real, baseline_label=args.baseline_label,
                                 default_for=args.default_for, chain=chain)
        card_path, metrics_path = card_paths(out, args.name)
        atomic_write_text(card_path, card)
        atomic_write_text(metrics_path,
                          json.dumps(portable({**unseen, "real frames": real}, args.data_root), indent=1, default=float))
    except InputError as err:
        print(error_line("jointgeo.model_card", err), file=sys.stderr)
        return EXIT_USER_ERROR
    print(yaml.safe_dump({"weights": str(weights), "size_mb": round(size / 1e6, 2),
                          "card": str(card_path)}, sort_keys=False), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
