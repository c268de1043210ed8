"""Does PoseNet see the turning? Its per-frame rotation against ground truth on the real clips, per axis,
and whether the photometric loss would have preferred the true rotation.

``python benchmarks/bench_posenet_rotation.py --checkpoint CKPT [CKPT ...] [--clips kitti01 kitti00 kitti03_held]``

Protocol, per clip and checkpoint: PoseNet's triplet output ``T_k_{k+1}`` for every inner frame ``k`` (frames
resized to the checkpoint's input size as ``jointgeo.validation`` does), its rotation vector against the ground
truth's ``T_k_{k+1}`` (camera axes: x right, y down, z forward; yaw is about y).
**yaw slope**: least-squares slope (with an offset) of PoseNet's yaw against the true yaw, 1 when it reads every
curve as it is, 0 when it reads them as straight; **err x/y/z**: mean rotation-vector error per axis (deg).
**photometric**: the mean photometric error (``jointgeo.losses.photometric_error``, valid pixels) of frame k+1
warped into frame k by DepthNet's depth of frame k and four poses: PoseNet's own, PoseNet's with the true
rotation, that with the true translation direction too (PoseNet's length: the depth's scale), and PoseNet's with
no rotation. Lower with the true rotation than with PoseNet's: the loss prefers the truth, PoseNet has not
learned it (every other frame). ``kitti03_held`` is KITTI 03 701-800, never trained on.
Nothing is asserted here.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from bench_real_clips import default_data_dir, open_clip
from jointgeo.checkpoint import load_networks
from jointgeo.geometry.projection import reproject
from jointgeo.geometry.warping import sample_at
from jointgeo.losses import photometric_error
from jointgeo.validation import _net_input, load_kitti03_held_back
from vo_core.pose import so3_log

CLIP_CHOICES = ("kitti01", "kitti00", "kitti03_held")


def clip_frames(name: str, data: Path):
    """``(images, N×4×4 T_world_cam, K 3×3)`` of a clip at full resolution."""
    if name == "kitti03_held":
        return load_kitti03_held_back(data)
    clip = open_clip(name, data, None)
    return [f.image for f in clip.frames], np.asarray(clip.ground_truth()), clip.frames[0].camera.K


@torch.no_grad()
def rotation_report(depth_net, pose_net, size, images, poses, K) -> dict:
    W, H = size
    K_net = torch.tensor(K, dtype=torch.float32).clone()
    K_net[0] *= W / images[0].shape[1]
    K_net[1] *= H / images[0].shape[0]
    pred, true, photo = [], [], {"posenet": [], "true rotation": [], "+ true direction": [], "no rotation": []}
    for k in range(1, len(images) - 1):
        x = [_net_input(images[k + d], size) for d in (-1, 0, 1)]
        _, T = pose_net(*x)
        T = T[0].double()
        T_true = torch.from_numpy(np.linalg.inv(poses[k]) @ poses[k + 1])
        pred.append(np.degrees(so3_log(T[:3, :3].numpy())))
        true.append(np.degrees(so3_log(T_true[:3, :3].numpy())))
        if k % 2 == 0:  # every other frame, the odd ones
            continue
        depth = depth_net(x[1])[0]
        with_rot = T.clone()
        with_rot[:3, :3] = T_true[:3, :3]
        with_dir = with_rot.clone()
        with_dir[:3, 3] = T_true[:3, 3] / T_true[:3, 3].norm() * T[:3, 3].norm()
        no_rot = T.clone()
        no_rot[:3, :3] = torch.eye(3, dtype=T.dtype)
        for label, pose in zip(photo, (T, with_rot, with_dir, no_rot)):
            pixels, z = reproject(depth, K_net[None], pose[None].float())
            warped, valid = sample_at(x[2], pixels)
            mask = valid * (z > 0).float()
            photo[label].append(float((photometric_error(warped, x[1]) * mask).sum() / mask.sum()))
    p, g = np.array(pred), np.array(true)
    return {"yaw_slope": float(np.polyfit(g[:, 1], p[:, 1], 1)[0]), "err_xyz": (p - g).mean(0),
            "true_abs_xyz": np.abs(g).mean(0), "photometric": {k: float(np.mean(v)) for k, v in photo.items()}}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", nargs="+", required=True, type=Path)
    p.add_argument("--clips", nargs="+", default=list(CLIP_CHOICES), choices=CLIP_CHOICES)
    p.add_argument("--data", type=Path, default=default_data_dir())
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    clips = {name: clip_frames(name, args.data) for name in args.clips}
    for ckpt in args.checkpoint:
        depth_net, pose_net, _, meta = load_networks(ckpt, "cpu")  # in eval mode
        size = tuple(meta["architecture"]["input_size"])
        print(f"{ckpt} ({size[0]}x{size[1]})")
        for name, (images, poses, K) in clips.items():
            r = rotation_report(depth_net, pose_net, size, images, poses, K)
            photo = "  ".join(f"{k} {v:.4f}" for k, v in r["photometric"].items())
            print(f"  {name:13s} yaw slope {r['yaw_slope']:6.3f}  err x/y/z {np.array2string(r['err_xyz'], precision=3)}"
                  f" deg (true |x/y/z| {np.array2string(r['true_abs_xyz'], precision=3)})\n"
                  f"  {'':13s} photometric: {photo}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
