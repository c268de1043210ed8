"""Vectorised ray casting against the ground plane and yaw-rotated boxes.

A view is a pinhole camera (K, ``R_scene_cam``, centre C). Its ray through pixel (u, v) is
``d = R_scene_cam · K⁻¹ [u, v, 1]ᵀ``; the camera-z component of d is 1, so the ray parameter of a
hit *is* its depth along the camera z axis. Boxes are culled by their projected bounding rectangle
(clipped at the near plane) and tested only on the pixels inside it, nearest first, skipping boxes
that the surfaces already found hide completely. Boxes covering only a few pixels (far poles and
cars) are tested together in one vectorised batch over their (pixel, box) pairs, since per box the
loop's overhead would dominate; for large boxes the gathers of a batch cost more than the loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["View", "Geometry", "cast", "SKY", "GROUND"]

#: Values of :attr:`Geometry.box` for pixels that hit no box.
SKY, GROUND = -2, -1

NEAR = 0.05  # m; nothing is rendered closer than this to the camera
_SMALL_RECT = 512  # px; boxes whose screen rectangle is at most this big go to the batch (measured best)

# Corner k of a box has the signs of bits (4, 2, 1) of k on local (x, y, z); edges join corners
# that differ in one bit.
_CORNER_SIGNS = np.array([[(k >> 2 & 1) * 2 - 1, (k >> 1 & 1) * 2 - 1, (k & 1) * 2 - 1] for k in range(8)],
                         float)
_EDGES = np.array([(a, a | bit) for a in range(8) for bit in (1, 2, 4) if not a & bit])


@dataclass(frozen=True)
class View:
    """A pinhole view of the scene: ``K`` 3×3, ``R`` = R_scene_cam 3×3, ``C`` camera centre (3,)."""

    K: np.ndarray
    R: np.ndarray
    C: np.ndarray
    width: int
    height: int

    def rays_cam(self) -> np.ndarray:
        """3×H×W directions ``K⁻¹ [u, v, 1]`` (camera frame, z = 1) through the pixel centres."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        pix = np.stack([u, v, np.ones_like(u)])
        return np.tensordot(np.linalg.inv(self.K), pix, axes=1)

    def rays_scene(self, rays_cam: np.ndarray | None = None) -> np.ndarray:
        return np.tensordot(self.R, self.rays_cam() if rays_cam is None else rays_cam, axes=1)


@dataclass
class Geometry:
    """Per-pixel result of casting a view: ``depth`` H×W float64 (m along camera z; ``far`` for
    sky), ``box`` H×W int32 (box id, or :data:`GROUND` / :data:`SKY`), ``face`` H×W int8
    (``2·axis + (0 if the +half face else 1)`` in the box's frame; -1 off boxes)."""

    depth: np.ndarray
    box: np.ndarray
    face: np.ndarray


def cast(view: View, rays: np.ndarray, centre: np.ndarray, yaw: np.ndarray, half: np.ndarray,
         far: float) -> Geometry:
    """Nearest hit of every pixel ray (``rays`` 3×H×W scene frame) with the ground and the boxes
    (``centre`` N×3, ``yaw`` (N,), ``half`` N×3)."""
    H, W = view.height, view.width
    dy = rays[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = -view.C[1] / dy
    on_ground = (dy > 0) & (t_ground < far)
    depth = np.where(on_ground, t_ground, far).ravel()
    box = np.where(on_ground, GROUND, SKY).astype(np.int32).ravel()
    face = np.full(H * W, -1, dtype=np.int8)

    boxes, rects, zmin = _visible_boxes(view, centre, yaw, half, far)
    depth, box, face = depth.reshape(H, W), box.reshape(H, W), face.reshape(H, W)
    C = view.C
    areas = (rects[:, 1] - rects[:, 0]) * (rects[:, 3] - rects[:, 2])
    small = areas <= _SMALL_RECT
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv_dy = 1.0 / dy  # the vertical slab does not depend on a box's yaw
        large = np.flatnonzero(~small)
        for n in large[np.argsort(zmin[large], kind="stable")]:  # nearest first: hidden boxes are skipped
            k, (u0, u1, v0, v1) = boxes[n], rects[n]
            current = depth[v0:v1, u0:u1]  # a view: writing it writes depth
            if current.max() < zmin[n]:
                continue
            c, s = np.cos(yaw[k]), np.sin(yaw[k])
            d0, d2 = rays[0, v0:v1, u0:u1], rays[2, v0:v1, u0:u1]
            o = C - centre[k]
            hx, hy, hz = half[k]
            # Slab test in the box frame (R_yawᵀ applied to the ray's direction and origin).
            inv = (1.0 / (c * d0 - s * d2), inv_dy[v0:v1, u0:u1], 1.0 / (s * d0 + c * d2))
            o_local = (c * o[0] - s * o[2], o[1], s * o[0] + c * o[2])
            lo, hi = [], []
            for a, h in enumerate((hx, hy, hz)):
                t1, t2 = (-h - o_local[a]) * inv[a], (h - o_local[a]) * inv[a]
                lo.append(np.minimum(t1, t2))
                hi.append(np.maximum(t1, t2))
            t_in = np.maximum(np.maximum(lo[0], lo[1]), lo[2])
            hit = (t_in > NEAR) & (t_in <= np.minimum(np.minimum(hi[0], hi[1]), hi[2])) & (t_in < current)
            if not hit.any():
                continue
            current[hit] = t_in[hit]
            box[v0:v1, u0:u1][hit] = k
            # Entry face: the slab entered last; the ray enters the +half face when it travels
            # towards -axis (inv < 0).
            lo_hit = np.stack([lo[0][hit], lo[1][hit], lo[2][hit]])
            inv_hit = np.stack([inv[0][hit], inv[1][hit], inv[2][hit]])
            axis = lo_hit.argmax(0)
            minus = np.take_along_axis(inv_hit, axis[None], 0)[0] > 0
            face[v0:v1, u0:u1][hit] = 2 * axis + minus
        if small.any():
            _cast_small(view, rays, centre, yaw, half, boxes[small], rects[small], zmin[small], depth, box, face)
    return Geometry(depth=depth, box=box, face=face)


def _cast_small(view, rays, centre, yaw, half, boxes, rects, zmin, depth, box, face) -> None:
    """Add the hits of boxes with small screen rectangles to the H×W buffers, all in one batch."""
    W = view.width
    u0, u1, v0, v1 = rects.T
    widths, areas = u1 - u0, (u1 - u0) * (v1 - v0)
    pair = np.repeat(np.arange(len(boxes)), areas)  # (pixel, box) pair -> position in the batch
    r = np.arange(areas.sum()) - np.repeat(np.cumsum(areas) - areas, areas)
    pix = (v0[pair] + r // widths[pair]) * W + u0[pair] + r % widths[pair]
    depth_flat, box_flat, face_flat = depth.reshape(-1), box.reshape(-1), face.reshape(-1)
    keep = np.flatnonzero(depth_flat[pix] > zmin[pair])  # pairs not already hidden
    pix, k = pix[keep], boxes[pair[keep]]
    c, s = np.cos(yaw[k]), np.sin(yaw[k])
    d = rays.reshape(3, -1)[:, pix]
    o = view.C[None, :] - centre[k]
    inv = (1.0 / (c * d[0] - s * d[2]), 1.0 / d[1], 1.0 / (s * d[0] + c * d[2]))
    o_local = (c * o[:, 0] - s * o[:, 2], o[:, 1], s * o[:, 0] + c * o[:, 2])
    lo, hi = [], []
    for a in range(3):
        t1, t2 = (-half[k, a] - o_local[a]) * inv[a], (half[k, a] - o_local[a]) * inv[a]
        lo.append(np.minimum(t1, t2))
        hi.append(np.maximum(t1, t2))
    t_in = np.maximum(np.maximum(lo[0], lo[1]), lo[2])
    hit = np.flatnonzero((t_in > NEAR) & (t_in <= np.minimum(np.minimum(hi[0], hi[1]), hi[2]))
                         & (t_in < depth_flat[pix]))
    if not hit.size:
        return
    # Several small boxes may cover one pixel: the nearest hit wins.
    np.minimum.at(depth_flat, pix[hit], t_in[hit])
    win = hit[t_in[hit] == depth_flat[pix[hit]]]
    lo_win = np.stack([lo[0][win], lo[1][win], lo[2][win]])
    inv_win = np.stack([inv[0][win], inv[1][win], inv[2][win]])
    axis = lo_win.argmax(0)
    minus = np.take_along_axis(inv_win, axis[None], 0)[0] > 0
    box_flat[pix[win]] = k[win]
    face_flat[pix[win]] = 2 * axis + minus


def box_corners(centre: np.ndarray, yaw: np.ndarray, half: np.ndarray) -> np.ndarray:
    """N×8×3 scene-frame corners of yaw-rotated boxes."""
    local = half[:, None, :] * _CORNER_SIGNS[None]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = c * local[..., 0] + s * local[..., 2]
    z = -s * local[..., 0] + c * local[..., 2]
    return np.stack([x, local[..., 1], z], -1) + centre[:, None, :]


def _visible_boxes(view: View, centre, yaw, half, far) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ids (M,) of the boxes whose projection (clipped at the near plane) meets the image, their
    pixel rectangles M×4 ``(u0, u1, v0, v1)``, covering ``[u0, u1) × [v0, v1)``, and their
    nearest depths (M,)."""
    if len(centre) == 0:
        return np.zeros(0, np.int64), np.zeros((0, 4), np.int64), np.zeros(0)
    cam = (box_corners(centre, yaw, half) - view.C) @ view.R  # N×8×3 camera frame
    z = cam[..., 2]
    ids = np.flatnonzero((z.max(1) > NEAR) & (z.min(1) < far))
    lo, hi = np.empty((len(ids), 2)), np.empty((len(ids), 2))
    front = z[ids].min(1) > NEAR
    proj = cam[ids[front]] @ view.K.T
    uv = proj[..., :2] / proj[..., 2:3]
    lo[front], hi[front] = uv.min(1), uv.max(1)
    for n in np.flatnonzero(~front):  # straddles the near plane: keep the part in front
        pts = cam[ids[n]]
        a, b = pts[_EDGES[:, 0]], pts[_EDGES[:, 1]]
        za, zb = a[:, 2] - NEAR, b[:, 2] - NEAR
        cross = (za * zb) < 0
        w = za[cross] / (za[cross] - zb[cross])
        pts = np.concatenate([pts[pts[:, 2] > NEAR], a[cross] + w[:, None] * (b[cross] - a[cross])])
        p = pts @ view.K.T
        p = p[:, :2] / p[:, 2:3]
        lo[n], hi[n] = p.min(0), p.max(0)
    # Pixel centres are integers: a centre lies in [lo, hi] iff floor(lo) < u <= ceil(hi).
    lo = np.clip(np.floor(lo), -1, [view.width, view.height])
    hi = np.clip(np.ceil(hi), -1, [view.width - 1, view.height - 1])
    rects = np.stack([lo[:, 0] + 1, hi[:, 0] + 1, lo[:, 1] + 1, hi[:, 1] + 1], 1)
    rects = np.maximum(rects, 0).astype(np.int64)
    keep = (rects[:, 1] > rects[:, 0]) & (rects[:, 3] > rects[:, 2])
    return ids[keep], rects[keep], np.maximum(z[ids].min(1), NEAR)[keep]
