"""The supervised warm start: losses against the synthetic world's exact depth, flow and pose.

Not in the paper (which starts from an ImageNet encoder). A stage with ``supervised: true`` runs
before the three self-supervised ones, as PWC-Net is trained on synthetic data (FlyingChairs,
FlyingThings) before it is fine-tuned — there with supervision, here self-supervised. Each term
follows a peer's practice:

=============================  ====================================================================
term                           choice (and whose practice it follows)
=============================  ====================================================================
:func:`silog_loss`             Eigen, Puhrsch & Fergus (2014), eq. 4: ``mean d² − λ (mean d)²``,
                               ``d = log D − log D*``, per image, λ = 0.5 (their value); or
:func:`inverse_depth_l1`       L1 on inverse depth (monodepth2's disparity space)
:func:`multiscale_epe`         PWC-Net's multi-scale training loss: ``Σ_l α_l · EPE_l``, α = 0.32, 0.08,
                               0.02, 0.01, 0.005 finest first; here on non-occluded pixels only (the
                               GT of an occluded pixel is not visible in the other image)
:func:`pose_l1`                L1 on translation (m) + ``w_r`` × L1 on the rotation vector (rad), the
                               weighting of DeepVO's pose loss (rotation weighted up by κ)
=============================  ====================================================================

Scale: monocular networks have none of their own; by default (``loss.gt_scale: network``) the
targets are brought to the prediction's scale, one factor per sample for depth and translation
together (:func:`network_scale`, see :class:`jointgeo.config.LossConfig`).

Depth of every DepthNet scale and flow of every FlowNet level is compared at the ground truth's
resolution (the prediction is upsampled, monodepth2's practice for its multi-scale photometric
loss), so the occlusion and sky masks stay exact.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .config import LossConfig
from .geometry.so3 import pose_mat_to_vec
from .geometry.warping import resize_flow
from .losses import LossOutput, Predictions, masked_mean

__all__ = ["silog_loss", "inverse_depth_l1", "multiscale_epe", "pose_l1", "network_scale", "scale_translation",
           "supervised_loss", "SUPERVISED_TERMS"]

#: The terms of the supervised loss (metrics.jsonl keys).
SUPERVISED_TERMS = ("gt_depth", "gt_flow", "gt_pose")


def _upsample(depth: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    return depth if depth.shape[-2:] == size else F.interpolate(depth, size=size, mode="bilinear",
                                                                  align_corners=False)


def silog_loss(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor, lam: float = 0.5) -> torch.Tensor:
    """Eigen's scale-invariant log error ``mean_p d² − λ (mean_p d)²`` per image, averaged; a scalar.

    ``pred``, ``gt``, ``mask``: ``B×1×H×W`` (depths > 0 where ``mask`` is 1). ``λ = 1`` is fully
    scale-invariant, ``λ = 0`` the L2 of log depth.
    """
    d = (pred.clamp_min(1e-6).log() - gt.clamp_min(1e-6).log()) * mask
    n = mask.flatten(1).sum(1).clamp_min(1.0)
    mean_d = d.flatten(1).sum(1) / n
    mean_d2 = (d * d).flatten(1).sum(1) / n
    return (mean_d2 - lam * mean_d * mean_d).mean()


def inverse_depth_l1(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``mean |1/D − 1/D*|`` (1/m) over the mask, a scalar."""
    return masked_mean((1.0 / pred.clamp_min(1e-6) - 1.0 / gt.clamp_min(1e-6)).abs(), mask)


def multiscale_epe(flows: list[torch.Tensor], gt: torch.Tensor, mask: torch.Tensor,
                   level_weights=(0.32, 0.08, 0.02, 0.01, 0.005)) -> torch.Tensor:
    """``Σ_l α_l mean_p ‖F_l↑(p) − F*(p)‖₂ / Σ_l α_l`` over the non-occluded pixels, a scalar (px).

    ``flows``: FlowNet's outputs finest first (``B×2×h_l×w_l``, pixels of their size), each resized
    (values rescaled) to the ground truth's ``B×2×H×W``; ``mask``: ``B×1×H×W``. Normalised by
    ``Σ α_l``, so the value reads as an EPE.
    """
    size = gt.shape[-2:]
    total, norm = gt.new_zeros(()), 0.0
    for flow, alpha in zip(flows, level_weights):
        epe = (resize_flow(flow, size) - gt).pow(2).sum(1, keepdim=True).add(1e-12).sqrt()
        total = total + alpha * masked_mean(epe, mask)
        norm += alpha
    return total / max(norm, 1e-12)


def pose_l1(T_pred: torch.Tensor, T_gt: torch.Tensor, rotation_weight: float = 10.0) -> torch.Tensor:
    """``mean |t − t*| + w_r mean |ω − ω*|`` of ``B×4×4`` poses (``[t, ω]`` their vectors), a scalar."""
    v, v_gt = pose_mat_to_vec(T_pred), pose_mat_to_vec(T_gt.to(T_pred.dtype))
    return (v[:, :3] - v_gt[:, :3]).abs().mean() + rotation_weight * (v[:, 3:] - v_gt[:, 3:]).abs().mean()


def supervised_loss(pred: Predictions, batch: dict[str, torch.Tensor], config: LossConfig) -> LossOutput:
    """The warm start's loss ``w_d L_depth + w_f L_flow + w_p L_pose`` of one batch.

    ``batch``: :meth:`jointgeo.data.TripletDataset.batch` with ``targets=True`` (``gt_depth``
    B×1×H×W, 0 where there is none; ``gt_flow_{bwd,fwd}`` B×2×H×W; ``gt_noc_{bwd,fwd}`` B×1×H×W;
    ``gt_pose_{bwd,fwd}`` B×4×4). Depth: the centre frame's 4 scales, averaged; flow: both
    directions; pose: both neighbours. Every term is computed whatever its weight (a weight of 0
    shows it in the log without training it).
    """
    gt_depth = batch["gt_depth"]
    size = gt_depth.shape[-2:]
    valid = ((gt_depth > 0) & (gt_depth < config.gt_max_depth)).to(gt_depth.dtype)
    scale = torch.ones_like(gt_depth[:, 0, 0, 0])  # B
    if config.gt_scale == "network":
        scale = network_scale(pred.depth_cur[0], gt_depth, valid)
    gt_depth = gt_depth * scale.view(-1, 1, 1, 1)
    depth_terms = []
    for d in pred.depth_cur:
        d = _upsample(d, size)
        if config.gt_depth_form == "silog":
            depth_terms.append(silog_loss(d, gt_depth, valid, config.gt_silog_lambda))
        else:
            depth_terms.append(inverse_depth_l1(d, gt_depth, valid))
    l_depth = torch.stack(depth_terms).mean()
    l_flow = 0.5 * sum(multiscale_epe(flows, batch[f"gt_flow_{d}"], batch[f"gt_noc_{d}"], config.gt_flow_level_weights)
                       for d, flows in (("bwd", pred.flow_bwd), ("fwd", pred.flow_fwd)))
    l_pose = 0.5 * sum(pose_l1(T, scale_translation(batch[f"gt_pose_{d}"], scale), config.gt_rotation_weight)
                       for d, T in (("bwd", pred.pose_bwd), ("fwd", pred.pose_fwd)))
    terms = {"gt_depth": l_depth, "gt_flow": l_flow, "gt_pose": l_pose}
    total = config.gt_depth_weight * l_depth + config.gt_flow_weight * l_flow + config.gt_pose_weight * l_pose
    return LossOutput(total=total, terms=terms, stats={"gt_depth_valid": float(valid.mean()),
                                                       "gt_scale": float(scale.mean())})


@torch.no_grad()
def network_scale(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``B`` factors ``s = exp(mean_p(log D − log D*))`` over the mask: ``s·D*`` is the GT in the
    prediction's scale (the scale the scale-invariant log error forgives). ``pred`` may be coarser."""
    pred = _upsample(pred, gt.shape[-2:])
    d = (pred.clamp_min(1e-6).log() - gt.clamp_min(1e-6).log()) * mask
    return (d.flatten(1).sum(1) / mask.flatten(1).sum(1).clamp_min(1.0)).exp()


def scale_translation(T: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """``B×4×4`` poses with their translations multiplied by ``B`` factors."""
    T = T.clone()
    T[:, :3, 3] = T[:, :3, 3] * scale.view(-1, 1).to(T.dtype)
    return T
