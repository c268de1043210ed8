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
from .geometry.warping import resize_flow, sample_at, warp_with_flow
from .masks import dynamic_mask, occlusion_masks, validity_mask

__all__ = ["photometric_error", "smoothness_loss", "depth_consistency_error",
           "depth_flow_consistency_error", "flow_direction_consistency_error", "epipolar_loss",
           "masked_mean", "Predictions", "LossOutput", "TERM_NAMES", "total_loss", "flow_at_size"]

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


def masked_mean(values: torch.Tensor, mask: torch.Tensor, min_count: float = 1.0) -> torch.Tensor:
    """``Σ M·v / Σ M`` over every element (the denominator at least ``min_count``), a scalar."""
    mask = mask.expand_as(values)
    return (values * mask).sum() / mask.sum().clamp_min(min_count)


# --- the total loss -----------------------------------------------------------------------------

@dataclass
class Predictions:
    """What the three networks predicted for a batch of triplets ``(I_{t−1}, I_t, I_{t+1})``.

    Attributes:
        depth_prev, depth_cur, depth_next: DepthNet outputs (4 maps ``B×1×h_s×w_s``, finest first).
        pose_bwd, pose_fwd: ``B×4×4`` ``T_t_{t−1}``, ``T_t_{t+1}`` (PoseNet).
        flow_bwd, flow_fwd: FlowNet outputs ``t → t−1``, ``t → t+1`` (≥ 4 maps ``B×2×h×w`` finest
            first, pixels of their own size).
    """

    depth_prev: list[torch.Tensor]
    depth_cur: list[torch.Tensor]
    depth_next: list[torch.Tensor]
    pose_bwd: torch.Tensor
    pose_fwd: torch.Tensor
    flow_bwd: list[torch.Tensor]
    flow_fwd: list[torch.Tensor]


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
    area-resized, ``K`` rescaled, the flow taken from :func:`flow_at_size`. The per-scale totals are
    averaged, the smoothness terms of scale ``s`` weighted by ``1/2^s`` (monodepth2: coarse maps are
    smoother per pixel already). ``L_g`` is computed once, at the finest scale: a fundamental matrix
    is a global quantity and the RANSAC is the costliest step.
    """
    prev, cur, nxt = images
    B, _, H, W = cur.shape
    sw = weights
    computed = {name: getattr(sw, name) > 0 for name in TERM_NAMES}
    computed["flow_consistency"] &= config.flow_direction_consistency
    computed["epipolar"] &= config.epipolar
    use_md = use_dynamic_mask and config.dynamic_mask

    sums = {name: cur.new_zeros(()) for name in TERM_NAMES if computed[name] and name != "epipolar"}
    scaled_total = cur.new_zeros(())
    epipolar = None
    masks_out: dict[str, torch.Tensor] = {}
    stats: dict[str, float] = {}
    n_scales = config.num_scales
    for s in range(n_scales):
        depth_t = pred.depth_cur[s]
        h, w = depth_t.shape[-2:]
        K_s = scale_intrinsics(K, w / W, h / H)
        tgt = resize_image(cur, (h, w), mode="area")
        srcs = {"bwd": resize_image(prev, (h, w), mode="area"), "fwd": resize_image(nxt, (h, w), mode="area")}
        src_depth = {"bwd": pred.depth_prev[s], "fwd": pred.depth_next[s]}
        poses = {"bwd": pred.pose_bwd, "fwd": pred.pose_fwd}
        flows = {"bwd": flow_at_size(pred.flow_bwd, (h, w)), "fwd": flow_at_size(pred.flow_fwd, (h, w))}
        grid = pixel_grid(h, w, dtype=cur.dtype, device=cur.device)

        err_dp, err_f, valid_dp, valid_f, z_dp, pix_dp, rigid = {}, {}, {}, {}, {}, {}, {}
        for d in ("bwd", "fwd"):
            pix_dp[d], z_dp[d] = reproject(depth_t, K_s, poses[d])
            rigid[d] = pix_dp[d] - grid
            warped_dp, _ = sample_at(srcs[d], pix_dp[d])
            valid_dp[d] = validity_mask(pix_dp[d], h, w, z_dp[d])
            err_dp[d] = photometric_error(warped_dp, tgt, config.beta1, config.beta2)
            warped_f, _ = warp_with_flow(srcs[d], flows[d])
            valid_f[d] = validity_mask(grid + flows[d], h, w)
            err_f[d] = photometric_error(warped_f, tgt, config.beta1, config.beta2)
        occ_f = dict(zip(("bwd", "fwd"), occlusion_masks(err_f["bwd"].detach(), err_f["fwd"].detach(),
                                                         config.occlusion_delta, config.occlusion_temperature)))
        if config.depth_occlusion_from == "flow":
            occ_dp = occ_f
        else:
            occ_dp = dict(zip(("bwd", "fwd"), occlusion_masks(err_dp["bwd"].detach(), err_dp["fwd"].detach(),
                                                              config.occlusion_delta, config.occlusion_temperature)))
        static = {d: (dynamic_mask(rigid[d].detach(), flows[d].detach(), config.dynamic_alpha1,
                                   config.dynamic_alpha2) if use_md else torch.ones_like(valid_dp[d]))
                  for d in ("bwd", "fwd")}
        m_depth = {d: valid_dp[d] * occ_dp[d] * static[d] for d in ("bwd", "fwd")}
        m_flow = {d: valid_f[d] * (occ_f[d] if config.occlusion_mask_flow else 1.0) for d in ("bwd", "fwd")}
        m_cross = {d: valid_dp[d] * valid_f[d] * occ_f[d] * static[d] for d in ("bwd", "fwd")}

        def both(maps, masks):
            return masked_mean(torch.cat([maps["bwd"], maps["fwd"]], 1),
                               torch.cat([masks["bwd"], masks["fwd"]], 1))

        terms_s: dict[str, torch.Tensor] = {}
        if computed["photometric_depth"]:
            terms_s["photometric_depth"] = both(err_dp, m_depth)
        if computed["photometric_flow"]:
            terms_s["photometric_flow"] = both(err_f, m_flow)
        if computed["depth_consistency"]:
            dc = {}
            for d in ("bwd", "fwd"):
                sampled, _ = sample_at(src_depth[d], pix_dp[d])
                dc[d] = depth_consistency_error(sampled, z_dp[d].clamp_min(1e-3))
            terms_s["depth_consistency"] = both(dc, m_depth)
        if computed["flow_consistency"]:
            fc = flow_direction_consistency_error(flows["fwd"], flows["bwd"], config.flow_consistency_form)
            terms_s["flow_consistency"] = masked_mean(fc, static["bwd"] * static["fwd"])
        if computed["depth_flow_consistency"]:
            dfc = {d: depth_flow_consistency_error(flows[d], rigid[d], config.depth_flow_consistency_form,
                                                   config.depth_flow_consistency_detach) for d in ("bwd", "fwd")}
            terms_s["depth_flow_consistency"] = both(dfc, m_cross)
        if computed["smooth_depth"]:
            terms_s["smooth_depth"] = smoothness_loss(_disparity_normalised(depth_t), tgt,
                                                      config.smooth_alpha) / 2 ** s
        if computed["smooth_flow"]:
            terms_s["smooth_flow"] = 0.5 * (smoothness_loss(flows["fwd"], tgt, config.smooth_alpha)
                                            + smoothness_loss(flows["bwd"], tgt, config.smooth_alpha)) / 2 ** s
        if computed["epipolar"] and s == 0:
            losses, n_found, n_fallback = [], 0, 0
            for d in ("bwd", "fwd"):
                # F_est's points: static (M_d), non-occluded, valid. Where the pose is badly wrong,
                # M_d flags nearly everything as moving — exactly when L_g is needed; a sample with
                # fewer than epipolar_min_points static pixels then uses all valid, non-occluded
                # ones (RANSAC rejects the moving objects as outliers), counted in the stats.
                sel = m_cross[d]
                few = sel.flatten(1).sum(1) < config.epipolar_min_points
                if bool(few.any()):
                    sel = torch.where(few[:, None, None, None], valid_f[d] * occ_f[d], sel)
                    n_fallback += int(few.sum())
                loss_d, found = epipolar_loss(flows[d], sel, poses[d], K_s,
                                              max_points=config.epipolar_max_points,
                                              threshold_px=config.epipolar_threshold_px,
                                              confidence=config.epipolar_confidence,
                                              max_iters=config.epipolar_max_iters, generator=generator)
                losses.append(loss_d)
                n_found += int(found.sum())
            # Mean over the samples where RANSAC found a model (none found: a zero, and stats say so).
            epipolar = torch.cat(losses).sum() / max(n_found, 1)
            stats["epipolar_found"] = n_found / (2.0 * B)
            stats["epipolar_fallback"] = n_fallback / (2.0 * B)

        for name, value in terms_s.items():
            sums[name] = sums[name] + value
            scaled_total = scaled_total + getattr(sw, name) * value

        if s == 0:
            for d in ("bwd", "fwd"):
                masks_out.update({f"valid_dp_{d}": valid_dp[d], f"valid_flow_{d}": valid_f[d],
                                  f"occlusion_dp_{d}": occ_dp[d], f"occlusion_flow_{d}": occ_f[d],
                                  f"static_{d}": static[d]})
            stats.update({f"keep_{k}": float(v.mean()) for k, v in
                          (("depth", torch.cat(list(m_depth.values()))), ("flow", torch.cat(list(m_flow.values())))) })
            stats["static"] = float(torch.cat(list(static.values())).mean())
            # What a collapse to zero motion drives to zero (px of the finest scale, m of PoseNet's scale):
            stats["flow_px"] = float(torch.cat([flows["bwd"], flows["fwd"]], 1).detach().norm(dim=1).mean()) / 2 ** 0.5
            stats["rigid_px"] = float(torch.cat([rigid["bwd"], rigid["fwd"]], 1).detach().norm(dim=1).mean()) / 2 ** 0.5
            stats["pose_t"] = float(torch.cat([pred.pose_bwd[:, :3, 3], pred.pose_fwd[:, :3, 3]]).detach().norm(dim=1).mean())

    terms = {name: value / n_scales for name, value in sums.items()}
    total = scaled_total / n_scales
    if epipolar is not None:
        terms["epipolar"] = epipolar
        total = total + sw.epipolar * epipolar
    return LossOutput(total=total, terms=terms, masks=masks_out, stats=stats)
