"""Typed training configuration: one base config plus per-stage overrides (ARFlow-style).

A training YAML (``configs/train/*.yaml``) is a mapping with the sections of :class:`TrainConfig`;
``base: other.yaml`` (relative to the file) inherits another file, deep-merged (mappings merge
key by key, lists and scalars are replaced). ``stages`` lists the schedule; each stage is
``{name, iterations}`` plus optional ``loss`` / ``optim`` overrides applied *to the base sections*
(not to the previous stage), so every stage reads as "the base, except …"::

    stages:
      - {name: independent, iterations: 1000, loss: {dynamic_mask: false}}
      - {name: joint, iterations: 1000, loss: {weights: [1, 1, 0.1, 0.01, 1, 10, 0.5, 0]}}

The dataclass defaults mirror ``configs/train/base.yaml`` (a test checks). Files are read and typed
by the one config loader (:mod:`vo_core.presets`): unknown keys and ill-typed values raise
:class:`~vo_core.errors.InputError` naming the file and the key: a typo must never fall back to a
default silently.
"""

from __future__ import annotations

import copy
import dataclasses
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping

from vo_core.configs import config_path
from vo_core.presets import (at_least, build_config, deep_merge, in_range, non_negative, one_of, positive, read_yaml,
                             require)

__all__ = ["LossWeights", "LossConfig", "AugmentConfig", "DataConfig", "ValidationConfig",
           "OptimConfig", "LogConfig", "StageConfig", "ResolvedStage", "TrainConfig",
           "load_train_config", "deep_merge", "TRAIN_CONFIG_DIR"]

#: ``configs/train`` of the checkout (presets: base, paper, smoke, cpu_hour).
TRAIN_CONFIG_DIR = config_path("train")


@dataclass(frozen=True)
class LossWeights:
    """The paper's ``λ = [λ_ph^d, λ_ph^f, λ_c^d, λ_c^f, λ_c^df, λ_s^d, λ_s^f, λ_g]``.

    Defaults: stage 1 of the paper, ``[1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]``. In YAML either
    the 8-vector in this order or a mapping of the field names.
    """

    photometric_depth: float = 1.0
    photometric_flow: float = 1.0
    depth_consistency: float = 0.1
    flow_consistency: float = 0.01
    depth_flow_consistency: float = 0.0
    smooth_depth: float = 10.0
    smooth_flow: float = 0.5
    epipolar: float = 0.0
    #: The YAML list form: the fields in this order (:func:`vo_core.presets.build_config`).
    sequence_form: typing.ClassVar[str] = "[ph_d, ph_f, c_d, c_f, c_df, s_d, s_f, g]"

    def __post_init__(self):
        non_negative(self, *(f.name for f in dataclasses.fields(self)), fix="give every λ as a number >= 0")

    def as_vector(self) -> list[float]:
        return [getattr(self, f.name) for f in dataclasses.fields(self)]

    @classmethod
    def from_value(cls, value) -> "LossWeights":
        """The weights of an instance, the 8-vector or a mapping of the field names."""
        return build_config(cls, value, where="loss.weights")


@dataclass(frozen=True)
class LossConfig:
    """Loss parameters (paper values) and the ablation switches of its contributions."""

    weights: LossWeights = field(default_factory=LossWeights)
    #: L_ph = β₁|I′ − I| + β₂ SSIM-loss.
    beta1: float = 0.15
    beta2: float = 0.85
    #: α of the edge-aware smoothness weight e^{−α|∇²I|}; the paper gives none. 150 is ARFlow's
    #: edge constant for its second-order smoothness. With UnFlow's 10 the paper's λ_s^d = 10 makes a
    #: flat depth map beat the true one in the total loss on the synthetic drive (measured; a test
    #: checks that the truth wins at 150), and training collapses to a constant depth.
    smooth_alpha: float = 150.0
    #: Occlusion mask threshold δ (OAUnFlow) and the error scale τ of its softmax (see masks.py).
    occlusion_delta: float = 0.48
    occlusion_temperature: float = 0.00392156862745098  # 1/255: errors read in grey levels
    #: Dynamic mask thresholds.
    dynamic_alpha1: float = 0.01
    dynamic_alpha2: float = 0.5
    #: "unit" (|F_f/‖F_f‖ + F_b/‖F_b‖|) or "paper" (|F_f/‖F_f‖² + F_b/‖F_b‖²|); see losses.py.
    flow_consistency_form: Literal["unit", "paper"] = "unit"
    num_scales: int = 4
    #: L_c^df (losses.depth_flow_consistency_error): "paper" (px, as printed) or "relative"
    #: (normalised by the two flows' magnitudes); ``detach``: the side that is a fixed target
    #: ("none": both learn, the paper; "flow": FlowNet's flow is the target of depth and pose;
    #: "rigid"). The default, relative + flow, is the fix of the joint stages' collapse (issue 13).
    #: Why: |F_net − F_rig| in px is of degree 1 in the motion, so any disagreement is cut by
    #: shrinking both flows — PoseNet's translation and FlowNet's flow together — and its per-pixel
    #: gradient (1/px) is ~100x the photometric terms', so at λ = 1 it wins. Measured on the smoke
    #: drive, the joint stage for 8 iterations from the v1 weights, λ_c^df = 1 at once (train-batch
    #: mean |F_net| px / |F_rig| px / |t| of PoseNet, then validation flow EPE px / AbsRel; start
    #: 1.80 / 1.95 / 0.0106, 1.78 / 0.253):
    #:   λ_c^df = 0 (control)   1.82 / 2.45 / 0.0121   1.54 / 0.264
    #:   paper, none            0.53 / 0.77 / 0.0058   2.98 / 0.322   (the collapse)
    #:   relative, none         1.26 / 1.76 / 0.0083   2.29 / 0.235   (the flow still copies the rigid flow)
    #:   paper, flow            1.85 / 1.32 / 0.0075   1.54 / 0.288
    #:   relative, flow         1.85 / 1.59 / 0.0076   1.54 / 0.258   (the default)
    #: From v1 on the CPU hour's synthetic drive at 208x64 (26 iterations; start 3.5 px flow,
    #: |t| 0.011, EPE 3.51, AbsRel 0.291): paper 0.80 px / 0.0046, EPE 5.75, AbsRel 0.368 (20 its);
    #: relative, none 3.57 px / 0.0093, EPE 3.84, AbsRel 0.350; relative, flow 3.94 px / 0.0107,
    #: EPE 3.70, AbsRel 0.345. The limit, measured on ablation_small_joint.yaml (128x64, after a
    #: warm start and 100 stage-1 iterations, FlowNet still at a zero flow's EPE, 4.08 px): the
    #: paper's form and relative/none both collapse (flow 0.6 -> 0.03 px, depth flat: AbsRel 0.63);
    #: relative/flow keeps the motion (flow 0.8 -> 1.1 px, |t| 0.0074 -> 0.0059) but the depth
    #: follows that wrong flow (AbsRel 0.41 -> 1.57 at λ = 1, 0.72 at λ = 0.1). The fix stops the
    #: collapse; the joint stage helps depth only once FlowNet's flow is a better target than it.
    depth_flow_consistency_form: Literal["paper", "relative"] = "relative"
    depth_flow_consistency_detach: Literal["none", "flow", "rigid"] = "flow"
    #: Apply M_o to the flow photometric term (the paper does). M_o keeps at most one direction per
    #: pixel (δ < 0.5); depth is shared by both directions, but each flow direction is free per
    #: pixel, so the direction M_o drops there is left unsupervised. Measured on the synthetic drive
    #: (208×64, flow alone, 100 iterations): validation EPE 6.13 → 6.46 px with it (worse than a zero
    #: flow's 5.83), 6.13 → 5.54 px without. The CPU presets switch it off; base keeps the paper.
    occlusion_mask_flow: bool = True
    #: Whose reconstruction errors give M_o for the depth-pose terms: "flow" (default) or "depth"
    #: (the depth-pose framework's own). The paper does not say. M_o keeps per pixel the direction
    #: with the smaller error; from depth-pose errors that choice is PoseNet's to make. Measured here
    #: (CPU hour, "depth"): PoseNet learnt one constant motion for both neighbours, always right for
    #: one of them, and M_o hid the other on every pixel (time reversal cannot break that: the constant
    #: stays right for one neighbour). The
    #: flow's errors depend on FlowNet alone, so both of PoseNet's motions must be right.
    depth_occlusion_from: Literal["flow", "depth"] = "flow"
    # --- ablation switches (the paper's contributions; attention is model.pose.attention) ---
    dynamic_mask: bool = True
    flow_direction_consistency: bool = True
    epipolar: bool = True
    #: RANSAC of F_est: points per sample, inlier threshold (px), confidence, iterations.
    epipolar_max_points: int = 2000
    #: Fewer static pixels than this in a sample: F_est from all valid, non-occluded ones instead.
    epipolar_min_points: int = 200
    epipolar_threshold_px: float = 1.0
    epipolar_confidence: float = 0.99
    epipolar_max_iters: int = 500
    # --- the supervised warm start (a stage with ``supervised: true``; jointgeo/supervised.py) ---
    #: Weights of its three terms against the synthetic world's exact ground truth: depth (the form
    #: below), flow (multi-scale EPE in px on non-occluded pixels), pose (L1, m and rad).
    gt_depth_weight: float = 1.0
    gt_flow_weight: float = 0.1
    gt_pose_weight: float = 1.0
    #: "silog": Eigen et al.'s scale-invariant log error with their λ = 0.5; "inv_l1": L1 on
    #: inverse depth (monodepth2's disparity space).
    gt_depth_form: Literal["silog", "inv_l1"] = "silog"
    gt_silog_lambda: float = 0.5
    #: The scale of the targets. "network" (default): per sample, the GT depth and both GT
    #: translations are multiplied by the one factor that matches the GT depth to the predicted one
    #: (the geometric mean ratio, no gradient), so the warm start teaches structure, flow,
    #: rotation and the direction and *relative* size of the motion in the networks' own scale —
    #: the one the self-supervised stages need consistent and cannot fix. "metric": the world's
    #: metres. Measured on the smoke drive (lr 1e-3, 15 iterations): metric targets spend the whole
    #: stage moving DepthNet from its initial 0.2 m towards the world's ~10 m (silog 9.7 → 2.1,
    #: AbsRel unchanged 0.513), into the sigmoid's flat end.
    gt_scale: Literal["network", "metric"] = "network"
    #: Depth GT beyond this (m) is not supervised (the Eigen cap; the synthetic sky has none).
    gt_max_depth: float = 80.0
    #: PWC-Net's multi-scale weights, finest first (its α of levels 2..6); FlowNet's outputs beyond
    #: the list are not supervised.
    gt_flow_level_weights: tuple[float, ...] = (0.32, 0.08, 0.02, 0.01, 0.005)
    #: Rotation vector error (rad) weighted against translation (m): a frame's rotation is ~100x
    #: smaller than its translation (DeepVO weights it by κ = 100 on the squared error: 10 on L1).
    gt_rotation_weight: float = 10.0
    # --- rotation equivariance (not in the paper; off by default) ---
    #: Weight of the rotation-equivariance term (losses.rotation_equivariance_error): PoseNet also sees
    #: the triplet with ``I_{t+1}`` replaced by the exact view of a camera turned by a random rotation
    #: (geometry.rotation_warp), and its two motions must then be the unturned ones, the forward one
    #: turned by that rotation. Why: trained on the photometric terms alone PoseNet reports a fraction
    #: of the true yaw (slope 0.1-0.6 on real clips, ~0 on KITTI 01's curve) though the loss prefers the
    #: true rotation (benchmarks/bench_posenet_rotation.py); a pure rotation is the one motion whose
    #: image change is known whatever the depth, so it gives rotation a direct target. Peers: ARFlow's
    #: augmentation-as-regularisation (the prediction on the original input, detached, is the target of
    #: the prediction on the transformed one). 0: the term is not computed.
    #: Measured (configs/train/real_416_rotaug*.yaml: real_416_longer's stage 1 continued 400 iterations, against
    #: the same continuation without the term): the term's residual [rad]; PoseNet's rotation error [deg/frame]
    #: and yaw gain on KITTI 03 701-800 (jointgeo.validation); learned's rotation error on KITTI 01 / 03 701-800
    #: and ATE [m] on KITTI 01 / 03 701-800 / 00 / 03 301-800 (bench_real_clips.py; the last two trained on);
    #: LiDAR AbsRel:
    #:   0 (control):         -     | 0.489, 0.13 | 1.717 / 0.485 | 3.197 / 1.312 / 3.382 / 8.781  | 0.228
    #:   1:                   0.038 | 0.442, 0.20 | 1.721 / -     | 3.188 / -     / 4.529 / 11.510 | 0.247
    #:   5:                   0.029 | 0.208, 0.81 | 0.823 / 0.208 | 1.624 / 1.205 / 2.962 / 22.546 | 0.268
    #:   5, yaw only (1 axis): 0.019 | 0.214, 0.83 | 0.877 / 0.215 | 1.851 / 1.277 / 3.447 / 20.236 | 0.259
    #:   5, 800 iterations:   0.023 | -           | 0.764 / 0.229 | 1.762 / 1.234 / 3.230 / 27.374 | -
    #:   5, rotation_aug_crop: 0.028 | 0.244, 0.73 | 0.878 / 0.244 | 1.879 / 1.313 / 3.439 / 10.486 | 0.232
    #:   (v1, the shipped 208x64 weights, for reference: learned 1.775 / 0.660 deg/frame, 3.212 / 1.328 / 5.801 /
    #:   15.280 m)
    #: At 5 it halves PoseNet's rotation error on frames it never saw, but over-reads the trained KITTI 00's
    #: turns (yaw slope 0.80 -> 1.52, 1.72 at 800), loses the KITTI 03 video it trained on and some depth;
    #: hybrid, posed by geometry, is unchanged (KITTI 01 / 00 0.127 / 0.285 -> 0.109 / 0.305 m). Most of that
    #: cost was the turned view's replicated border (its width tells the turn): cut from every image alike
    #: (rotation_aug_crop) the depth and the trained video come back near the control's (LiDAR 0.232, KITTI 03
    #: 10.5 m) and most of the gain on unseen frames stays; KITTI 00's slope 1.29. Off until weights trained with
    #: it are scored in full and shipped (configs/train/real_416_rotaug5_crop.yaml).
    rotation_equivariance_weight: float = 0.0
    #: Bounds (deg) of the random rotation about the camera's x (pitch), y (yaw) and z (roll).
    rotation_aug_max_deg: tuple[float, float, float] = (1.0, 3.0, 1.0)
    #: Cut the border the turned view has past the image (replicated pixels, whose width tells the turn's size)
    #: from all four images alike (the largest centred crop every view fills, resized back; K zoomed), PoseNet's
    #: targets then its motions for the cropped real triplet.
    rotation_aug_crop: bool = False

    def __post_init__(self):
        object.__setattr__(self, "rotation_aug_max_deg", tuple(float(v) for v in self.rotation_aug_max_deg))
        require(len(self.rotation_aug_max_deg) == 3 and all(0.0 <= v <= 15.0 for v in self.rotation_aug_max_deg),
                f"loss rotation_aug_max_deg {list(self.rotation_aug_max_deg)} is invalid",
                "give three angles in degrees, 0-15, about x (pitch), y (yaw) and z (roll)")
        non_negative(self, "rotation_equivariance_weight")
        one_of(self, "flow_consistency_form", "depth_flow_consistency_form", "depth_flow_consistency_detach",
               "depth_occlusion_from", "gt_depth_form", "gt_scale")
        non_negative(self, "gt_depth_weight", "gt_flow_weight", "gt_pose_weight", "gt_rotation_weight",
                     "dynamic_alpha1", "dynamic_alpha2")
        in_range(self, 0.0, 1.0, "gt_silog_lambda")
        positive(self, "gt_max_depth", "occlusion_temperature")
        in_range(self, 1, 4, "num_scales", fix="DepthNet predicts 4 scales; use 4 (the paper) or fewer")
        in_range(self, 0.0, 1.0, "occlusion_delta", bounds="()")


@dataclass(frozen=True)
class AugmentConfig:
    """Training augmentation: colour jitter (network inputs only), horizontal flip (K adjusted) and
    time reversal."""

    flip_prob: float = 0.5
    #: Play the triplet backwards, ``(t+1, t, t−1)``, with this probability. Not in the paper; off by
    #: default. A driving camera nearly always moves forward, and a PoseNet that starts from that
    #: prior (one forward motion, its inverse for the previous frame) is what lets the depth learn
    #: early: measured here, PoseNet needs ~500 iterations even *supervised* before it reads the
    #: direction of motion from the images, and with reversed clips the self-supervised CPU hour
    #: learnt no depth at all (AbsRel 0.634 = the constant initial depth after 250 iterations).
    #: For data that also moves backwards (handheld video), turn it on.
    reverse_prob: float = 0.0
    jitter_prob: float = 0.5
    #: Jitter ranges (torchvision ColorJitter semantics: factor in [1 − x, 1 + x]; hue shift ± x turns).
    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.2
    hue: float = 0.05


@dataclass(frozen=True)
class ValidationConfig:
    """Held-back frames with ground truth, scored before training and after each stage."""

    #: Source specs as in :class:`DataConfig` (default: a synthetic drive with another seed).
    sources: tuple[dict[str, Any], ...] = ({"synthetic": {"seed": 1000, "num_frames": 40}},)
    #: At most this many triplets, evenly spread over the sources' triplets.
    max_triplets: int = 20
    #: Also validate every N iterations (0: only before training and at the end of each stage).
    every: int = 0


@dataclass(frozen=True)
class DataConfig:
    """Training frames: sources, resolution, static-frame filter, augmentation.

    A source spec is a mapping of :func:`vo_core.sources.factory.open_source` keywords (one input
    among ``images``, ``kitti``, ``kitti_raw``, ``video``, ``euroc``, ``tum``, plus ``calib``, ``seq``,
    ``stride``, ``max_frames`` …), or ``{synthetic: {SyntheticConfig fields}}``, or
    ``{kitti_raw_split: FILE, data_root: DIR}`` for the Eigen/Zhou split files. Relative paths are
    relative to the YAML file that names them.
    """

    width: int = 416
    height: int = 128
    sources: tuple[dict[str, Any], ...] = ({"synthetic": {"seed": 0, "num_frames": 200}},)
    #: Drop triplets whose median sparse (LK) flow between t−1 and t+1 is below this (px at the
    #: training resolution): a camera standing still teaches depth nothing. 0 disables.
    static_flow_px: float = 1.0
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    #: Frames kept decoded in memory (False: read from disk per sample, for large data sets).
    cache_frames: bool = True
    #: Frames of the supervised warm-start stages (``supervised: true``): a source with exact depth,
    #: flows, occlusions and poses — the synthetic world (another drive than validation's seed 1000).
    warm_start_sources: tuple[dict[str, Any], ...] = ({"synthetic": {"seed": 0, "num_frames": 200}},)

    def __post_init__(self):
        require(self.width >= 64 and self.height >= 32, f"data size {self.width}x{self.height} is too small",
                "use at least 64x32 (PWC-Net's 6 pyramid levels), e.g. 416x128")
        require(len(self.sources) > 0, "data.sources is empty", "name at least one frame source")


@dataclass(frozen=True)
class OptimConfig:
    """Adam (β = (0.9, 0.999)), lr 1e-4 → 1e-5 after 200 K iterations (the paper)."""

    lr: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    #: Global iterations at which the lr is multiplied by ``lr_gamma``.
    lr_milestones: tuple[int, ...] = (200000,)
    lr_gamma: float = 0.1
    batch_size: int = 4
    weight_decay: float = 0.0
    #: Clip the global gradient norm (0: off).
    grad_clip: float = 0.0
    #: DepthNet is held fixed (its constant initial depth) for the first N global iterations while
    #: PoseNet and FlowNet train. Not in the paper (which starts from an ImageNet encoder); from
    #: scratch, measured on the synthetic drive at 208×64: without it the depth falls into a sigmoid
    #: bound within 5 iterations and never leaves it (AbsRel frozen at 0.634); with 80 iterations
    #: PoseNet first learns the forward motion against the constant depth, then the depth gains
    #: structure (jointgeo/nets/depth_decoder.py says why the initial depth is constant).
    depth_frozen_iterations: int = 200
    #: Over the first N iterations of each stage after the first, every λ moves linearly from the
    #: previous stage's value to this stage's. Not in the paper. Measured here (CPU hour, switched
    #: on at once): λ_c^df = 1 meets an Adam state tuned to stage 1's small gradients; within 30
    #: iterations the flow fell to zero and the depth to a constant (validation EPE 3.27 → 6.29 px,
    #: AbsRel 0.29 → 0.63) — zero motion satisfies the depth-flow consistency exactly.
    weight_ramp_iterations: int = 2000

    def __post_init__(self):
        positive(self, "lr")
        at_least(self, 1, "batch_size")
        non_negative(self, "depth_frozen_iterations", "weight_ramp_iterations")


@dataclass(frozen=True)
class LogConfig:
    """Logging cadence (iterations)."""

    every: int = 10
    checkpoint_every: int = 500
    #: Also keep each stage's final weights as ``stage{n}_{name}.pt`` (float16, no optimiser state:
    #: 42 MB instead of the checkpoint's 254 MB for the lite networks), so an ablation or a later
    #: stage that went wrong can be compared with the stage before it.
    keep_stage_checkpoints: bool = True
    tensorboard: bool = True
    #: At each validation, a PNG of the depth and flow of held-back frames (jointgeo/preview.py).
    previews: bool = True


@dataclass(frozen=True)
class StageConfig:
    """One stage of the schedule: its length and its overrides of the base ``loss``/``optim``."""

    name: str
    iterations: int
    loss: Mapping[str, Any] = field(default_factory=dict)
    optim: Mapping[str, Any] = field(default_factory=dict)
    #: A supervised warm start on ``data.warm_start_sources``' ground truth (jointgeo/supervised.py)
    #: instead of the self-supervised total loss; put it before the paper's three stages, as PWC-Net
    #: is trained on synthetic data before its self-supervised fine-tuning.
    supervised: bool = False

    def __post_init__(self):
        require(self.iterations >= 1, f"stage {self.name!r} has {self.iterations} iterations", "give >= 1")


@dataclass(frozen=True)
class ResolvedStage:
    """A stage with its overrides applied: what the trainer uses."""

    index: int
    name: str
    iterations: int
    loss: LossConfig
    optim: OptimConfig
    supervised: bool = False


def _paper_stages() -> tuple:
    # The paper's three stages (their lengths are not given in the paper; base.yaml mirrors these).
    return (StageConfig("independent", 100000, {"dynamic_mask": False,
                                                "weights": [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}),
            StageConfig("joint", 100000, {"weights": [1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.0]}),
            StageConfig("epipolar", 100000, {"weights": [1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.1]}))


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; :meth:`stage` resolves one stage's overrides."""

    #: ``{preset: NAME|PATH, depth: {...}, pose: {...}, flow: {...}}`` (jointgeo.factory sections).
    model: Mapping[str, Any] = field(default_factory=lambda: {"preset": "default"})
    data: DataConfig = field(default_factory=DataConfig)
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    log: LogConfig = field(default_factory=LogConfig)
    stages: tuple[StageConfig, ...] = field(default_factory=_paper_stages)
    seed: int = 0
    #: CPU threads of torch and OpenCV (0: their defaults). On a shared machine 1 is much faster than
    #: 2: with more threads than free cores, OpenMP's spinning workers wait on descheduled ones.
    #: A property of the machine, not of the method: resuming with another value is allowed.
    threads: int = 0
    #: Where relative paths of the sources are resolved (the YAML's folder; not written in YAML).
    root: str = "."

    def __post_init__(self):
        require(len(self.stages) >= 1, "the training config has no stages", "list at least one under stages:")
        names = [s.name for s in self.stages]
        require(len(set(names)) == len(names), f"stage names {names} repeat", "give each stage its own name")
        for i in range(len(self.stages)):
            self.stage(i)  # every override must be valid before training starts

    @property
    def total_iterations(self) -> int:
        return sum(s.iterations for s in self.stages)

    def stage(self, index: int) -> ResolvedStage:
        s = self.stages[index]
        loss = build_config(LossConfig, deep_merge(_as_dict(self.loss), dict(s.loss)), where=f"stages[{s.name}].loss")
        optim = build_config(OptimConfig, deep_merge(_as_dict(self.optim), dict(s.optim)),
                             where=f"stages[{s.name}].optim")
        return ResolvedStage(index, s.name, s.iterations, loss, optim, s.supervised)

    def model_config(self) -> dict:
        """The model sections for :func:`jointgeo.factory.build_networks` (preset merged with overrides)."""
        from .factory import load_model_config  # lazy: the factory imports the networks

        spec = dict(self.model)
        preset = spec.pop("preset", None)
        base = load_model_config(preset) if preset is not None else {}
        return deep_merge(base, spec)

    def to_dict(self) -> dict:
        """Plain-data form (YAML/JSON-safe), stored in checkpoints; ``from_dict`` inverts it."""
        d = _as_dict(self)
        d["stages"] = [_as_dict(s) for s in self.stages]
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], root: str | Path = ".", file: str | Path | None = None) -> "TrainConfig":
        """The config of a mapping of sections (``file``: the YAML it was read from, named in errors)."""
        data = dict(data)
        data.pop("base", None)
        data.setdefault("root", str(root))
        return build_config(cls, data, file=file)

    @classmethod
    def from_stored(cls, data: Mapping[str, Any], root: str | Path = ".") -> "TrainConfig":
        """A config stored by a run (a checkpoint's, a run folder's ``config.yaml``): a key added
        since takes its default, except where the default changed the method — a run stored before
        ``loss.depth_flow_consistency_form`` existed trained the paper's L_c^df, and resumes so."""
        data = copy.deepcopy(dict(data))
        loss = dict(data.get("loss") or {})
        for key, before in _LEGACY_LOSS.items():
            loss.setdefault(key, before)
        data["loss"] = loss
        return cls.from_dict(data, root)


#: Loss keys whose default changed the method when they were added: their value before.
_LEGACY_LOSS = {"depth_flow_consistency_form": "paper", "depth_flow_consistency_detach": "none"}


def load_train_config(path: str | Path) -> TrainConfig:
    """A training YAML (``base:`` inheritance resolved) → :class:`TrainConfig`.

    A bare name (``smoke``) is looked up in ``configs/train/``.
    """
    path = Path(path)
    if path.suffix not in (".yaml", ".yml") and not path.exists():
        path = TRAIN_CONFIG_DIR / f"{path}.yaml"
    presets = sorted(p.stem for p in TRAIN_CONFIG_DIR.glob("*.yaml"))
    data = read_yaml(path, "training config", missing_fix=f"pass a YAML file or one of {presets}",
                     bases=True, prepare=_absolutise_sources)
    return TrainConfig.from_dict(data, root=str(path.resolve().parent), file=path)


# --- helpers ------------------------------------------------------------------------------------

_PATH_KEYS = ("images", "kitti", "kitti_raw", "video", "euroc", "tum", "calib", "times", "gt",
              "source_config", "kitti_raw_split", "data_root")


def _absolutise_sources(data: dict, folder: Path) -> dict:
    """Relative paths in source specs are relative to the YAML that names them; resolve them now,
    so that inheriting a file from another folder keeps its paths right."""
    def fix(specs):
        out = []
        for spec in specs or ():
            spec = dict(spec) if isinstance(spec, Mapping) else spec
            if isinstance(spec, dict):
                for key in _PATH_KEYS:
                    if isinstance(spec.get(key), str) and not Path(spec[key]).is_absolute():
                        spec[key] = str((folder / spec[key]).resolve())
            out.append(spec)
        return out

    data = copy.deepcopy(data)
    for key in ("sources", "warm_start_sources"):
        if isinstance(data.get("data"), dict) and key in data["data"]:
            data["data"][key] = fix(data["data"][key])
    if isinstance(data.get("validation"), dict) and "sources" in data["validation"]:
        data["validation"]["sources"] = fix(data["validation"]["sources"])
    return data


def _as_dict(obj) -> dict:
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            v = _as_dict(v)
        elif isinstance(v, tuple):
            v = [(_as_dict(x) if dataclasses.is_dataclass(x) else copy.deepcopy(x)) for x in v]
        elif isinstance(v, Mapping):
            v = copy.deepcopy(dict(v))
        out[f.name] = v
    return out
