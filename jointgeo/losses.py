"""The loss terms of the paper ("Optimization objectives") and the total loss, torch, batched.

One function per equation, named after it:

=============================  ==========================================================  ==============
function                       equation                                                    symbol
=============================  ==========================================================  ==============
:func:`photometric_error`      ``β₁|I′ − I| + β₂ SSIM-loss(I′, I)``                        ``L_ph``
:func:`smoothness_loss`        ``Σ |∇²G| e^{−α|∇²I|}``                                     ``L_s``
:func:`depth_consistency_error`  ``|D_{t+1}(p^dp) − D^proj_{t+1}(p_t)| / (… + …)``          ``L_c^d``
:func:`depth_flow_consistency_error`  ``|p^f_{t+1} − p^dp_{t+1}|``                         ``L_c^df``
:func:`flow_direction_consistency_error`  ``|F_f/‖F_f‖² + F_b/‖F_b‖²|`` (or unit form)     ``L_c^f``
:func:`epipolar_loss`          ``|F_est − F_cal|``                                         ``L_g``
:func:`rotation_equivariance_error`  PoseNet on a turned view against its own motion (not the paper)  ``L_rot``
:func:`total_loss`             the total-loss equation, λ-weighted, masked, at 4 scales    ``L``
=============================  ==========================================================  ==============

The per-pixel functions return ``B×1×H×W`` maps; :func:`masked_mean` reduces them under a mask
(mean over the pixels the mask keeps, so a mask never scales a term by how much it hides).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from .config import LossConfig, LossWeights
from .geometry.epipolar import (estimate_fundamental_from_flow, fundamental_from_pose,
                                normalize_fundamental)
from .geometry.image_ops import resize_image, second_order_gradients, ssim_dissimilarity
from .geometry.projection import pixel_grid, reproject, scale_intrinsics
from .geometry.so3 import so3_log
from .geometry.warping import resize_flow, sample_at, warp_with_flow
from .masks import dynamic_mask, occlusion_masks, validity_mask

__all__ = ["photometric_error", "smoothness_loss", "depth_consistency_error",
           "depth_flow_consistency_error", "flow_direction_consistency_error", "epipolar_loss",
           "rotation_equivariance_error",
           "masked_mean", "Predictions", "LossOutput", "TERM_NAMES", "DIRECTIONS", "computed_terms", "total_loss",
           "flow_at_size"]

#: The terms of the total loss in the order of the paper's weight vector
#: ``λ = [λ_ph^d, λ_ph^f, λ_c^d, λ_c^f, λ_c^df, λ_s^d, λ_s^f, λ_g]``.
TERM_NAMES = ("photometric_depth", "photometric_flow", "depth_consistency", "flow_consistency",
              "depth_flow_consistency", "smooth_depth", "smooth_flow", "epipolar")


# --- the equations ------------------------------------------------------------------------------

def photometric_error(reconstructed: torch.Tensor, target: torch.Tensor, beta1: float = 0.15,
                      beta2: float = 0.85) -> torch.Tensor:
    """``L_ph = β₁|I′ − I| + β₂ SSIM-loss(I′, I)`` per pixel, ``B×1×H×W`` (channel mean).

    ``SSIM-loss = (1 − SSIM)/2`` with the 3×3 SSIM of :func:`jointgeo.geometry.ssim_dissimilarity`;
    images ``B×C×H×W`` in [0, 1]. The same function serves depth-pose and flow reconstruction.
    """
    l1 = (reconstructed - target).abs().mean(1, keepdim=True)
    ssim = ssim_dissimilarity(reconstructed, target).mean(1, keepdim=True)
    return beta1 * l1 + beta2 * ssim


def smoothness_loss(field_map: torch.Tensor, image: torch.Tensor, alpha: float = 150.0) -> torch.Tensor:
    """Second-order edge-aware smoothness ``L_s = mean_p |∇²G| e^{−α|∇²I|}``, a scalar.

    ``∇²`` are the second differences along x and y (``dxx``, ``dyy``; OAFlow/ARFlow use these two),
    of the geometry ``G`` (``B×C×H×W``: mean-normalised disparity, or flow) and of the image
    (``B×3×H×W``, channel mean) — the image's *second* derivatives in the weight, as the paper's
    equation writes (OAFlow weights by first-order image gradients). ``|∇²G|`` is averaged over
    the channels of ``G``; the two directions are averaged. ``α`` (the paper gives none) defaults to
    150, ARFlow's edge constant: see :class:`jointgeo.config.LossConfig` for why not 10.
    """
    g_xx, g_yy, _ = second_order_gradients(field_map)
    i_xx, i_yy, _ = second_order_gradients(image)
    w_xx = torch.exp(-alpha * i_xx.abs().mean(1, keepdim=True))
    w_yy = torch.exp(-alpha * i_yy.abs().mean(1, keepdim=True))
    return 0.5 * ((g_xx.abs().mean(1, keepdim=True) * w_xx).mean()
                  + (g_yy.abs().mean(1, keepdim=True) * w_yy).mean())


def depth_consistency_error(depth_sampled: torch.Tensor, depth_projected: torch.Tensor) -> torch.Tensor:
    """``L_c^d = |D_{t+1}(p^dp) − D^proj_{t+1}(p_t)| / (D_{t+1}(p^dp) + D^proj_{t+1}(p_t))``, ``B×1×H×W``.

    (Bian et al., SC-SfMLearner.) ``depth_sampled``: the other frame's predicted depth sampled at
    the reprojected pixels; ``depth_projected``: the depth of the target's back-projected points in
    the other camera. Scale-invariant: both depths scale together.
    """
    return (depth_sampled - depth_projected).abs() / (depth_sampled + depth_projected).clamp_min(1e-6)


def depth_flow_consistency_error(flow_net: torch.Tensor, flow_rigid: torch.Tensor, form: str = "paper",
                                 detach: str = "none", eps: float = 0.5) -> torch.Tensor:
    """``L_c^df = |p^f_{t+1} − p^dp_{t+1}| = |F_net − F_rig|`` (L1 over u, v), ``B×1×H×W`` (DF-Net).

    * ``form="paper"``: in px, as printed. It is homogeneous of degree 1 in the motion: scaling
      both flows by ``c`` scales it by ``c``, so any disagreement is reduced by shrinking *both*
      (PoseNet's translation and FlowNet's flow towards zero) — zero motion satisfies it exactly.
    * ``form="relative"``: ``|F_net − F_rig| / (‖F_net‖₁ + ‖F_rig‖₁ + eps)`` (``eps`` px), the
      normalisation of SC-SfMLearner's depth consistency ``L_c^d``: of degree 0, the same for a slow
      and a fast camera, so shrinking the motion no longer pays (in [0, 1]).

    ``detach``: ``"flow"`` makes FlowNet's flow a fixed target for the rigid flow (only depth and
    pose learn from the term), ``"rigid"`` the reverse, ``"none"`` (the paper) both learn.
    """
    if detach == "flow":
        flow_net = flow_net.detach()
    elif detach == "rigid":
        flow_rigid = flow_rigid.detach()
    elif detach != "none":
        raise ValueError(f"unknown depth-flow consistency detach {detach!r} (use none, flow or rigid)")
    diff = (flow_net - flow_rigid).abs().sum(1, keepdim=True)
    if form == "paper":
        return diff
    if form == "relative":
        return diff / (flow_net.abs().sum(1, keepdim=True) + flow_rigid.abs().sum(1, keepdim=True) + eps)
    raise ValueError(f"unknown depth-flow consistency form {form!r} (use 'paper' or 'relative')")


def flow_direction_consistency_error(flow_fwd: torch.Tensor, flow_bwd: torch.Tensor,
                                     form: str = "unit", eps: float = 1e-2) -> torch.Tensor:
    """Forward-backward flow *direction* consistency ``L_c^f``, ``B×1×H×W`` (L1 over u, v).

    Both flows start at the pixels of frame ``t`` (``F_f``: to ``t+1``, ``F_b``: to ``t−1``). The
    paper's motivation: on static pixels the two directions are opposite, while the magnitudes are
    not equal (perspective), so only the directions should be compared.

    * ``form="paper"``: ``|F_f/‖F_f‖² + F_b/‖F_b‖²|`` as printed. ``F/‖F‖²`` is the *inversion* of
      the vector (length ``1/‖F‖``), so this is zero only for opposite flows of **equal** magnitude —
      the very constraint the paper argues against — and it grows without bound as a flow tends to
      zero (near the focus of expansion, on distant scenery).
    * ``form="unit"`` (default): ``|F_f/‖F_f‖ + F_b/‖F_b‖|``, zero for any two opposite flows,
      bounded by 2, and what the paper's text describes; chosen for that reason.

    ``eps`` (px) regularises the norm, ``‖F‖ → sqrt(‖F‖² + eps²)``, so a zero flow has a defined,
    small direction instead of a 0/0.
    """
    if form == "unit":
        def direction(f):
            return f / ((f * f).sum(1, keepdim=True) + eps * eps).sqrt()
    elif form == "paper":
        def direction(f):
            return f / ((f * f).sum(1, keepdim=True) + eps * eps)
    else:
        raise ValueError(f"unknown flow-consistency form {form!r} (use 'unit' or 'paper')")
    return (direction(flow_fwd) + direction(flow_bwd)).abs().sum(1, keepdim=True)


def epipolar_loss(flow: torch.Tensor, mask: torch.Tensor | None, T_ref_other: torch.Tensor,
                  K: torch.Tensor, max_points: int = 2000, threshold_px: float = 1.0,
                  confidence: float = 0.99, max_iters: int = 500,
                  generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """``L_g = |F_est − F_cal|`` per sample: ``(loss B, found B bool)``.

    ``F_est``: 8-point RANSAC (OpenCV) on the flow correspondences ``p ↔ p + F(p)`` of the pixels the
    mask keeps (static, non-occluded, valid); it carries **no gradient** (the RANSAC is not
    differentiable, and the flow is detached before it), so pose errors never reach the flow.
    ``F_cal = K⁻ᵀ[t]×RK⁻¹`` from the predicted pose, differentiable in it. Both are normalised to
    unit Frobenius norm with the sign of ``F_est`` aligned to ``F_cal`` (a fundamental is defined
    up to scale and sign); the loss is the mean absolute difference of the 9 entries. Samples where
    RANSAC finds no model get loss 0 and ``found = False``, which the caller must count.

    Args:
        flow: ``B×2×H×W`` flow from the reference frame to the other (px).
        mask: ``B×1×H×W`` selection or None.
        T_ref_other: ``B×4×4`` PoseNet's pose of the other camera in the reference one.
        K: ``B×3×3`` (or ``3×3``) intrinsics of the flow's resolution.
    """
    F_est, found = estimate_fundamental_from_flow(flow.detach(), mask, max_points=max_points,
                                                  generator=generator, threshold_px=threshold_px,
                                                  confidence=confidence, max_iters=max_iters)
    F_cal = normalize_fundamental(fundamental_from_pose(T_ref_other, K.to(T_ref_other.dtype)))
    F_est = normalize_fundamental(F_est.to(F_cal.dtype), reference=F_cal.detach())
    loss = (F_est - F_cal).abs().flatten(1).mean(1)
    return torch.where(found, loss, torch.zeros_like(loss)), found


def rotation_equivariance_error(T_t_prev: torch.Tensor, T_t_next: torch.Tensor, T_t_prev_turned: torch.Tensor,
                                T_t_virtual: torch.Tensor, R_next_virtual: torch.Tensor) -> torch.Tensor:
    """``L_rot`` per sample (``B``): PoseNet's motions for the triplet whose ``I_{t+1}`` was replaced by the
    view of a camera turned by ``R_next_virtual`` (``B×3×3``, :func:`~jointgeo.geometry.rotation_warp.rotated_view`)
    against its motions for the real triplet, which are the **detached** targets (ARFlow's
    augmentation-as-regularisation: the real input's prediction teaches the transformed one).

    The turned camera sits where ``t+1`` is, so ``T_t_virtual`` must be ``T_t_next · [R_next_virtual | 0]`` and
    the backward motion must not change. The error is the L1 of the rotation-vector residual (rad) plus the L1
    of the translation residual (the networks' units), forward plus backward. All poses ``B×4×4``.
    """
    R_target = T_t_next[:, :3, :3].detach() @ R_next_virtual.to(T_t_next.dtype)
    rot_fwd = so3_log(T_t_virtual[:, :3, :3].transpose(1, 2) @ R_target).abs().sum(1)
    rot_bwd = so3_log(T_t_prev_turned[:, :3, :3].transpose(1, 2) @ T_t_prev[:, :3, :3].detach()).abs().sum(1)
    trans_fwd = (T_t_virtual[:, :3, 3] - T_t_next[:, :3, 3].detach()).abs().sum(1)
    trans_bwd = (T_t_prev_turned[:, :3, 3] - T_t_prev[:, :3, 3].detach()).abs().sum(1)
    return rot_fwd + rot_bwd + trans_fwd + trans_bwd


def masked_mean(values: torch.Tensor, mask: torch.Tensor, min_count: float = 1.0) -> torch.Tensor:
    """``Σ M·v / Σ M`` over every element (the denominator at least ``min_count``), a scalar."""
    mask = mask.expand_as(values)
    return (values * mask).sum() / mask.sum().clamp_min(min_count)


# --- the total loss -----------------------------------------------------------------------------
#
# Three steps, as monodepth2 splits generate_images_pred → compute_reprojection_loss → compute_losses:
#
# 1. :func:`_warp_scale`: per scale and direction, once, everything the terms share — the
#    depth-pose reprojection, the rigid flow, the network flow at that size, both reconstructions
#    and their photometric errors, the validity masks;
# 2. :func:`_scale_masks`: the occlusion and dynamic masks from those, and the three products the
#    equation multiplies the terms by;
# 3. :func:`_scale_terms` (+ :func:`_epipolar_term` at the finest scale): each term's value;
#    :func:`total_loss` sums ``λ · term`` over the named terms in one loop.

#: The two directions of a triplet: ``bwd`` is ``t → t−1``, ``fwd`` is ``t → t+1``.
DIRECTIONS = ("bwd", "fwd")


@dataclass
class Predictions:
    """What the three networks predicted for a batch of triplets ``(I_{t−1}, I_t, I_{t+1})``.

    Attributes:
        depth_prev, depth_cur, depth_next: DepthNet outputs (4 maps ``B×1×h_s×w_s``, finest first).
        pose_bwd, pose_fwd: ``B×4×4`` ``T_t_{t−1}``, ``T_t_{t+1}`` (PoseNet).
        flow_bwd, flow_fwd: FlowNet outputs ``t → t−1``, ``t → t+1`` (≥ 4 maps ``B×2×h×w`` finest
            first, pixels of their own size).
        pose_bwd_turned, pose_fwd_turned: PoseNet's ``(T_t_{t−1}, T_t_virtual)`` for the triplet whose
            ``I_{t+1}`` is the view turned by ``rotation_aug`` (``B×3×3``, ``R_{t+1}_virtual``); None
            unless the rotation-equivariance term is on.
        pose_bwd_target, pose_fwd_target: the unturned motions those are compared with when they come from
            a cropped copy of the triplet (``loss.rotation_aug_crop``); None: ``pose_bwd``, ``pose_fwd``.
    """

    depth_prev: list[torch.Tensor]
    depth_cur: list[torch.Tensor]
    depth_next: list[torch.Tensor]
    pose_bwd: torch.Tensor
    pose_fwd: torch.Tensor
    flow_bwd: list[torch.Tensor]
    flow_fwd: list[torch.Tensor]
    pose_bwd_turned: torch.Tensor | None = None
    pose_fwd_turned: torch.Tensor | None = None
    rotation_aug: torch.Tensor | None = None
    pose_bwd_target: torch.Tensor | None = None
    pose_fwd_target: torch.Tensor | None = None


@dataclass
class LossOutput:
    """The total loss and its parts.

    Attributes:
        total: scalar to back-propagate.
        terms: unweighted value of each computed term (mean over scales), by :data:`TERM_NAMES`;
            terms with weight 0 or switched off are not computed and absent.
        masks: finest-scale masks for diagnostics (``B×1×H×W``): ``valid_dp_{bwd,fwd}``,
            ``valid_flow_{bwd,fwd}``, ``occlusion_dp_{bwd,fwd}``, ``occlusion_flow_{bwd,fwd}``,
            ``static_{bwd,fwd}`` (1 = use).
        stats: diagnostics (fraction of pixels each mask keeps; epipolar models found).
    """

    total: torch.Tensor
    terms: dict[str, torch.Tensor]
    masks: dict[str, torch.Tensor] = field(default_factory=dict)
    stats: dict[str, float] = field(default_factory=dict)


def flow_at_size(flows: list[torch.Tensor], size: tuple[int, int]) -> torch.Tensor:
    """The network flow for an ``h×w`` loss scale: the coarsest output at least that fine, resized
    (values rescaled) to ``h×w`` — so each scale uses its own pyramid level where one exists."""
    h, w = size
    candidates = [f for f in flows if f.shape[-2] >= h and f.shape[-1] >= w]
    chosen = min(candidates, key=lambda f: f.shape[-2]) if candidates else flows[0]
    return resize_flow(chosen, (h, w))


def _disparity_normalised(depth: torch.Tensor) -> torch.Tensor:
    """Mean-normalised disparity (monodepth2): smoothness then cannot shrink by shrinking the depth scale."""
    disp = 1.0 / depth
    return disp / disp.mean((2, 3), keepdim=True).clamp_min(1e-7)


@dataclass
class _DirectionWarp:
    """One direction (``t → t−1`` or ``t → t+1``) at one ``h×w`` scale; every map of frame ``t``'s pixels.

    Attributes:
        pose: ``B×4×4`` PoseNet's ``T_t_{t±1}``.
        source_depth: ``B×1×h×w`` DepthNet's depth of the other frame at this scale.
        pixels_dp: ``B×2×h×w`` depth-pose correspondences ``p^dp`` in the other frame.
        depth_dp: ``B×1×h×w`` depth of the back-projected points in the other camera.
        rigid: ``B×2×h×w`` rigid flow ``p^dp − p``.
        flow: ``B×2×h×w`` network flow at this size (:func:`flow_at_size`).
        error_dp, error_flow: ``B×1×h×w`` photometric errors of the depth-pose and the flow
            reconstruction of ``I_t``.
        valid_dp, valid_flow: ``B×1×h×w`` ``M_v`` of the two correspondences.
    """

    pose: torch.Tensor
    source_depth: torch.Tensor
    pixels_dp: torch.Tensor
    depth_dp: torch.Tensor
    rigid: torch.Tensor
    flow: torch.Tensor
    error_dp: torch.Tensor
    error_flow: torch.Tensor
    valid_dp: torch.Tensor
    valid_flow: torch.Tensor


@dataclass
class _ScaleWarp:
    """Scale ``index`` of the loss: DepthNet's ``index``-th resolution ``h×w``.

    Attributes:
        index: the scale ``s`` (0 = finest).
        K: ``B×3×3`` intrinsics of ``h×w``.
        target: ``B×3×h×w`` ``I_t`` area-resized.
        depth: ``B×1×h×w`` DepthNet's depth of ``I_t``.
        dirs: the two :class:`_DirectionWarp`, by :data:`DIRECTIONS`.
    """

    index: int
    K: torch.Tensor
    target: torch.Tensor
    depth: torch.Tensor
    dirs: dict[str, _DirectionWarp]


@dataclass
class _ScaleMasks:
    """The masks of one scale, per direction (each ``B×1×h×w``, 1 = use; no gradient).

    Attributes:
        occlusion_dp, occlusion_flow: ``M_o`` for the depth-pose terms and from the flow's errors.
        static: ``M_d`` (all ones when the dynamic mask is off).
        depth: ``M_v M_o M_d`` of ``L_ph^d`` and ``L_c^d``.
        flow: ``M_v M_o`` of ``L_ph^f`` (``M_v`` alone when ``config.occlusion_mask_flow`` is off).
        cross: ``M_v^dp M_v^f M_o^f M_d`` of ``L_c^df`` and ``L_g``.
    """

    occlusion_dp: dict[str, torch.Tensor]
    occlusion_flow: dict[str, torch.Tensor]
    static: dict[str, torch.Tensor]
    depth: dict[str, torch.Tensor]
    flow: dict[str, torch.Tensor]
    cross: dict[str, torch.Tensor]


def _warp_direction(target: torch.Tensor, source: torch.Tensor, depth: torch.Tensor,
                    source_depth: torch.Tensor, K: torch.Tensor, pose: torch.Tensor,
                    flow: torch.Tensor, grid: torch.Tensor, config: LossConfig) -> _DirectionWarp:
    """Both reconstructions of ``target`` (``B×3×h×w``) from ``source`` (``B×3×h×w``): by ``depth``
    (``B×1×h×w``) and ``pose`` (``B×4×4``) through ``K`` (``B×3×3``), and by ``flow`` (``B×2×h×w``);
    ``grid`` is the ``1×2×h×w`` :func:`pixel_grid`."""
    h, w = target.shape[-2:]
    pixels_dp, depth_dp = reproject(depth, K, pose)
    rigid = pixels_dp - grid
    warped_dp, _ = sample_at(source, pixels_dp)
    error_dp = photometric_error(warped_dp, target, config.beta1, config.beta2)
    warped_flow, _ = warp_with_flow(source, flow)
    error_flow = photometric_error(warped_flow, target, config.beta1, config.beta2)
    return _DirectionWarp(pose=pose, source_depth=source_depth, pixels_dp=pixels_dp, depth_dp=depth_dp,
                          rigid=rigid, flow=flow, error_dp=error_dp, error_flow=error_flow,
                          valid_dp=validity_mask(pixels_dp, h, w, depth_dp),
                          valid_flow=validity_mask(grid + flow, h, w))


def _warp_scale(images: tuple[torch.Tensor, torch.Tensor, torch.Tensor], K: torch.Tensor,
                pred: Predictions, s: int, config: LossConfig) -> _ScaleWarp:
    """Step 1 at scale ``s``: images (``B×3×H×W``) area-resized to DepthNet's ``s``-th size, ``K``
    (``B×3×3`` of ``H×W``) rescaled, and :func:`_warp_direction` for both directions."""
    prev, cur, nxt = images
    H, W = cur.shape[-2:]
    depth = pred.depth_cur[s]
    h, w = depth.shape[-2:]
    K_s = scale_intrinsics(K, w / W, h / H)
    target = resize_image(cur, (h, w), mode="area")
    sources = {"bwd": resize_image(prev, (h, w), mode="area"), "fwd": resize_image(nxt, (h, w), mode="area")}
    flows = {"bwd": flow_at_size(pred.flow_bwd, (h, w)), "fwd": flow_at_size(pred.flow_fwd, (h, w))}
    source_depths = {"bwd": pred.depth_prev[s], "fwd": pred.depth_next[s]}
    poses = {"bwd": pred.pose_bwd, "fwd": pred.pose_fwd}
    grid = pixel_grid(h, w, dtype=cur.dtype, device=cur.device)
    dirs = {d: _warp_direction(target, sources[d], depth, source_depths[d], K_s, poses[d], flows[d], grid, config)
            for d in DIRECTIONS}
    return _ScaleWarp(index=s, K=K_s, target=target, depth=depth, dirs=dirs)


def _occlusion_by_direction(error_bwd: torch.Tensor, error_fwd: torch.Tensor,
                            config: LossConfig) -> dict[str, torch.Tensor]:
    """:func:`jointgeo.masks.occlusion_masks` of two ``B×1×h×w`` errors (detached), by direction."""
    masks = occlusion_masks(error_bwd.detach(), error_fwd.detach(), config.occlusion_delta,
                            config.occlusion_temperature)
    return dict(zip(DIRECTIONS, masks))


def _scale_masks(scale: _ScaleWarp, config: LossConfig, use_dynamic_mask: bool) -> _ScaleMasks:
    """Step 2: ``M_o`` from the detached errors of both directions, ``M_d`` of rigid vs. network
    flow, and the products each term is masked by (see :func:`total_loss`)."""
    b, f = scale.dirs["bwd"], scale.dirs["fwd"]
    occ_flow = _occlusion_by_direction(b.error_flow, f.error_flow, config)
    occ_dp = (occ_flow if config.depth_occlusion_from == "flow"
              else _occlusion_by_direction(b.error_dp, f.error_dp, config))
    static = {}
    for d, w in scale.dirs.items():
        static[d] = (dynamic_mask(w.rigid.detach(), w.flow.detach(), config.dynamic_alpha1, config.dynamic_alpha2)
                     if use_dynamic_mask else torch.ones_like(w.valid_dp))
    dirs = scale.dirs
    return _ScaleMasks(
        occlusion_dp=occ_dp, occlusion_flow=occ_flow, static=static,
        depth={d: w.valid_dp * occ_dp[d] * static[d] for d, w in dirs.items()},
        flow={d: w.valid_flow * (occ_flow[d] if config.occlusion_mask_flow else 1.0) for d, w in dirs.items()},
        cross={d: w.valid_dp * w.valid_flow * occ_flow[d] * static[d] for d, w in dirs.items()})


def _masked_mean_both(maps: dict[str, torch.Tensor], masks: dict[str, torch.Tensor]) -> torch.Tensor:
    """:func:`masked_mean` over both directions at once (``B×1×h×w`` maps and masks by direction):
    the mean over all pixels either direction keeps, a scalar."""
    return masked_mean(torch.cat([maps[d] for d in DIRECTIONS], 1), torch.cat([masks[d] for d in DIRECTIONS], 1))


def _scale_terms(scale: _ScaleWarp, masks: _ScaleMasks, config: LossConfig,
                 computed: dict[str, bool]) -> dict[str, torch.Tensor]:
    """Step 3 at one scale: the scalar value of each computed term except ``epipolar``, in
    :data:`TERM_NAMES` order (smoothness already weighted by ``1/2^s``)."""
    dirs, s = scale.dirs, scale.index
    terms: dict[str, torch.Tensor] = {}
    if computed["photometric_depth"]:
        terms["photometric_depth"] = _masked_mean_both({d: w.error_dp for d, w in dirs.items()}, masks.depth)
    if computed["photometric_flow"]:
        terms["photometric_flow"] = _masked_mean_both({d: w.error_flow for d, w in dirs.items()}, masks.flow)
    if computed["depth_consistency"]:
        errors = {d: depth_consistency_error(sample_at(w.source_depth, w.pixels_dp)[0], w.depth_dp.clamp_min(1e-3))
                  for d, w in dirs.items()}
        terms["depth_consistency"] = _masked_mean_both(errors, masks.depth)
    if computed["flow_consistency"]:
        error = flow_direction_consistency_error(dirs["fwd"].flow, dirs["bwd"].flow, config.flow_consistency_form)
        terms["flow_consistency"] = masked_mean(error, masks.static["bwd"] * masks.static["fwd"])
    if computed["depth_flow_consistency"]:
        errors = {d: depth_flow_consistency_error(w.flow, w.rigid, config.depth_flow_consistency_form,
                                                  config.depth_flow_consistency_detach) for d, w in dirs.items()}
        terms["depth_flow_consistency"] = _masked_mean_both(errors, masks.cross)
    if computed["smooth_depth"]:
        terms["smooth_depth"] = smoothness_loss(_disparity_normalised(scale.depth), scale.target,
                                                config.smooth_alpha) / 2 ** s
    if computed["smooth_flow"]:
        terms["smooth_flow"] = 0.5 * (smoothness_loss(dirs["fwd"].flow, scale.target, config.smooth_alpha)
                                      + smoothness_loss(dirs["bwd"].flow, scale.target, config.smooth_alpha)) / 2 ** s
    return terms


def _epipolar_term(scale: _ScaleWarp, masks: _ScaleMasks, config: LossConfig,
                   generator: torch.Generator | None) -> tuple[torch.Tensor, dict[str, float]]:
    """``L_g`` at ``scale`` (the finest): the mean over the samples and directions where RANSAC
    found a model (none found: a zero), and the stats ``epipolar_found``, ``epipolar_fallback``."""
    losses, n_found, n_fallback = [], 0, 0
    batch = scale.target.shape[0]
    for d, w in scale.dirs.items():
        # F_est's points: static (M_d), non-occluded, valid. Where the pose is badly wrong, M_d
        # flags nearly everything as moving — exactly when L_g is needed; a sample with fewer than
        # epipolar_min_points static pixels then uses all valid, non-occluded ones (RANSAC rejects
        # the moving objects as outliers), counted in the stats.
        sel = masks.cross[d]
        few = sel.flatten(1).sum(1) < config.epipolar_min_points
        if bool(few.any()):
            sel = torch.where(few[:, None, None, None], w.valid_flow * masks.occlusion_flow[d], sel)
            n_fallback += int(few.sum())
        loss_d, found = epipolar_loss(w.flow, sel, w.pose, scale.K, max_points=config.epipolar_max_points,
                                      threshold_px=config.epipolar_threshold_px,
                                      confidence=config.epipolar_confidence,
                                      max_iters=config.epipolar_max_iters, generator=generator)
        losses.append(loss_d)
        n_found += int(found.sum())
    stats = {"epipolar_found": n_found / (2.0 * batch), "epipolar_fallback": n_fallback / (2.0 * batch)}
    return torch.cat(losses).sum() / max(n_found, 1), stats


def _finest_diagnostics(scale: _ScaleWarp, masks: _ScaleMasks, pred: Predictions
                        ) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
    """The finest scale's masks (:attr:`LossOutput.masks`) and the fraction of pixels they keep,
    with what a collapse to zero motion drives to zero (px of the finest scale, m of PoseNet's scale)."""
    out: dict[str, torch.Tensor] = {}
    for d, w in scale.dirs.items():
        out.update({f"valid_dp_{d}": w.valid_dp, f"valid_flow_{d}": w.valid_flow,
                    f"occlusion_dp_{d}": masks.occlusion_dp[d], f"occlusion_flow_{d}": masks.occlusion_flow[d],
                    f"static_{d}": masks.static[d]})
    b, f = scale.dirs["bwd"], scale.dirs["fwd"]
    stats = {"keep_depth": float(torch.cat(list(masks.depth.values())).mean()),
             "keep_flow": float(torch.cat(list(masks.flow.values())).mean()),
             "static": float(torch.cat(list(masks.static.values())).mean()),
             "flow_px": float(torch.cat([b.flow, f.flow], 1).detach().norm(dim=1).mean()) / 2 ** 0.5,
             "rigid_px": float(torch.cat([b.rigid, f.rigid], 1).detach().norm(dim=1).mean()) / 2 ** 0.5,
             "pose_t": float(torch.cat([pred.pose_bwd[:, :3, 3], pred.pose_fwd[:, :3, 3]]).detach().norm(dim=1).mean())}
    return out, stats


def _check_inputs(images: tuple[torch.Tensor, torch.Tensor, torch.Tensor], pred: Predictions,
                  num_scales: int) -> None:
    """ValueError for a caller's mistake: not three ``B×3×H×W`` images of one shape, or fewer depth
    maps than loss scales."""
    if len(images) != 3:
        raise ValueError(f"total_loss takes the triplet (I_t-1, I_t, I_t+1), got {len(images)} images")
    shapes = {tuple(im.shape) for im in images}
    cur = images[1]
    if len(shapes) != 1 or cur.dim() != 4 or cur.shape[1] != 3:
        raise ValueError(f"images must be three B×3×H×W tensors of one shape, got {sorted(shapes)}")
    for name in ("depth_prev", "depth_cur", "depth_next"):
        if len(getattr(pred, name)) < num_scales:
            raise ValueError(f"pred.{name} has {len(getattr(pred, name))} maps, the loss uses {num_scales} scales")


def computed_terms(config: LossConfig, weights: LossWeights) -> dict[str, bool]:
    """Which terms :func:`total_loss` computes: ``λ > 0`` and not switched off in ``config``."""
    computed = {name: getattr(weights, name) > 0 for name in TERM_NAMES}
    computed["flow_consistency"] &= config.flow_direction_consistency
    computed["epipolar"] &= config.epipolar
    return computed


def total_loss(images: tuple[torch.Tensor, torch.Tensor, torch.Tensor], K: torch.Tensor,
               pred: Predictions, config: LossConfig, weights: LossWeights,
               use_dynamic_mask: bool = True, generator: torch.Generator | None = None) -> LossOutput:
    """The paper's total loss (its equation "total_loss"), at ``config.num_scales`` scales::

        L = λ_ph^d M_v M_o M_d L_ph^d + λ_ph^f M_v M_o L_ph^f + λ_c^d M_v M_o M_d L_c^d
          + λ_c^f M_d L_c^f + λ_c^df M_v M_o M_d L_c^df + λ_s^d L_s^d + λ_s^f L_s^f + λ_g M_v M_o M_d L_g

    Args:
        images: ``(I_{t−1}, I_t, I_{t+1})``, each ``B×3×H×W`` RGB in [0, 1] (un-augmented: the
            networks may have seen colour-jittered copies, the reconstruction compares real colours).
        K: ``B×3×3`` intrinsics of ``H×W``.
        pred: the networks' outputs.
        config: loss parameters and ablation switches.
        weights: λ of the current stage.
        use_dynamic_mask: apply ``M_d`` (False where the stage trains the frameworks independently,
            or when the dynamic-mask ablation switch is off).
        generator: for the epipolar RANSAC's point subset (reproducible runs).

    Masks, per direction (``b``: ``t → t−1``, ``f``: ``t → t+1``), computed per scale without gradient:

    * ``M_v``: depth-pose correspondences inside the source image and in front of its camera (for
      the depth terms); flow correspondences inside it (for the flow terms);
    * ``M_o``: :func:`jointgeo.masks.occlusion_masks` of the flow's reconstruction errors for every
      term (``config.depth_occlusion_from = "depth"``: the depth-pose framework's own errors for the
      depth terms; see its comment for why not by default); ``L_c^df`` and ``L_g``, whose
      correspondences are the flow's, always use the flow's (flow errors separate occlusion from motion; a
      moving car raises the depth-pose error without being occluded, and is ``M_d``'s business);
      ``config.occlusion_mask_flow = False`` leaves it out of ``L_ph^f`` (see its comment);
    * ``M_d``: :func:`jointgeo.masks.dynamic_mask` of rigid vs. network flow; ``L_c^f`` takes the
      product of both directions' ``M_d`` (it compares the two flows of one pixel).

    Scales: scale ``s`` works at DepthNet's ``s``-th resolution ``≈ H/2^s × W/2^s``: images are
    area-resized, ``K`` rescaled, the flow taken from :func:`flow_at_size`. The per-scale terms are
    averaged, the smoothness terms of scale ``s`` weighted by ``1/2^s`` (monodepth2: coarse maps are
    smoother per pixel already). ``L_g`` is computed once, at the finest scale: a fundamental matrix
    is a global quantity and the RANSAC is the costliest step.

    A term whose ``λ`` is 0 or whose switch is off (:func:`computed_terms`) is not computed: it is
    absent from :attr:`LossOutput.terms` (the training log writes it as None), never a zero.
    ``config.rotation_equivariance_weight > 0`` adds ``L_rot`` (:func:`rotation_equivariance_error`, not
    the paper's) as the term ``rotation_equivariance``; it needs ``pred.pose_*_turned``.
    """
    _check_inputs(images, pred, config.num_scales)
    computed = computed_terms(config, weights)
    use_md = use_dynamic_mask and config.dynamic_mask
    n_scales = config.num_scales
    sums: dict[str, torch.Tensor] = {}
    epipolar = None
    masks_out: dict[str, torch.Tensor] = {}
    stats: dict[str, float] = {}
    for s in range(n_scales):
        scale = _warp_scale(images, K, pred, s, config)
        masks = _scale_masks(scale, config, use_md)
        for name, value in _scale_terms(scale, masks, config, computed).items():
            sums[name] = sums[name] + value if name in sums else value
        if s == 0:
            if computed["epipolar"]:
                epipolar, epipolar_stats = _epipolar_term(scale, masks, config, generator)
                stats.update(epipolar_stats)
            masks_out, finest_stats = _finest_diagnostics(scale, masks, pred)
            stats.update(finest_stats)

    terms = {name: value / n_scales for name, value in sums.items()}
    if epipolar is not None:
        terms["epipolar"] = epipolar
    total = images[1].new_zeros(())
    for name in TERM_NAMES:
        if name in terms:
            total = total + getattr(weights, name) * terms[name]
    if config.rotation_equivariance_weight > 0:
        if pred.pose_fwd_turned is None or pred.rotation_aug is None:
            raise ValueError("rotation_equivariance_weight > 0 but the predictions hold no turned view's poses")
        targets = ((pred.pose_bwd, pred.pose_fwd) if pred.pose_fwd_target is None
                   else (pred.pose_bwd_target, pred.pose_fwd_target))
        terms["rotation_equivariance"] = rotation_equivariance_error(
            *targets, pred.pose_bwd_turned, pred.pose_fwd_turned, pred.rotation_aug).mean()
        total = total + config.rotation_equivariance_weight * terms["rotation_equivariance"]
    return LossOutput(total=total, terms=terms, masks=masks_out, stats=stats)
