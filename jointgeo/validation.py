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

from dataclasses import dataclass

import numpy as np
import torch

from eval.depth_metrics import evaluate_depth_image
from eval.flow_metrics import flow_errors
from eval.snippet_ate import snippet_ate_from_windows
from vo_app.errors import InputError

from .config import ValidationConfig
from .data import FrameStore, open_sources
from .geometry.so3 import invert_pose

__all__ = ["ValidationSet", "validate"]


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
