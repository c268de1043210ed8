"""Local bundle adjustment of a window of keyframes and the points they see (ORB-SLAM's local BA).

Levenberg-Marquardt on the pixel reprojection error with a Huber kernel, the points eliminated by
the Schur complement (each point's 3×3 block is inverted independently, so everything is
vectorised numpy; the reduced camera system is 6W×6W for W free keyframes). Keyframes in
``fixed`` keep their pose: fixing two of them fixes the monocular gauge, scale included, so the
window cannot rescale itself and the scale stays the map's.

Optionally the focal length is a variable too (``focal_sigma`` > 0): one multiplier ``m`` of fx and fy
about the principal point, shared by every camera, with a prior ``m ~ N(1, focal_sigma²)`` around the
K it is given (COLMAP refines the focal length in its bundle adjustment the same way; a caller that
feeds each solve's result into the next gets a random-walk estimate). It joins the reduced camera
system as one more row (6W + 1).

Conventions: keyframe poses are ``T_world_cam`` (:mod:`vo_core.pose`); internally the world → camera
``T_cam_world`` is perturbed on the left in the camera frame, ``X_c ← exp(δθ)·X_c + δt``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vo_core.pose import invert, make_pose, so3_exp

__all__ = ["BAResult", "local_bundle_adjustment", "project_with_jacobian", "reprojection_residuals", "scale_focal"]


@dataclass
class BAResult:
    """Refined poses (``T_world_cam`` per keyframe key), points (P×3 world) and the per-observation
    pixel error after the last accepted step (M,)."""

    poses: dict
    X: np.ndarray
    error_px: np.ndarray
    cost_before: float
    cost_after: float
    iterations: int
    #: the refined focal multiplier relative to the K given (1 when the focal length is held)
    focal_scale: float = 1.0


def _huber_weights(err: np.ndarray, delta: float) -> np.ndarray:
    return np.where(err <= delta, 1.0, delta / np.maximum(err, 1e-12))


def _huber_cost(err: np.ndarray, delta: float) -> float:
    return float(np.sum(np.where(err <= delta, 0.5 * err ** 2, delta * (err - 0.5 * delta))))


def reprojection_residuals(R: np.ndarray, t: np.ndarray, X: np.ndarray, uv: np.ndarray, K: np.ndarray):
    """Residuals (M×2 px), camera points (M×3) and projection Jacobians (M×2×3) of M observations.

    ``R`` M×3×3 and ``t`` M×3 are each observation's ``T_cam_world``; ``X`` M×3 world points; ``uv``
    M×2 observed pixels.
    """
    Xc = np.einsum("mij,mj->mi", R, X) + t
    proj, J = project_with_jacobian(Xc, K)
    return proj - uv, Xc, J


def scale_focal(K: np.ndarray, m: float) -> np.ndarray:
    """K with fx and fy multiplied by ``m`` (the principal point kept)."""
    out = np.array(K, np.float64)
    out[0, 0] *= m
    out[1, 1] *= m
    return out


def project_with_jacobian(Xc: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (M×2) of camera points M×3 and their Jacobians d uv / d Xc (M×2×3)."""
    z = Xc[:, 2]
    zs = np.where(np.abs(z) < 1e-9, 1e-9, z)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    proj = np.c_[fx * Xc[:, 0] / zs + cx, fy * Xc[:, 1] / zs + cy]
    J = np.zeros((len(Xc), 2, 3))
    J[:, 0, 0] = fx / zs
    J[:, 0, 2] = -fx * Xc[:, 0] / zs ** 2
    J[:, 1, 1] = fy / zs
    J[:, 1, 2] = -fy * Xc[:, 1] / zs ** 2
    return proj, J


def local_bundle_adjustment(poses: dict, fixed: set, X: np.ndarray, obs_point: np.ndarray, obs_cam: np.ndarray,
                            obs_uv: np.ndarray, K: np.ndarray, *, iterations: int = 5, huber_px: float = 2.45,
                            rel_tol: float = 0.0, obs_weight: np.ndarray | None = None,
                            focal_sigma: float = 0.0, range_prior: tuple | None = None) -> BAResult:
    """Refine the poses of ``poses`` not in ``fixed`` and every point of ``X``.

    Args:
        poses: key → 4×4 ``T_world_cam`` of every keyframe the observations refer to.
        fixed: keys whose pose is held (at least one; two fix the monocular scale).
        X: P×3 world points; obs_point (M,) row of X of each observation, obs_cam (M,) its key in
            ``poses``, obs_uv M×2 its pixel. Points should have two or more observations.
        huber_px: the kernel's threshold (ORB-SLAM: √5.991 px at the finest level).
        rel_tol: stop early once an accepted step lowers the cost by less than this fraction (0: run
            all ``iterations``).
        obs_weight: (M,) information weight of each observation (None: 1), e.g. ORB-SLAM's
            ``scale_factor^(-2 octave)`` of the keypoint it is; the kernel acts on the whitened error
            ``sqrt(weight) × error`` (so ``huber_px`` is in sigmas of a level-0 keypoint).
        focal_sigma: > 0: the focal multiplier is refined too, with this prior sigma around 1
            (``BAResult.focal_scale``); 0: K is held.
        range_prior: ``(fixed key, free key, length, sigma)``: the distance between the two cameras'
            centres held at ``length`` (sigma in its units): with one fixed keyframe, the gauge's
            scale, as the first baseline fixes it, while every other pose and K stay free.
    """
    # Observations sorted by point: per-point sums become one np.add.reduceat (every point 0..P-1 has
    # observations); the caller's order is restored for error_px.
    perm = np.argsort(obs_point, kind="stable")
    obs_point, obs_cam, obs_uv = np.asarray(obs_point)[perm], np.asarray(obs_cam)[perm], np.asarray(obs_uv)[perm]
    ow = 1.0 if obs_weight is None else np.asarray(obs_weight, np.float64)[perm]
    starts = np.flatnonzero(np.r_[True, np.diff(obs_point) != 0])
    keys = list(poses)
    free_keys = [k for k in keys if k not in fixed]
    cam_index = {k: i for i, k in enumerate(keys)}
    free_index = {k: i for i, k in enumerate(free_keys)}
    T_cw = np.stack([invert(poses[k]) for k in keys])
    X = np.asarray(X, np.float64).copy()
    P, M, W = len(X), len(obs_point), len(free_keys)
    # Key → camera row without a Python loop over the observations (keys need only be sortable).
    key_arr = np.array(keys)
    order = np.argsort(key_arr, kind="stable")
    ci = order[np.searchsorted(key_arr[order], np.asarray(obs_cam))].astype(np.int64)
    free_of_cam = np.array([free_index.get(k, -1) for k in keys], np.int64)
    fi = free_of_cam[ci]
    free_obs = fi >= 0

    # Observations grouped by camera: the transforms and the per-camera sums become one matrix product
    # per keyframe instead of M batched 3×3 products (those dominated the BA's time).
    groups = [(c, np.flatnonzero(ci == c)) for c in range(len(keys))]
    free_groups = [(int(fi[idx[0]]), idx) for c, idx in groups if len(idx) and fi[idx[0]] >= 0]

    def camera_points(T_cw_, X_):
        Xc = np.empty((M, 3))
        for c, idx in groups:
            Xc[idx] = X_[obs_point[idx]] @ T_cw_[c, :3, :3].T + T_cw_[c, :3, 3]
        return Xc

    def errors(T_cw_, X_, m_):
        return project_with_jacobian(camera_points(T_cw_, X_), scale_focal(K, m_))[0] - obs_uv

    refine_focal = focal_sigma > 0
    focal_info = 1.0 / focal_sigma ** 2 if refine_focal else 0.0
    nf = 1 if refine_focal else 0  # the focal row of the reduced system, after the 6W camera rows

    if range_prior is not None:
        key_a, key_b, length, sigma_len = range_prior
        if key_a not in fixed or key_b in fixed:
            raise ValueError("range_prior holds a free keyframe's distance to a fixed one")
        ra, rb = cam_index[key_a], cam_index[key_b]

    def range_residual(T_cw_):
        """(residual, unit direction of centre b from centre a) of the range prior; (0, None) without it."""
        if range_prior is None:
            return 0.0, None
        ca = -T_cw_[ra, :3, :3].T @ T_cw_[ra, :3, 3]
        cb = -T_cw_[rb, :3, :3].T @ T_cw_[rb, :3, 3]
        d = cb - ca
        n = float(np.linalg.norm(d))
        return (n - length) / sigma_len, d / max(n, 1e-12)

    def total_cost(err_, m_, T_cw_):
        return (_huber_cost(err_ * whiten, huber_px) + 0.5 * focal_info * (m_ - 1.0) ** 2
                + 0.5 * range_residual(T_cw_)[0] ** 2)

    m = 1.0
    whiten = np.sqrt(ow)  # the kernel acts on the whitened error (g2o's robust kernel on the chi-square)
    r = errors(T_cw, X, m)
    err = np.linalg.norm(r, axis=1)
    cost0 = cost = total_cost(err, m, T_cw)
    centre = np.asarray(K, np.float64)[:2, 2]
    lam = 1e-3
    done = 0
    fp, ff = obs_point[free_obs], fi[free_obs]  # point and free camera of each free observation
    for it in range(iterations):
        converged = False
        Xc = camera_points(T_cw, X)
        proj, Jproj = project_with_jacobian(Xc, scale_focal(K, m))
        r = proj - obs_uv
        w = _huber_weights(np.linalg.norm(r, axis=1) * whiten, huber_px) * ow
        Jp = np.empty((M, 2, 3))  # d r / d X = Jproj R
        for c, idx in groups:
            Jp[idx] = (Jproj[idx].reshape(-1, 3) @ T_cw[c, :3, :3]).reshape(-1, 2, 3)
        # d Xc / d(δt, δθ) = [I, −[Xc]×]; a row a of Jproj times −[Xc]× is Xc × a.
        Jc = np.concatenate([Jproj, np.cross(Xc[:, None, :], Jproj)], axis=2)  # M×2×6
        wJp = Jp * w[:, None, None]
        wJpT = wJp.transpose(0, 2, 1)
        # Per-point sums by reduceat (observations sorted by point), per-camera sums as one product each.
        Hpp = np.add.reduceat(wJpT @ Jp, starts, axis=0)
        bp = np.add.reduceat((wJpT @ r[:, :, None])[:, :, 0], starts, axis=0)
        Hcc = np.zeros((max(W, 1), 6, 6))
        bc = np.zeros((max(W, 1), 6))
        sw = np.sqrt(w)
        for a, idx in free_groups:
            A = (Jc[idx] * sw[idx, None, None]).reshape(-1, 6)
            Hcc[a] = A.T @ A
            bc[a] = A.T @ (r[idx] * sw[idx, None]).reshape(-1)
        if range_prior is not None:
            # The centre c = −Rᵀt moves by −Rᵀ δt under the left perturbation (not with δθ, to first order).
            res_len, u = range_residual(T_cw)
            J = np.zeros(6)
            J[:3] = -(T_cw[rb, :3, :3] @ u) / sigma_len
            b_free = free_index[key_b]
            Hcc[b_free] += np.outer(J, J)
            bc[b_free] += J * res_len
        if W:
            Hcp = (Jc[free_obs] * w[free_obs, None, None]).transpose(0, 2, 1) @ Jp[free_obs]  # F×6×3
            Hd = np.zeros((P, W, 6, 3))  # dense (point, free camera) blocks for the Schur product
            Hd[fp, ff] = Hcp
            H2 = Hd.reshape(P, 6 * W, 3).transpose(1, 0, 2).reshape(6 * W, 3 * P)
        if refine_focal:
            # d uv / d m = (uv − c) / m: the focal multiplier stretches every projection about c.
            Jm = (proj - centre) / m  # M×2
            Hmm = float(np.sum(w * np.sum(Jm * Jm, axis=1))) + focal_info
            bm = float(np.sum(w * np.sum(Jm * r, axis=1))) + focal_info * (m - 1.0)
            Hpm = np.add.reduceat(np.einsum("mki,mk->mi", wJp, Jm), starts, axis=0)  # P×3
            Hcm = np.zeros((max(W, 1), 6))
            for a, idx in free_groups:
                Hcm[a] = np.einsum("oki,ok->i", Jc[idx] * w[idx, None, None], Jm[idx])
        while True:
            Hpp_d = Hpp + lam * (np.eye(3) * np.maximum(np.einsum("pii->pi", Hpp), 1e-9)[:, :, None]) + 1e-12 * np.eye(3)
            Vinv = np.linalg.inv(Hpp_d)
            n = 6 * W + nf
            dm = 0.0
            if n:
                S = np.zeros((n, n))
                rhs = np.zeros(n)
                if W:
                    Hcc_d = Hcc + lam * (np.eye(6) * np.maximum(np.einsum("wii->wi", Hcc), 1e-9)[:, :, None])
                    Yd = np.zeros((P, W, 6, 3))  # only the observed blocks are multiplied
                    Yd[fp, ff] = Hcp @ Vinv[fp]
                    Y2 = Yd.reshape(P, 6 * W, 3).transpose(1, 0, 2).reshape(6 * W, 3 * P)
                    S[:6 * W, :6 * W] = -(Y2 @ H2.T)
                    for a in range(W):
                        S[6 * a:6 * a + 6, 6 * a:6 * a + 6] += Hcc_d[a]
                    rhs[:6 * W] = bc.reshape(-1) - Y2 @ bp.reshape(-1)
                if refine_focal:
                    VHpm = np.einsum("pij,pj->pi", Vinv, Hpm)  # P×3
                    S[-1, -1] = Hmm * (1.0 + lam) - float(np.sum(Hpm * VHpm))
                    rhs[-1] = bm - float(np.sum(VHpm * bp))
                    if W:
                        S[:6 * W, -1] = S[-1, :6 * W] = Hcm[:W].reshape(-1) - Y2 @ Hpm.reshape(-1)
                try:
                    d = np.linalg.solve(S, -rhs)
                except np.linalg.LinAlgError:
                    lam *= 10
                    continue
                dc = d[:6 * W].reshape(W, 6)
                dm = float(d[-1]) if refine_focal else 0.0
            else:
                dc = np.zeros((0, 6))
            back = np.zeros((P, 3))
            if W:
                v = np.einsum("fik,fi->fk", Hcp, dc[ff])  # each free observation's H_cp^T dc
                back = np.stack([np.bincount(fp, weights=v[:, k], minlength=P) for k in range(3)], axis=1)
            if refine_focal:
                back = back + Hpm * dm
            dp = -np.einsum("pij,pj->pi", Vinv, bp + back)
            T_new = T_cw.copy()
            for k, i in free_index.items():
                dT = np.eye(4)
                dT[:3, :3] = so3_exp(dc[i, 3:])
                dT[:3, 3] = dc[i, :3]
                T_new[cam_index[k]] = dT @ T_cw[cam_index[k]]
            X_new = X + dp
            m_new = m + dm
            err_new = np.linalg.norm(errors(T_new, X_new, m_new), axis=1)
            cost_new = total_cost(err_new, m_new, T_new) if np.all(np.isfinite(err_new)) and m_new > 0 else np.inf
            if cost_new < cost:
                converged = cost - cost_new < rel_tol * cost
                T_cw, X, cost, err, m = T_new, X_new, cost_new, err_new, m_new
                lam = max(lam / 10, 1e-7)
                break
            lam *= 10
            if lam > 1e4:
                break
        done = it + 1
        if lam > 1e4 or converged:
            break
    err_caller = np.empty_like(err)
    err_caller[perm] = err
    return BAResult({k: invert(T_cw[cam_index[k]]) for k in keys}, X, err_caller, cost0, cost, done, m)


def refine_pose(T_world_cam: np.ndarray, X: np.ndarray, uv: np.ndarray, K: np.ndarray, weights: np.ndarray, *,
                iterations: int = 10) -> np.ndarray:
    """Motion-only weighted least squares (Levenberg-Marquardt) of a camera against fixed world points.

    Minimises ``sum_i r_iᵀ W_i r_i`` with ``r_i = proj(T_cam_world X_i) - uv_i`` over the 6 DoF of the
    pose (left perturbation of ``T_cam_world``). ``weights`` are information weights: (N,) scalars
    (``W_i = w_i I``), e.g. ORB-SLAM's ``1 / scale_factor^(2 octave)`` for a keypoint detected on a
    coarse pyramid level, or N×2×2 information matrices (e.g. a pixel sigma plus a point's depth
    uncertainty along its projected ray). Returns the refined ``T_world_cam``; a step that does not
    lower the cost is not taken.
    """
    T_cw = invert(T_world_cam)
    X = np.asarray(X, np.float64)
    uv = np.asarray(uv, np.float64)
    w = np.asarray(weights, np.float64)
    W = w if w.ndim == 3 else w[:, None, None] * np.eye(2)  # N×2×2

    def cost_of(T):
        Xc = X @ T[:3, :3].T + T[:3, 3]
        proj, J = project_with_jacobian(Xc, K)
        r = proj - uv
        return float(np.einsum("ni,nij,nj->", r, W, r)), Xc, r, J

    cost, Xc, r, Jp = cost_of(T_cw)
    lam = 1e-3
    for _ in range(iterations):
        # d Xc / d (v, ω) = [I | −[Xc]×] for Xc' = Xc + v + ω × Xc
        Jx = np.zeros((len(X), 3, 6))
        Jx[:, :, :3] = np.eye(3)
        Jx[:, 0, 4], Jx[:, 0, 5] = Xc[:, 2], -Xc[:, 1]
        Jx[:, 1, 3], Jx[:, 1, 5] = -Xc[:, 2], Xc[:, 0]
        Jx[:, 2, 3], Jx[:, 2, 4] = Xc[:, 1], -Xc[:, 0]
        J = np.einsum("nij,njk->nik", Jp, Jx)  # N×2×6
        WJ = np.einsum("nab,nbk->nak", W, J)  # N×2×6
        H = np.einsum("naj,nak->jk", J, WJ)
        b = np.einsum("nak,na->k", WJ, r)
        while True:
            try:
                delta = -np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-12), b)
            except np.linalg.LinAlgError:
                return invert(T_cw)
            dT = make_pose(so3_exp(delta[3:]), delta[:3])
            T_new = dT @ T_cw
            cost_new, Xc_new, r_new, Jp_new = cost_of(T_new)
            if np.isfinite(cost_new) and cost_new < cost:
                converged = cost - cost_new < 1e-10 * cost
                T_cw, cost, Xc, r, Jp = T_new, cost_new, Xc_new, r_new, Jp_new
                lam = max(lam / 10, 1e-9)
                break
            lam *= 10
            if lam > 1e6:
                return invert(T_cw)
        if converged:
            break
    return invert(T_cw)

