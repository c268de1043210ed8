"""Differentiable multi-view geometry for the joint depth/flow/pose networks (torch, batched).

One home per function:

* :mod:`.so3` — so(3) exp/log, pose vector ↔ matrix, inversion, composition;
* :mod:`.projection` — pixel grid, back-projection ``P = D K⁻¹ p``, rigid transformation, projection,
  reprojection and rigid flow; states the pose convention (``T_ref_other``, PoseNet's output);
* :mod:`.warping` — inverse warping with ``grid_sample`` (``align_corners=False`` everywhere, why
  there) and flow resizing;
* :mod:`.image_ops` — SSIM dissimilarity, first/second-order image gradients, image resizing;
* :mod:`.rotation_warp` — the exact view of a camera turned about its centre (``K R K⁻¹``), random rotations;
* :mod:`.epipolar` — fundamental from pose, normalised form, 8-point RANSAC from correspondences.

Every function takes batched tensors (``B×…``) and works on their device and dtype.
"""

from .epipolar import (FundamentalEstimate, epipolar_residual, estimate_fundamental,
                       estimate_fundamental_from_flow, fundamental_distance, fundamental_from_pose,
                       normalize_fundamental, sampson_distance, select_fundamental)
from .image_ops import image_gradients, resize_image, second_order_gradients, ssim_dissimilarity
from .projection import (MIN_DEPTH, as_batched_K, back_project, pixel_grid, project, reproject,
                         rigid_flow, scale_intrinsics, transform_points)
from .rotation_warp import centre_crop, random_rotations, rotated_view, valid_centre_crop
from .so3 import (compose_poses, invert_pose, pose_mat_to_vec, pose_vec_to_mat, skew, so3_exp,
                  so3_log)
from .warping import ALIGN_CORNERS, pixels_to_normalized, resize_flow, sample_at, warp_with_flow

__all__ = [
    "centre_crop", "random_rotations", "rotated_view", "valid_centre_crop",
    "FundamentalEstimate", "epipolar_residual", "estimate_fundamental",
    "estimate_fundamental_from_flow", "fundamental_distance", "fundamental_from_pose",
    "normalize_fundamental", "sampson_distance", "select_fundamental",
    "image_gradients", "resize_image", "second_order_gradients", "ssim_dissimilarity",
    "MIN_DEPTH", "as_batched_K", "back_project", "pixel_grid", "project", "reproject", "rigid_flow",
    "scale_intrinsics", "transform_points",
    "compose_poses", "invert_pose", "pose_mat_to_vec", "pose_vec_to_mat", "skew", "so3_exp", "so3_log",
    "ALIGN_CORNERS", "pixels_to_normalized", "resize_flow", "sample_at", "warp_with_flow",
]
