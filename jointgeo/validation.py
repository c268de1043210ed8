"""Validation on held-back frames with ground truth: depth AbsRel, flow EPE, snippet ATE.

Protocols (the metric code is :mod:`eval`'s, so training and ``vo-eval`` score alike):

* **depth** — :func:`eval.depth_metrics.evaluate_depth_image` on the finest DepthNet output of
  each triplet's centre frame at the training resolution: pixels with GT depth in (1e-3, 80) m
  (the synthetic sky, at ``far``, is excluded by that cap), per-image median scaling, the mean of the
  per-image AbsRel (Eigen/monodepth2);
* **flow** — :func:`eval.flow_metrics.flow_errors` of the finest forward flow ``t → t+1`` against the
  GT flow: EPE over all pixels and over the non-occluded ones (``noc``: not in ``occlusion_fwd``);
* **pose** — snippet ATE of 3-frame windows (SfMLearner's protocol,
  :func:`eval.snippet_ate.snippet_ate_from_windows`): PoseNet's ``(T_t_{t−1}, T_t_{t+1})`` chained
  into a window ``[I, T_{t−1}_t, T_{t−1}_{t+1}]`` against the GT window, each scaled by least squares;
  and ``pose_t_cos``, the mean cosine between predicted and GT translation of both neighbours
  (1: right directions; −1: reversed; ≈ 0: none) — the snippet ATE's least-squares scale may be
  negative, so it cannot tell a reversed or constant motion from a right one.

Ground truth is used where the source has it: the synthetic world gives all three, KITTI poses only.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from eval.depth_metrics import evaluate_depth_image
from eval.flow_metrics import flow_errors
from eval.snippet_ate import snippet_ate_from_windows
from vo_core.atomic import atomic_write_text
from vo_core.errors import EXIT_USER_ERROR, InputError, error_line
from vo_core.pose import so3_log

from .config import ValidationConfig
from .data import FrameStore, open_sources
from .geometry.so3 import invert_pose

__all__ = ["ValidationSet", "validate", "log_log_slope", "scale_invariant_log_error", "triangulated_depth",
           "rotation_error_deg", "translation_cosine", "sequence_references", "real_sequence_scores", "lidar_frames", "lidar_scores",
           "kitti_flow_scores", "load_kitti03_held_back", "real_scores", "REAL_SETS", "HELD_BACK_FRAMES", "yaw_gain"]


@dataclass
class _Triplet:
    images: torch.Tensor  # 3×3×H×W
    K: torch.Tensor
    gt_depth: np.ndarray | None
    gt_flow: np.ndarray | None
    gt_occlusion: np.ndarray | None
    gt_window: np.ndarray | None  # 3×4×4 T_world_cam
    source: int = 0  # position of its source in the validation sources


class ValidationSet:
    """Up to ``max_triplets`` triplets with ground truth, evenly spread over the validation sources."""

    def __init__(self, config: ValidationConfig, size: tuple[int, int]):
        stores = [FrameStore(src, cache=True) for src, _ in open_sources(config.sources, size, with_gt=True)]
        candidates = [(store, k) for store in stores for k in store.triplet_positions()]
        source_of = {id(store): n for n, store in enumerate(stores)}
        if not candidates:
            raise InputError("the validation sources give no triplet", "use sequences of at least 3 frames")
        n = min(config.max_triplets, len(candidates))
        picks = np.unique(np.linspace(0, len(candidates) - 1, n).round().astype(int))
        self.triplets = [self._triplet(*candidates[i]) for i in picks]
        for i, t in zip(picks, self.triplets):
            t.source = source_of[id(candidates[i][0])]
        self.description = {"sources": [s.describe() for s in stores], "triplets": len(self.triplets)}

    @staticmethod
    def _triplet(store: FrameStore, k: int) -> _Triplet:
        images = torch.from_numpy(np.stack([store.image(k + d) for d in (-1, 0, 1)])).permute(0, 3, 1, 2).float() / 255
        extras = store.extras(k)
        window = None if store.poses is None else np.asarray(store.poses[k - 1:k + 2], dtype=np.float64)
        consecutive = store.indices[k + 1] - store.indices[k] == 1  # GT flow refers to index ± 1
        return _Triplet(images, torch.from_numpy(store.K).float(),
                        extras.get("depth"), extras.get("flow_fwd") if consecutive else None,
                        extras.get("occlusion_fwd") if consecutive else None, window)

    def __len__(self) -> int:
        return len(self.triplets)


@torch.no_grad()
def validate(depth_net, pose_net, flow_net, val_set: ValidationSet, device: torch.device | str) -> dict:
    """Scores of the networks on ``val_set`` (networks are put in ``eval()`` and restored after).

    Returns ``{"depth_abs_rel", "depth_a1", "flow_epe_all", "flow_epe_noc", "ate3_mean", "ate3_std", "pose_t_cos",
    "num_depth", "num_flow", "num_pose"}``; a metric without ground truth is None.
    """
    nets = (depth_net, pose_net, flow_net)
    modes = [n.training for n in nets]
    for n in nets:
        n.eval()
    depth_errs, flow_all, flow_noc, gt_windows, est_windows, t_cos = [], [], [], [], [], []
    try:
        for t in val_set.triplets:
            x = t.images.to(device)[:, None]  # 3 frames × 1 × 3×H×W
            prev, cur, nxt = x[0], x[1], x[2]
            if t.gt_depth is not None:
                pred = depth_net(cur)[0][0, 0].double().cpu().numpy()
                e = evaluate_depth_image(t.gt_depth, pred, median_scaling=True)
                if e is not None:
                    depth_errs.append(e)
            if t.gt_flow is not None:
                flow = flow_net(cur, nxt)[0][0].permute(1, 2, 0).double().cpu().numpy()
                valid = np.ones(flow.shape[:2], dtype=bool)
                noc = None if t.gt_occlusion is None else ~np.asarray(t.gt_occlusion, dtype=bool)
                fe = flow_errors(flow, t.gt_flow, valid, noc)
                flow_all.append(fe.epe_all)
                if fe.epe_noc is not None:
                    flow_noc.append(fe.epe_noc)
            if t.gt_window is not None:
                T_bwd, T_fwd = pose_net(prev, cur, nxt)
                T_prev_cur = invert_pose(T_bwd.double())[0].cpu().numpy()
                est = np.stack([np.eye(4), T_prev_cur, T_prev_cur @ T_fwd.double()[0].cpu().numpy()])
                est_windows.append(est)
                gt_windows.append(t.gt_window)
                gt_inv = np.linalg.inv(t.gt_window[1])
                for T_pred, gt_other in ((T_bwd, t.gt_window[0]), (T_fwd, t.gt_window[2])):
                    a, b = T_pred.double()[0, :3, 3].cpu().numpy(), (gt_inv @ gt_other)[:3, 3]
                    t_cos.append(float(a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12)))
    finally:
        for n, m in zip(nets, modes):
            n.train(m)
    ate = snippet_ate_from_windows(np.stack(gt_windows), np.stack(est_windows)) if gt_windows else None

    def mean(v):
        return float(np.mean(v)) if v else None

    return {"depth_abs_rel": mean([e.abs_rel for e in depth_errs]), "depth_a1": mean([e.a1 for e in depth_errs]),
            "flow_epe_all": mean(flow_all), "flow_epe_noc": mean(flow_noc),
            "ate3_mean": None if ate is None else ate.mean, "ate3_std": None if ate is None else ate.std,
            "pose_t_cos": mean(t_cos),
            "num_depth": len(depth_errs), "num_flow": len(flow_all), "num_pose": len(gt_windows)}


# --- real frames (issue 13): what the synthetic validation cannot say ---------------------------
#
# * depth vs depth triangulated from GT poses on held-back real frames: the log-log slope (1: depth
#   grows as the world's; < 1: flattened, as a constant-depth network's 0) and Eigen's scale-invariant
#   log error (λ = 1: what no global scale can fix);
# * depth AbsRel against projected LiDAR (Eigen protocol: Garg crop, 80 m cap, per-image median scaling);
# * PoseNet on held-back real frames: rotation error per frame (deg) and translation-direction cosine;
# * flow EPE / Fl-all (KITTI 2015 devkit formula) — the KITTI 2015 sample here has no second frame,
#   so only the metric is checked on it (its estimate's devkit numbers), a network cannot be scored.

#: The held-back real sets, relative to the data root (``../shared/data``): KITTI 03 frames 701-800
#: (the video's last 100 frames; real_finetune.yaml trains on its first 400 only), the 3 KITTI
#: object frames with Velodyne scans, the KITTI 2015 flow sample.
REAL_SETS = {"kitti03_video": "kitti03_f301-800_video", "lidar": "kitti_object_lidar_depth_3frames",
             "kitti2015_flow": "kitti2015_devkit_flow_disp_sample"}
HELD_BACK_FRAMES = 100


def log_log_slope(pred: np.ndarray, ref: np.ndarray, max_points: int = 400) -> float:
    """Slope ``b`` of ``log pred ≈ a + b log ref`` over matched positive depths (N,), by Theil–Sen
    (the median of the pairwise slopes, of at most ``max_points`` evenly spaced points).

    1 for any ``pred = s·ref``; 0 for a constant ``pred``; NaN with fewer than 3 points or no spread
    in ``ref``. Not least squares: a triangulated reference has a few gross errors (a corner on a
    depth edge, a moving car), and measured on the synthetic drive with exact depth as ``pred``
    they pulled the least-squares slope of three frame pairs to 0.72, 0.42 and 0.89 (Theil–Sen:
    0.94, 0.93, 0.95)."""
    x, y = np.log(np.asarray(ref, dtype=np.float64)), np.log(np.asarray(pred, dtype=np.float64))
    if x.size > max_points:
        keep = np.linspace(0, x.size - 1, max_points).round().astype(int)
        x, y = x[keep], y[keep]
    i, j = np.triu_indices(x.size, 1)
    dx = x[j] - x[i]
    ok = np.abs(dx) > 1e-9
    if x.size < 3 or not ok.any():
        return float("nan")
    return float(np.median((y[j] - y[i])[ok] / dx[ok]))


def scale_invariant_log_error(pred: np.ndarray, ref: np.ndarray) -> float:
    """Eigen et al.'s scale-invariant error with λ = 1, ``sqrt(mean d² − (mean d)²)``,
    ``d = log pred − log ref`` (0 for any ``pred = s·ref``): the RMSE of log depth left after the
    best global scale."""
    d = np.log(np.asarray(pred, dtype=np.float64)) - np.log(np.asarray(ref, dtype=np.float64))
    return float(np.sqrt(max(float(np.mean(d * d) - np.mean(d) ** 2), 0.0)))


def triangulated_depth(gray_a: np.ndarray, gray_b: np.ndarray, K: np.ndarray, T_a_b: np.ndarray,
                       max_points: int = 800, min_angle_deg: float = 0.5, max_reprojection_px: float = 1.0
                       ) -> tuple[np.ndarray, np.ndarray]:
    """``(pixels N×2, depths N)`` of frame ``a`` from corners tracked to ``b`` (pyramidal LK with a
    forward-backward check < 0.5 px) triangulated with the **ground-truth** pose ``T_a_b`` (m):
    a metric sparse depth of the real frame without LiDAR. Points with a triangulation angle under
    ``min_angle_deg`` (near the focus of expansion, far away) or a reprojection error over
    ``max_reprojection_px`` are dropped."""
    from baselines.two_view import triangulate

    pts = cv2.goodFeaturesToTrack(gray_a, max_points, 0.01, 7)
    if pts is None:
        return np.zeros((0, 2)), np.zeros(0)
    lk = dict(winSize=(21, 21), maxLevel=4, criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
    fwd, st1, _ = cv2.calcOpticalFlowPyrLK(gray_a, gray_b, pts, None, **lk)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(gray_b, gray_a, fwd, None, **lk)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (np.linalg.norm((back - pts).reshape(-1, 2), axis=1) < 0.5)
    pa, pb = pts.reshape(-1, 2)[ok], fwd.reshape(-1, 2)[ok]
    tri = triangulate(pa, pb, K, T_a_b, max_reprojection_px=max_reprojection_px, min_angle_deg=min_angle_deg)
    return pa[tri.valid], tri.depth_i[tri.valid]


def _net_input(image: np.ndarray, size: tuple[int, int]) -> torch.Tensor:
    """Gray or BGR uint8 → ``1×3×H×W`` RGB float in [0, 1] at the network's ``size = (W, H)``."""
    rgb = image[..., None].repeat(3, 2) if image.ndim == 2 else image[..., ::-1]
    rgb = cv2.resize(np.ascontiguousarray(rgb), size, interpolation=cv2.INTER_AREA)
    return torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255.0


def _depth_full(depth_net, image: np.ndarray, size, device) -> np.ndarray:
    """DepthNet's finest depth of ``image``, bilinearly resized to the image's own H×W (monodepth2)."""
    pred = depth_net(_net_input(image, size).to(device))[0][0, 0].double().cpu().numpy()
    return cv2.resize(pred, (image.shape[1], image.shape[0]), interpolation=cv2.INTER_LINEAR)


def _sample(depth: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Bilinear samples of an H×W map at N×2 (u, v) pixel centres."""
    return cv2.remap(depth.astype(np.float32), pixels[:, 0:1].astype(np.float32),
                     pixels[:, 1:2].astype(np.float32), cv2.INTER_LINEAR).ravel().astype(np.float64)


def rotation_error_deg(R_pred: np.ndarray, R_gt: np.ndarray) -> float:
    """Angle of ``R_predᵀ R_gt`` in degrees (0 for equal rotations)."""
    c = (np.trace(np.asarray(R_pred).T @ np.asarray(R_gt)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def translation_cosine(t_pred: np.ndarray, t_gt: np.ndarray) -> float:
    """Cosine between two translations (1: same direction, −1: reversed)."""
    return float(t_pred @ t_gt / max(np.linalg.norm(t_pred) * np.linalg.norm(t_gt), 1e-12))


def sequence_references(frames: list[np.ndarray], poses: np.ndarray, K: np.ndarray, gap: int = 3,
                        max_points: int = 800) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """``(k, pixels N×2, depths N)`` of every frame ``k`` with at least 20 points triangulated against
    ``k + gap`` from the GT poses (:func:`triangulated_depth`, depths in (1e-3, 80) m): the depth
    reference of :func:`real_sequence_scores`, computed once for all the networks scored on it."""
    grays = [f if f.ndim == 2 else cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
    refs = []
    for k in range(len(frames) - gap):
        pix, z = triangulated_depth(grays[k], grays[k + gap], K, np.linalg.inv(poses[k]) @ poses[k + gap],
                                    max_points=max_points)
        keep = (z > 1e-3) & (z < 80.0)
        if keep.sum() >= 20:
            refs.append((k, pix[keep], z[keep]))
    return refs


@torch.no_grad()
def real_sequence_scores(depth_net, pose_net, frames: list[np.ndarray], poses: np.ndarray, K: np.ndarray,
                         size: tuple[int, int], device="cpu", gap: int = 3, max_points: int = 800,
                         references: list | None = None) -> dict:
    """Depth and pose scores of held-back real frames with GT poses (no GT depth).

    Args:
        frames: full-resolution gray (or BGR) uint8 images of consecutive frames.
        poses: their ``N×4×4`` GT ``T_world_cam`` (m).
        K: 3×3 of the full-resolution images.
        size: the networks' ``(W, H)``.
        gap: frame ``k`` is triangulated against ``k + gap`` (KITTI at 10 Hz, ~0.7 m a frame: ~2 m).
    Returns ``{"depth_slope", "depth_si_log", "depth_points", "depth_frames", "pose_rot_err_deg",
    "pose_rot_err_deg_median", "pose_t_cos", "pose_yaw_gain", "pose_pairs"}`` (:func:`yaw_gain`): the slope and SI error are the means
    of the per-frame values (each frame's depth has its own scale); the pose ones are over the
    consecutive pairs ``(k, k+1)`` from PoseNet's triplet output ``T_k_{k+1}``.
    """
    nets = (depth_net, pose_net)
    modes = [n.training for n in nets]
    for n in nets:
        n.eval()
    slopes, sis, n_points, rot, cos, yaw = [], [], 0, [], [], []
    try:
        if references is None:
            references = sequence_references(frames, poses, K, gap, max_points)
        for k, pix, z in references:
            pred = _sample(_depth_full(depth_net, frames[k], size, device), pix)
            slopes.append(log_log_slope(pred, z))
            sis.append(scale_invariant_log_error(pred, z))
            n_points += len(z)
        for k in range(1, len(frames) - 1):
            x = [_net_input(frames[k + d], size).to(device) for d in (-1, 0, 1)]
            _, T_fwd = pose_net(*x)
            T = T_fwd.double()[0].cpu().numpy()
            T_gt = np.linalg.inv(poses[k]) @ poses[k + 1]
            rot.append(rotation_error_deg(T[:3, :3], T_gt[:3, :3]))
            cos.append(translation_cosine(T[:3, 3], T_gt[:3, 3]))
            yaw.append((float(so3_log(T[:3, :3])[1]), float(so3_log(T_gt[:3, :3])[1])))
    finally:
        for n, m in zip(nets, modes):
            n.train(m)

    def mean(v):
        return float(np.mean(v)) if v else None

    return {"depth_slope": mean(slopes), "depth_si_log": mean(sis), "depth_points": n_points,
            "depth_frames": len(slopes), "pose_rot_err_deg": mean(rot),
            "pose_rot_err_deg_median": float(np.median(rot)) if rot else None,
            "pose_t_cos": mean(cos), "pose_yaw_gain": yaw_gain(yaw), "pose_pairs": len(rot)}


def yaw_gain(pairs: list[tuple[float, float]]) -> float | None:
    """How much of the turning PoseNet reports: the least-squares slope through the origin of its yaw
    (rotation about the camera's y axis, rad) against the ground truth's over ``(predicted, true)``
    pairs. 1: every curve as it is; 0: every curve read as straight; None without any turning.
    (A rotation error per frame cannot tell a PoseNet that under-reads every curve from a noisy one.)"""
    if not pairs:
        return None
    p, g = np.array(pairs, dtype=np.float64).T
    energy = float(g @ g)
    return float(p @ g / energy) if energy > 1e-12 else None


def lidar_frames(folder: str | Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(BGR image, sparse depth H×W m)`` of each KITTI object frame of ``folder/training``
    (Velodyne projected with ``P2 · R0_rect · Tr_velo_to_cam``, :mod:`eval.lidar`)."""
    from eval.lidar import lidar_depth_map, read_kitti_calib, read_velodyne, velo_to_image_matrix

    root = Path(folder) / "training"
    out = []
    for img_path in sorted((root / "image_2").glob("*.png")):
        image = cv2.imread(str(img_path), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"cannot read {img_path}", "check the LiDAR data folder")
        calib = read_kitti_calib(root / "calib" / f"{img_path.stem}.txt")
        points = read_velodyne(root / "velodyne" / f"{img_path.stem}.bin")
        depth = lidar_depth_map(points, velo_to_image_matrix(calib, cam=2), image.shape[1], image.shape[0])
        out.append((image, depth))
    return out


@torch.no_grad()
def lidar_scores(depth_net, frames: list[tuple[np.ndarray, np.ndarray]], size, device="cpu") -> dict:
    """Eigen-protocol depth errors against LiDAR (Garg crop, GT in (1e-3, 80) m, per-image median
    scaling; the prediction resized to the image first): means over the frames of AbsRel, δ<1.25 and
    the log-log slope on the LiDAR pixels."""
    mode = depth_net.training
    depth_net.eval()
    errs, slopes = [], []
    try:
        for image, gt in frames:
            pred = _depth_full(depth_net, image, size, device)
            e = evaluate_depth_image(gt, pred, median_scaling=True, garg_crop=True)
            if e is None:
                continue
            errs.append(e)
            m = (gt > 1e-3) & (gt < 80.0)
            slopes.append(log_log_slope(pred[m], gt[m]))
    finally:
        depth_net.train(mode)
    return {"lidar_abs_rel": float(np.mean([e.abs_rel for e in errs])) if errs else None,
            "lidar_a1": float(np.mean([e.a1 for e in errs])) if errs else None,
            "lidar_slope": float(np.mean(slopes)) if slopes else None, "lidar_frames": len(errs)}


def kitti_flow_scores(flow_est: np.ndarray, flow_gt: np.ndarray, valid: np.ndarray) -> dict:
    """EPE (px) and Fl-all (%) of a full-resolution flow against KITTI 2015 GT (devkit formula:
    outlier if > 3 px and > 5 %; :func:`eval.flow_metrics.flow_errors`)."""
    fe = flow_errors(flow_est, flow_gt, valid)
    return {"flow_epe": fe.epe_all, "flow_fl_all": fe.fl_all_pct, "flow_pixels": fe.num_all}


def kitti03_held_back_source(data_root: str | Path, frames: int = HELD_BACK_FRAMES):
    """The frame source of the KITTI 03 video's last ``frames`` frames, with their ground truth."""
    from vo_core.sources.factory import open_source

    folder = Path(data_root) / REAL_SETS["kitti03_video"]
    src = open_source(video=folder / "kitti03_f301-800.mp4", calib=folder / "K.txt", gt=folder / "poses.txt")
    n = len(src.indices)
    src.options = dataclasses.replace(src.options, start=src.indices[n - frames], max_frames=frames)
    return src


def load_kitti03_held_back(data_root: str | Path, frames: int = HELD_BACK_FRAMES):
    """The KITTI 03 video's last ``frames`` frames at full resolution: ``(images, poses N×4×4, K)``."""
    src = kitti03_held_back_source(data_root, frames)
    items = list(src)
    return [f.image for f in items], np.stack([f.T_world_cam for f in items]), np.asarray(src.camera.K, dtype=np.float64)


def real_scores(checkpoint: str | Path, data_root: str | Path, device="cpu", frames: int = HELD_BACK_FRAMES,
                cache: dict | None = None) -> dict:
    """Every real-frame score of a checkpoint (vo-train's, a stage file, or the shipped float16 export).
    ``cache``: a dict kept between calls, so the frames and their triangulated references are read once."""
    from eval.flow_io import read_kitti_flow_png

    from .checkpoint import load_networks

    depth, pose, _flow, meta = load_networks(checkpoint, device)
    size = tuple(meta["architecture"]["input_size"])
    cache = {} if cache is None else cache
    if "kitti03" not in cache:
        images, poses, K = load_kitti03_held_back(data_root, frames)
        cache["kitti03"] = (images, poses, K, sequence_references(images, poses, K))
        cache["lidar"] = lidar_frames(Path(data_root) / REAL_SETS["lidar"])
    images, poses, K, refs = cache["kitti03"]
    out = {"checkpoint": str(checkpoint), "input_size": list(size),
           "kitti03_held_back": real_sequence_scores(depth, pose, images, poses, K, size, device, references=refs),
           "lidar": lidar_scores(depth, cache["lidar"], size, device)}
    flow_dir = Path(data_root) / REAL_SETS["kitti2015_flow"]
    gt, valid = read_kitti_flow_png(flow_dir / "flow_gt.png")
    est, _ = read_kitti_flow_png(flow_dir / "flow_est.png")
    out["kitti2015_flow"] = {"network": "n/a: the sample has one frame, no pair to predict a flow from",
                             "devkit_estimate": kitti_flow_scores(est, gt, valid)}
    return out


def main(argv=None) -> int:
    """``python -m jointgeo.validation --checkpoint CKPT [...]``: the real-frame scores as JSON."""
    import argparse
    import json
    import sys

    p = argparse.ArgumentParser(prog="python -m jointgeo.validation", description="Real-frame scores of checkpoints")
    p.add_argument("--checkpoint", nargs="+", required=True)
    p.add_argument("--data-root", default="../shared/data")
    p.add_argument("--frames", type=int, default=HELD_BACK_FRAMES, help="held-back KITTI 03 frames (the video's last)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", default=None, help="also write the scores here")
    args = p.parse_args(argv)
    torch.set_num_threads(max(args.threads, 1))
    try:
        cache: dict = {}
        results = [real_scores(c, args.data_root, frames=args.frames, cache=cache) for c in args.checkpoint]
    except InputError as err:
        print(error_line("jointgeo.validation", err), file=sys.stderr)
        return EXIT_USER_ERROR
    text = json.dumps(results, indent=1)
    if args.json:
        atomic_write_text(args.json, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
