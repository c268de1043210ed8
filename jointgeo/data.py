"""Training data: triplets ``(I_{t−1}, I_t, I_{t+1})`` from any frame source of ``vo_app``.

* :func:`open_training_source` turns a source spec of the training config into a
  :class:`~vo_core.sources.base.FrameSource` at the training resolution (K rescaled by the source);
* :class:`FrameStore` gives random access to one source's frames (decoded once and kept, or read
  per sample for data sets too large for memory) with their ground truth where it exists;
* :func:`is_static_triplet` is the static-frame filter (median sparse LK flow below a threshold);
* :func:`augment_triplet` is the augmentation: one colour jitter for the three frames (applied to
  the network inputs only; the losses compare real colours, as monodepth2) and a horizontal flip of
  all three with ``K`` adjusted;
* :class:`TripletDataset` lists the usable triplets of several stores and assembles batches.

Tensors: images ``B×3×3×H×W`` (batch, frame ``t−1, t, t+1``, RGB, rows, columns) float in [0, 1];
``K`` ``B×3×3`` valid for ``H×W``.
"""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Mapping

import cv2
import numpy as np
import torch

from vo_core.errors import InputError
from vo_core.sources.base import FrameSource, SourceOptions

from .config import AugmentConfig, DataConfig

__all__ = ["open_training_source", "open_sources", "FrameStore", "is_static_triplet",
           "augment_triplet", "augment_targets", "flip_intrinsics", "TripletDataset"]


def open_training_source(spec: Mapping[str, Any], size: tuple[int, int], with_gt: bool = False
                         ) -> list[tuple[FrameSource, list[int] | None]]:
    """Sources of one spec at ``size = (W, H)``, each with the centre frames to use (None = all).

    ``{synthetic: {...}}`` gives a :class:`~vo_core.sources.synthetic.SyntheticSource` (rendered at
    ``size``; ``with_gt`` renders its flows and occlusions too); ``{kitti_raw_split: FILE,
    data_root: DIR}`` one KITTI raw drive per (drive, camera) of the split with the listed frames
    as centres; anything else goes to :func:`vo_core.sources.factory.open_source` by keyword.
    """
    spec = dict(spec)
    if "synthetic" in spec:
        from vo_core.sources.synthetic import SyntheticSource
        from vo_core.synthetic import SyntheticConfig

        extra = sorted(set(spec) - {"synthetic", "stride", "max_frames"})
        if extra:
            raise InputError(f"synthetic source spec has unknown key(s) {extra}",
                             "put scene parameters under synthetic: {...}")
        cfg = SyntheticConfig.from_dict(dict(spec["synthetic"] or {}))
        options = SourceOptions(stride=int(spec.get("stride", 1)), max_frames=spec.get("max_frames"),
                                resize=tuple(size))
        return [(SyntheticSource(cfg, options, with_flow=with_gt), None)]
    if "kitti_raw_split" in spec:
        return _split_sources(spec, size)
    from vo_core.sources.factory import open_source

    start, stop = spec.pop("start", None), spec.pop("stop", None)
    try:
        with _readable():
            source = open_source(**spec, resize=tuple(size))
    except TypeError as err:
        raise InputError(f"source spec {spec} has an unknown key ({err})",
                         "use the keywords of vo_core.sources.factory.open_source") from None
    return [(_sliced(source, start, stop), None)]


def _sliced(source: FrameSource, start, stop) -> FrameSource:
    """``start``/``stop`` of a spec: a Python slice of the source's frames (negative: from the end),
    so that a clip's last frames can be held back for validation and trained on nowhere else."""
    if start is None and stop is None:
        return source
    for key, value in (("start", start), ("stop", stop)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            raise InputError(f"source {key} = {value!r} is not an integer", "give a frame position, e.g. -20")
    first, last, _ = slice(start, stop).indices(len(source.indices))
    if last - first < 3:
        raise InputError(f"{source.name}: start {start}, stop {stop} leave {max(last - first, 0)} of "
                         f"{len(source.indices)} frames", "keep at least 3 frames (one triplet)")
    source.options = dataclasses.replace(source.options, start=source.indices[first], max_frames=last - first)
    return source


@contextmanager
def _readable():
    """A file a source cannot read (permission denied) is an InputError naming it, not a traceback."""
    try:
        yield
    except PermissionError as err:
        raise InputError(f"cannot read {err.filename} (permission denied)",
                         "make it readable, or leave it out of the data sources") from None


def _split_sources(spec: dict, size) -> list:
    from vo_core.sources.kitti_raw import KittiRawSource, read_split

    extra = sorted(set(spec) - {"kitti_raw_split", "data_root"})
    if extra or "data_root" not in spec:
        raise InputError("a kitti_raw_split source needs exactly kitti_raw_split: FILE and data_root: DIR",
                         f"remove {extra}" if extra else "add data_root: (the folder holding the <date> folders)")
    groups = defaultdict(list)
    for entry in read_split(spec["kitti_raw_split"]):
        groups[(entry.folder, entry.cam)].append(entry.frame)
    out = []
    for (folder, cam), frames in sorted(groups.items()):
        source = KittiRawSource(Path(spec["data_root"]) / folder, cam=cam, options=SourceOptions(resize=tuple(size)))
        out.append((source, sorted(frames)))
    return out


def open_sources(specs, size: tuple[int, int], with_gt: bool = False) -> list[tuple[FrameSource, list[int] | None]]:
    """All ``(source, centres)`` of a list of specs."""
    out = []
    for spec in specs:
        if not isinstance(spec, Mapping):
            raise InputError(f"source spec {spec!r} is not a mapping", "write e.g. {images: DIR, calib: FILE}")
        out.extend(open_training_source(spec, size, with_gt))
    return out


class FrameStore:
    """Random access to the frames of one source, as RGB float-ready uint8 ``H×W×3``.

    Args:
        source: any :class:`FrameSource`; its ``camera`` must match ``size``.
        cache: decode every frame once and keep it (and its extras); else read per access through
            the source's frame hooks (``_load``/``_undistort`` + the same resize as iteration).
    Attributes:
        indices: full-sequence index of each stored position.
        K: 3×3 float64 intrinsics of the stored images.
        poses: N×4×4 ``T_world_cam`` ground truth of the positions, or None.
    """

    def __init__(self, source: FrameSource, cache: bool = True):
        self.source = source
        self.cache = cache
        cam = source.camera
        self.size = (cam.width, cam.height)
        self.K = np.asarray(cam.K, dtype=np.float64)
        self.indices = list(source.indices)
        self.poses = source.ground_truth()
        self._images: list[np.ndarray] | None = None
        self._extras: list[dict] | None = None
        if cache:
            from tqdm import tqdm

            images, extras = [], []
            with _readable():
                for frame in tqdm(source, total=len(self.indices), desc=f"frames {source.name}",
                                  leave=False, disable=len(self.indices) < 50):
                    images.append(_rgb(frame.image))
                    extras.append(frame.extras)
            self._images, self._extras = images, extras
            self.indices = self.indices[:len(images)]

    def __len__(self) -> int:
        return len(self.indices)

    def image(self, k: int) -> np.ndarray:
        """``H×W×3`` uint8 RGB of position ``k``."""
        if self._images is not None:
            return self._images[k]
        with _readable():
            return _rgb(self.source.image(self.indices[k]))

    def extras(self, k: int) -> dict:
        """Ground-truth maps of position ``k`` (cached stores only; empty otherwise)."""
        return self._extras[k] if self._extras is not None else {}

    def triplet_positions(self, centres: list[int] | None = None) -> list[int]:
        """Positions ``k`` whose neighbours ``k−1``, ``k+1`` are the adjacent yielded frames; restricted
        to the full-sequence indices in ``centres`` when given."""
        wanted = None if centres is None else set(int(c) for c in centres)
        out = []
        for k in range(1, len(self.indices) - 1):
            if wanted is None or self.indices[k] in wanted:
                out.append(k)
        return out

    def describe(self) -> dict:
        return {**self.source.describe(), "frames_used": len(self), "size": list(self.size)}


def _rgb(image: np.ndarray) -> np.ndarray:
    """Gray or BGR uint8 → ``H×W×3`` uint8 RGB (gray replicated: the networks take 3 channels)."""
    if image.ndim == 2:
        return np.repeat(image[..., None], 3, axis=2)
    return np.ascontiguousarray(image[..., ::-1])


def is_static_triplet(prev: np.ndarray, nxt: np.ndarray, threshold_px: float, max_corners: int = 300
                      ) -> tuple[bool, float]:
    """Static-frame filter: ``(static, median displacement px)`` of sparse LK flow from ``t−1`` to ``t+1``.

    SfMLearner/monodepth2 drop frames where the car stands still (their KITTI lists use the GPS
    speed); without GPS the image motion itself is the measure. A triplet without trackable
    corners counts as static (it carries no signal either).
    """
    g0 = cv2.cvtColor(prev, cv2.COLOR_RGB2GRAY)
    g1 = cv2.cvtColor(nxt, cv2.COLOR_RGB2GRAY)
    pts = cv2.goodFeaturesToTrack(g0, max_corners, 0.01, 5)
    if pts is None or len(pts) < 8:
        return True, 0.0
    moved, status, _ = cv2.calcOpticalFlowPyrLK(g0, g1, pts, None, winSize=(15, 15), maxLevel=3)
    ok = status.reshape(-1) == 1
    if ok.sum() < 8:
        return False, math.inf  # nothing could be followed: large motion, not a standing car
    d = np.linalg.norm((moved - pts).reshape(-1, 2)[ok], axis=1)
    median = float(np.median(d))
    return median < threshold_px, median


def flip_intrinsics(K: torch.Tensor, width: int) -> torch.Tensor:
    """``K`` of the horizontally mirrored image: ``cx → W − 1 − cx`` and the skew negated.

    (Pixel-centre convention: column ``u`` goes to ``W − 1 − u``; the mirrored camera is the
    original one looking at the mirrored world, so ``fx`` stays positive.)
    """
    K = K.clone()
    K[..., 0, 2] = (width - 1) - K[..., 0, 2]
    K[..., 0, 1] = -K[..., 0, 1]
    return K


# YIQ (NTSC) transform: hue is a rotation of the (I, Q) chroma plane.
_RGB2YIQ = torch.tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]])
_YIQ2RGB = torch.linalg.inv(_RGB2YIQ)


def _jitter(images: torch.Tensor, b: float, c: float, s: float, h: float) -> torch.Tensor:
    """Brightness ×b, contrast ×c (around the mean gray), saturation ×s, hue + h turns, for ``N×3×H×W``."""
    gray_w = torch.tensor([0.299, 0.587, 0.114], dtype=images.dtype).view(1, 3, 1, 1)
    x = images * b
    mean = (x * gray_w).sum(1, keepdim=True).mean((2, 3), keepdim=True)
    x = (x - mean) * c + mean
    gray = (x * gray_w).sum(1, keepdim=True)
    x = (x - gray) * s + gray
    if h != 0.0:
        a = 2.0 * math.pi * h
        rot = torch.tensor([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])
        M = (_YIQ2RGB @ rot @ _RGB2YIQ).to(images.dtype)
        x = torch.einsum("ij,njhw->nihw", M, x)
    return x.clamp(0.0, 1.0)


def augment_triplet(images: torch.Tensor, K: torch.Tensor, config: AugmentConfig,
                    generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Augment one triplet ``3×3×H×W`` (frames, RGB) with ``K`` ``3×3``.

    Returns ``(images, images_for_networks, K)``: the time reversal (probability ``reverse_prob``:
    the frames in the order ``t+1, t, t−1``) and the flip (probability ``flip_prob``) apply to
    both image sets, the flip also to ``K``; the colour jitter (probability ``jitter_prob``, one draw shared by
    the three frames, so photometric consistency between them is kept) only to the network inputs.
    """
    images, net_images, K, _, _ = _augment(images, K, config, generator)
    return images, net_images, K


def _augment(images, K, config: AugmentConfig, generator: torch.Generator):
    """:func:`augment_triplet` plus what it drew: ``(images, net_images, K, reversed, flipped)``
    (the same 7 random numbers, so a run's batches do not depend on whether it is supervised)."""
    W = images.shape[-1]
    u = torch.rand(7, generator=generator).tolist()
    reversed_, flipped = u[6] < config.reverse_prob, u[0] < config.flip_prob
    if reversed_:
        images = images.flip(0)
    if flipped:
        images = images.flip(-1)
        K = flip_intrinsics(K, W)
    net_images = images
    if u[1] < config.jitter_prob:
        def factor(r, x):
            return 1.0 + x * (2.0 * r - 1.0)

        net_images = _jitter(images, factor(u[2], config.brightness), factor(u[3], config.contrast),
                             factor(u[4], config.saturation), config.hue * (2.0 * u[5] - 1.0))
    return images, net_images, K, reversed_, flipped


#: Mirror of the x axis: a pose of the flipped images is ``S T S`` (``S = diag(−1, 1, 1, 1)``).
_MIRROR = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0]))


def augment_targets(targets: dict[str, torch.Tensor], reversed_: bool, flipped: bool) -> dict[str, torch.Tensor]:
    """The ground truth of a triplet under the same time reversal / flip as its images.

    ``targets``: ``depth`` 1×H×W, ``flow_{bwd,fwd}`` 2×H×W (px, from frame ``t``), ``noc_{bwd,fwd}``
    1×H×W (1 = visible in the other frame), ``pose_{bwd,fwd}`` 4×4 ``T_t_{t∓1}``. Reversal swaps the
    two directions; the flip mirrors the maps, negates u and conjugates the poses by the mirror.
    """
    t = dict(targets)
    if reversed_:
        for a, b in (("flow_bwd", "flow_fwd"), ("noc_bwd", "noc_fwd"), ("pose_bwd", "pose_fwd")):
            t[a], t[b] = t[b], t[a]
    if flipped:
        for key in ("depth", "noc_bwd", "noc_fwd"):
            t[key] = t[key].flip(-1)
        for key in ("flow_bwd", "flow_fwd"):
            f = t[key].flip(-1).clone()
            f[0] = -f[0]
            t[key] = f
        for key in ("pose_bwd", "pose_fwd"):
            t[key] = _MIRROR @ t[key] @ _MIRROR
    return t


class TripletDataset:
    """Usable triplets of several frame stores, and batch assembly.

    Args:
        stores: the frame stores with the centre frames to use (None = all).
        static_flow_px: static-frame filter threshold (0 disables).
    Attributes:
        items: ``(store number, position)`` of every kept triplet.
        num_static: triplets dropped as static.
    """

    def __init__(self, stores: list[tuple[FrameStore, list[int] | None]], static_flow_px: float = 0.0):
        self.stores = [s for s, _ in stores]
        self.items: list[tuple[int, int]] = []
        self.num_static = 0
        sizes = {s.size for s in self.stores}
        if len(sizes) > 1:
            raise InputError(f"training sources have different sizes {sorted(sizes)}",
                             "give every source the training resolution (data.width/height)")
        for n, (store, centres) in enumerate(stores):
            for k in store.triplet_positions(centres):
                if static_flow_px > 0 and is_static_triplet(store.image(k - 1), store.image(k + 1),
                                                            static_flow_px)[0]:
                    self.num_static += 1
                    continue
                self.items.append((n, k))
        if not self.items:
            raise InputError("the training sources give no usable triplet (t−1, t, t+1)",
                             "use sequences of at least 3 moving frames, or lower data.static_flow_px")

    @classmethod
    def from_config(cls, config: DataConfig, supervised: bool = False) -> "TripletDataset":
        """The data of a config section (its relative paths were resolved when the YAML was read);
        ``supervised``: ``data.warm_start_sources`` with their ground truth (cached), for the
        supervised warm-start stage."""
        size = (config.width, config.height)
        if supervised:
            stores = [(FrameStore(src, cache=True), centres)
                      for src, centres in open_sources(config.warm_start_sources, size, with_gt=True)]
        else:
            stores = [(FrameStore(src, cache=config.cache_frames), centres)
                      for src, centres in open_sources(config.sources, size)]
        return cls(stores, config.static_flow_px)

    def __len__(self) -> int:
        return len(self.items)

    @property
    def size(self) -> tuple[int, int]:
        return self.stores[0].size

    def triplet(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Item ``i`` as ``(images 3×3×H×W float [0, 1], K 3×3 float32)``."""
        n, k = self.items[i]
        store = self.stores[n]
        frames = np.stack([store.image(k - 1), store.image(k), store.image(k + 1)])
        images = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255.0
        return images, torch.from_numpy(store.K).float()

    def batch(self, indices, augment: AugmentConfig | None = None,
              generator: torch.Generator | None = None, targets: bool = False) -> dict[str, torch.Tensor]:
        """A batch ``{"images": B×3×3×H×W, "net_images": B×3×3×H×W, "K": B×3×3}`` of the items;
        with ``targets`` also the ground truth of :meth:`targets` stacked (``gt_depth`` B×1×H×W,
        ``gt_flow_{bwd,fwd}`` B×2×H×W, ``gt_noc_{bwd,fwd}`` B×1×H×W, ``gt_pose_{bwd,fwd}`` B×4×4),
        augmented as the images."""
        imgs, nets, Ks, gts = [], [], [], []
        for i in indices:
            images, K = self.triplet(int(i))
            net_images, reversed_, flipped = images, False, False
            if augment is not None:
                images, net_images, K, reversed_, flipped = _augment(images, K, augment, generator)
            imgs.append(images)
            nets.append(net_images)
            Ks.append(K)
            if targets:
                gts.append(augment_targets(self.targets(int(i)), reversed_, flipped))
        out = {"images": torch.stack(imgs), "net_images": torch.stack(nets), "K": torch.stack(Ks)}
        for key in (gts[0] if gts else {}):
            out[f"gt_{key}"] = torch.stack([g[key] for g in gts])
        return out

    def targets(self, i: int) -> dict[str, torch.Tensor]:
        """Ground truth of item ``i`` (a source with depth, flows, occlusions and poses: the synthetic
        world): ``depth`` 1×H×W (m; 0 on sky, which has none), ``flow_{bwd,fwd}`` 2×H×W px,
        ``noc_{bwd,fwd}`` 1×H×W, ``pose_{bwd,fwd}`` 4×4 ``T_t_{t∓1}``."""
        n, k = self.items[i]
        store = self.stores[n]
        ex = store.extras(k)
        missing = [key for key in ("depth", "flow_bwd", "flow_fwd", "occlusion_bwd", "occlusion_fwd")
                   if ex.get(key) is None]
        if missing or store.poses is None or store.indices[k + 1] - store.indices[k - 1] != 2:
            raise InputError(f"{store.source.name} has no ground truth {missing or ['poses']} for a supervised stage",
                             "give data.warm_start_sources the synthetic world (stride 1)")
        depth = np.asarray(ex["depth"], dtype=np.float32)
        if ex.get("sky") is not None:
            depth = np.where(ex["sky"], 0.0, depth).astype(np.float32)
        inv = np.linalg.inv(store.poses[k])
        out = {"depth": torch.from_numpy(depth)[None]}
        for d, other in (("bwd", k - 1), ("fwd", k + 1)):
            out[f"flow_{d}"] = torch.from_numpy(np.asarray(ex[f"flow_{d}"], dtype=np.float32)).permute(2, 0, 1)
            out[f"noc_{d}"] = torch.from_numpy(~np.asarray(ex[f"occlusion_{d}"], dtype=bool)).float()[None]
            out[f"pose_{d}"] = torch.from_numpy((inv @ store.poses[other]).astype(np.float32))
        return out

    def describe(self) -> dict:
        return {"sources": [s.describe() for s in self.stores], "triplets": len(self.items),
                "static_dropped": self.num_static, "size": list(self.size)}
