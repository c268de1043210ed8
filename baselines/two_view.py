"""Two-view geometry from point correspondences: pure functions, no state.

Shared by the OpenCV front ends (:mod:`baselines.opencv_vo`) and reusable by any front end that
has correspondences (e.g. dense flow sampled at pixels): correspondences → essential matrix →
``T_i_j`` with a unit-norm translation → triangulated points → scale ratio against known depths.

Conventions (see :mod:`vo_core.pose`): ``pts_i``/``pts_j`` are N×2 float pixel coordinates in
images i and j of one pinhole camera ``K`` (3×3, undistorted). OpenCV's ``recoverPose`` gives
``(R, t)`` with ``X_j = R X_i + t`` (that is ``T_j_i``); every function here returns ``T_i_j``
(camera j expressed in camera i), the project's relative-pose convention.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from vo_core.ground_plane import GroundPlane, fit_ground_plane  # re-exported: the road plane lives in vo_core
from vo_core.pose import invert, make_pose
from vo_core.presets import in_range, one_of, positive

#: RANSAC variants of ``cv2.findEssentialMat`` by name (config files name them).
RANSAC_METHODS = {"ransac": cv2.RANSAC, "lmeds": cv2.LMEDS, "usac_default": cv2.USAC_DEFAULT,
                  "usac_accurate": cv2.USAC_ACCURATE, "usac_magsac": cv2.USAC_MAGSAC}
#: How :func:`estimate_relative_pose` picks E's decomposition (its ``cheirality`` argument).
CHEIRALITY_TESTS = ("opencv", "linear")

__all__ = [
    "RANSAC_METHODS", "CHEIRALITY_TESTS", "TwoViewConfig", "measurement_sigmas",
    "TwoViewPose", "Triangulation", "opencv_to_T_i_j", "median_flow_px", "estimate_relative_pose",
    "triangulate", "depth_scale_ratio", "back_project", "transfer_px", "derotated_parallax", "initial_parallax",
    "GroundPlane", "fit_ground_plane",
]


@dataclass
class TwoViewConfig:
    """The two-view parameters every essential-matrix front end shares (``orb``, ``klt``, ``orb-map``,
    ``hybrid``): RANSAC, triangulation, and the floors of the measurement sigmas
    (:func:`measurement_sigmas`). Pixels refer to the input images."""

    ransac_method: str = "usac_accurate"
    ransac_threshold_px: float = 1.0
    ransac_confidence: float = 0.999
    ransac_max_iters: int = 1000
    max_reprojection_px: float = 2.0
    min_triangulation_angle_deg: float = 0.2
    sigma_px_floor: float = 0.5
    sigma_rot_floor_rad: float = 0.002
    sigma_trans_floor_rel: float = 0.05

    def __post_init__(self):
        one_of(self, "ransac_method", choices=RANSAC_METHODS)
        positive(self, "ransac_threshold_px", "ransac_max_iters", "max_reprojection_px", "sigma_px_floor",
                 "sigma_rot_floor_rad", "sigma_trans_floor_rel")
        in_range(self, 0.0, 1.0, "ransac_confidence", bounds="()")
        # Cooperative: a config built on several bases (OrbConfig, OrbMapConfig, HybridConfig) runs
        # every base's checks through one super() chain.
        getattr(super(), "__post_init__", lambda: None)()


def measurement_sigmas(cfg: TwoViewConfig, n_inliers: int, reproj_px: float, scale: float, focal: float,
                       flow_px: float | None = None) -> np.ndarray:
    """Heuristic standard deviations (rx, ry, rz [rad], tx, ty, tz [units]) of a two-view measurement.

    No peer derives pose-graph covariances from two-view RANSAC exactly; this follows the
    first-order rule that angular error ≈ pixel noise / focal / √inliers (and, for the
    translation direction, pixel noise / parallax / √inliers), with floors for the systematic
    errors that dominate on real images (rotation ≈ 0.1°/frame, translation ≈ 5 % on KITTI).
    ``scale`` is the translation's length; ``flow_px`` None leaves the translation at its floor
    (a pose from PnP on a map, whose parallax is not one pair's).
    """
    px = max(reproj_px if np.isfinite(reproj_px) else cfg.sigma_px_floor, cfg.sigma_px_floor)
    root_n = np.sqrt(max(n_inliers, 1))
    s_rot = max(cfg.sigma_rot_floor_rad, px / focal / root_n)
    rel = cfg.sigma_trans_floor_rel if flow_px is None else \
        max(cfg.sigma_trans_floor_rel, px / max(flow_px, 1e-3) / root_n)
    s_trans = abs(scale) * rel
    return np.array([s_rot] * 3 + [max(s_trans, 1e-6)] * 3)


@dataclass
class TwoViewPose:
    """Result of :func:`estimate_relative_pose`.

    Attributes:
        ok: False when no usable pose was found; ``reason`` then says why.
        T_i_j: 4×4 pose of camera j in camera i; translation has unit norm (direction only).
        inliers: (N,) bool, RANSAC inliers of the chosen essential matrix.
        n_inliers: ``inliers.sum()``.
        n_cheirality: inliers in front of both cameras and nearer than 50 baselines (OpenCV's
            ``recoverPose`` test); it picks the decomposition. Far points are kept in ``inliers``
            because on highways most points are far; :func:`triangulate` judges them.
        E: 3×3 essential matrix with ``x_j^T E x_i = 0`` (normalised coordinates), or None.
    """

    ok: bool
    reason: str = ""
    T_i_j: np.ndarray = field(default_factory=lambda: np.eye(4))
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    n_inliers: int = 0
    n_cheirality: int = 0
    E: np.ndarray | None = None


@dataclass
class Triangulation:
    """Result of :func:`triangulate` for N correspondences.

    Attributes:
        X_i: N×3 points in camera i (same units as the translation of the ``T_i_j`` used).
        depth_i, depth_j: (N,) z of each point in camera i and in camera j.
        reprojection_px: (N,) larger of the two image reprojection errors, pixels.
        angle_deg: (N,) triangulation angle between the two viewing rays, degrees.
        valid: (N,) bool, in front of both cameras, finite, reprojection below the threshold and
            angle above the minimum given to :func:`triangulate`.
    """

    X_i: np.ndarray
    depth_i: np.ndarray
    depth_j: np.ndarray
    reprojection_px: np.ndarray
    angle_deg: np.ndarray
    valid: np.ndarray

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())

    def rms_reprojection_px(self) -> float:
        """RMS reprojection error (px) over valid points; NaN when there are none."""
        if not self.valid.any():
            return float("nan")
        return float(np.sqrt(np.mean(self.reprojection_px[self.valid] ** 2)))


def opencv_to_T_i_j(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Convert OpenCV's ``(R, t)`` with ``X_j = R X_i + t`` (``T_j_i``) into ``T_i_j``."""
    return invert(make_pose(R, np.asarray(t, dtype=np.float64).reshape(3)))


def median_flow_px(pts_i: np.ndarray, pts_j: np.ndarray) -> float:
    """Median image displacement ``|pts_j − pts_i|`` (px) of N×2 correspondences; 0 when N = 0."""
    if len(pts_i) == 0:
        return 0.0
    return float(np.median(np.linalg.norm(np.asarray(pts_j) - np.asarray(pts_i), axis=1)))


def estimate_relative_pose(pts_i: np.ndarray, pts_j: np.ndarray, K: np.ndarray, *,
                           threshold_px: float = 1.0, confidence: float = 0.999,
                           max_iters: int = 1000, min_inliers: int = 30,
                           method: str = "ransac", cheirality: str = "opencv") -> TwoViewPose:
    """5-point essential matrix in RANSAC, then the cheirality-checked decomposition.

    Args:
        pts_i, pts_j: N×2 pixel coordinates of the same points in images i and j.
        K: 3×3 intrinsics shared by both images.
        threshold_px: RANSAC threshold, distance to the epipolar line in pixels.
        method: a key of :data:`RANSAC_METHODS` (``"ransac"``: OpenCV's classic RANSAC;
            ``"usac_accurate"``: USAC with local optimisation, a more accurate E for a little time).
        min_inliers: fewer RANSAC inliers than this, or fewer than half of it in front of both
            cameras, is reported as ``ok=False``.
        cheirality: ``"opencv"`` (``cv2.recoverPose``) or ``"linear"`` (:func:`_cheirality_linear`:
            the same decompositions and test on the inliers only, each point's depth by linear least
            squares along its first ray; 0.5 instead of 2.2 ms with ~550 inliers, the same
            decomposition chosen on 88 KITTI 00 pairs, counts a few points apart at the 50-baseline limit).

    Returns:
        :class:`TwoViewPose` with ``T_i_j`` (unit translation) and the inlier mask. Never raises
        on degenerate input (too few points, pure rotation, identical images): ``ok`` is False and
        ``reason`` says why.
    """
    pts_i = np.ascontiguousarray(pts_i, dtype=np.float64).reshape(-1, 2)
    pts_j = np.ascontiguousarray(pts_j, dtype=np.float64).reshape(-1, 2)
    n = len(pts_i)
    if n < max(5, min_inliers):
        return TwoViewPose(False, f"{n} correspondences, need {max(5, min_inliers)}",
                           inliers=np.zeros(n, dtype=bool))
    K = np.asarray(K, dtype=np.float64)
    if method not in RANSAC_METHODS:
        raise ValueError(f"unknown RANSAC method {method!r}; choose one of {sorted(RANSAC_METHODS)}")
    if cheirality not in CHEIRALITY_TESTS:
        raise ValueError(f"unknown cheirality test {cheirality!r}; choose one of {list(CHEIRALITY_TESTS)}")
    # Solve in normalised coordinates (identity K, threshold in focal units): this is what
    # findEssentialMat does internally with a K, and OpenCV 5.1's USAC variants only succeed this way.
    focal = 0.5 * (K[0, 0] + K[1, 1])
    x_i = _normalise(pts_i, K)
    x_j = _normalise(pts_j, K)
    I3 = np.eye(3)
    try:
        E_all, mask = cv2.findEssentialMat(x_i, x_j, I3, method=RANSAC_METHODS[method], prob=confidence,
                                           threshold=threshold_px / focal, maxIters=max_iters)
    except cv2.error as err:  # degenerate configurations can trip OpenCV's internal asserts
        return TwoViewPose(False, f"essential matrix failed ({str(err).strip().splitlines()[-1]})",
                           inliers=np.zeros(n, dtype=bool))
    if E_all is None or mask is None or E_all.shape[0] < 3 or E_all.shape[0] % 3 != 0:
        return TwoViewPose(False, "no essential matrix (degenerate correspondences)",
                           inliers=np.zeros(n, dtype=bool))
    ransac_inliers = mask.ravel().astype(bool)
    best: TwoViewPose | None = None
    # The 5-point solver may return up to 10 candidates stacked as (3k)×3; keep the one whose
    # decomposition has the most points in front of both cameras.
    for k in range(E_all.shape[0] // 3):
        E = E_all[3 * k: 3 * k + 3]
        if not np.all(np.isfinite(E)):
            continue
        if cheirality == "linear":
            n_front, R, t = _cheirality_linear(E, x_i[ransac_inliers], x_j[ransac_inliers])
        else:
            m = ransac_inliers.astype(np.uint8).reshape(-1, 1).copy()
            try:
                _, R, t, m_out = cv2.recoverPose(E, x_i, x_j, I3, mask=m)
            except cv2.error:
                continue
            n_front = int((m_out.ravel().astype(bool) & ransac_inliers).sum())
        if best is None or n_front > best.n_cheirality:
            best = TwoViewPose(True, "", opencv_to_T_i_j(R, t), ransac_inliers.copy(),
                               int(ransac_inliers.sum()), n_front, E.copy())
    if best is None:
        return TwoViewPose(False, "degenerate essential matrix (no valid decomposition)",
                           inliers=np.zeros(n, dtype=bool))
    if best.n_inliers < min_inliers:
        best.ok = False
        best.reason = f"degenerate essential matrix: {best.n_inliers} RANSAC inliers, need {min_inliers}"
    elif best.n_cheirality < min_inliers // 2:
        # A correct E puts most inliers in front of both cameras; when almost none are, E is
        # explained by noise (static or rotation-only frames) and its decomposition is arbitrary.
        best.ok = False
        best.reason = (f"degenerate essential matrix: {best.n_cheirality} of {best.n_inliers} inliers "
                       f"pass the cheirality test, need {min_inliers // 2}")
    return best


def _cheirality_linear(E: np.ndarray, x_i: np.ndarray, x_j: np.ndarray, max_depth: float = 50.0
                       ) -> tuple[int, np.ndarray, np.ndarray]:
    """``recoverPose``'s choice among E's four decompositions, vectorised: ``(n_front, R, t)``.

    The candidates in OpenCV's order ((R1, t), (R2, t), (R1, −t), (R2, −t)), the first with the most
    points in front of both cameras and nearer than ``max_depth`` baselines. A point's depth λ along
    its ray in camera i solves ``λ (R x_i) + t ∥ x_j`` in least squares (OpenCV triangulates each
    point by a 4×4 SVD, which is what costs).
    """
    R1, R2, t = cv2.decomposeEssentialMat(E)
    m = np.column_stack([x_i, np.ones(len(x_i))])
    best = (-1, R1, t)
    for R, tt in ((R1, t), (R2, t), (R1, -t), (R2, -t)):
        Rm = m @ R.T
        a = Rm[:, :2] - x_j * Rm[:, 2:3]
        b = x_j * tt[2, 0] - tt[:2, 0]
        lam = np.einsum("ij,ij->i", a, b) / np.maximum(np.einsum("ij,ij->i", a, a), 1e-300)
        z_j = lam * Rm[:, 2] + tt[2, 0]
        n = int(np.count_nonzero((lam > 0) & (lam < max_depth) & (z_j > 0) & (z_j < max_depth)))
        if n > best[0]:
            best = (n, R, tt)
    return best


def _normalise(pts: np.ndarray, K: np.ndarray) -> np.ndarray:
    """N×2 pixels → N×2 normalised image coordinates ``K⁻¹ [u, v, 1]`` (no distortion)."""
    return np.ascontiguousarray((pts - K[:2, 2]) @ np.linalg.inv(K[:2, :2]).T)


def triangulate(pts_i: np.ndarray, pts_j: np.ndarray, K: np.ndarray, T_i_j: np.ndarray, *,
                max_reprojection_px: float = 2.0, min_angle_deg: float = 0.0) -> Triangulation:
    """Linear (DLT) triangulation of N correspondences given the relative pose ``T_i_j``.

    The points come out in camera i, in the units of ``T_i_j``'s translation (unit baseline for a
    pose from :func:`estimate_relative_pose`).
    """
    pts_i = np.asarray(pts_i, dtype=np.float64).reshape(-1, 2)
    pts_j = np.asarray(pts_j, dtype=np.float64).reshape(-1, 2)
    n = len(pts_i)
    K = np.asarray(K, dtype=np.float64)
    if n == 0:
        z = np.zeros(0)
        return Triangulation(np.zeros((0, 3)), z, z, z, z, np.zeros(0, dtype=bool))
    T_j_i = invert(T_i_j)
    P_i = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P_j = K @ T_j_i[:3, :4]
    Xh = cv2.triangulatePoints(P_i, P_j, pts_i.T.copy(), pts_j.T.copy())  # 4×N
    with np.errstate(divide="ignore", invalid="ignore"):
        X_i = (Xh[:3] / Xh[3]).T
    X_j = X_i @ T_j_i[:3, :3].T + T_j_i[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        proj_i = X_i @ K.T
        proj_i = proj_i[:, :2] / proj_i[:, 2:3]
        proj_j = X_j @ K.T
        proj_j = proj_j[:, :2] / proj_j[:, 2:3]
        err = np.maximum(np.linalg.norm(proj_i - pts_i, axis=1), np.linalg.norm(proj_j - pts_j, axis=1))
        # Angle between the rays from the two camera centres (both in camera i coordinates).
        ray_i = X_i
        ray_j = X_i - T_i_j[:3, 3]
        cosang = np.sum(ray_i * ray_j, axis=1) / (np.linalg.norm(ray_i, axis=1) * np.linalg.norm(ray_j, axis=1))
        angle = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
    finite = np.all(np.isfinite(X_i), axis=1) & np.isfinite(err) & np.isfinite(angle)
    valid = finite & (X_i[:, 2] > 0) & (X_j[:, 2] > 0)
    valid &= np.where(finite, err, np.inf) <= max_reprojection_px
    valid &= np.where(finite, angle, 0.0) >= min_angle_deg
    return Triangulation(X_i, X_i[:, 2], X_j[:, 2], np.where(finite, err, np.inf),
                         np.where(finite, angle, 0.0), valid)


def depth_scale_ratio(depth_known: np.ndarray, depth_new: np.ndarray, *,
                      min_points: int = 20) -> tuple[float | None, int]:
    """Robust scale ``s`` with ``depth_known ≈ s · depth_new`` for the same points.

    ``depth_known`` are depths (in one camera) from an earlier reconstruction in the trajectory's
    units, ``depth_new`` depths of the same points from a new unit-baseline reconstruction. The
    estimate is the median of the per-point ratios after rejecting ratios more than 3 scaled MADs
    from the median (in log space, so that halving and doubling weigh the same).

    Returns:
        ``(s, n_used)``; ``s`` is None when fewer than ``min_points`` usable points remain.
    """
    a = np.asarray(depth_known, dtype=np.float64).ravel()
    b = np.asarray(depth_new, dtype=np.float64).ravel()
    ok = np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0)
    if ok.sum() < min_points:
        return None, int(ok.sum())
    log_r = np.log(a[ok] / b[ok])
    med = np.median(log_r)
    mad = 1.4826 * np.median(np.abs(log_r - med))
    keep = np.abs(log_r - med) <= max(3.0 * mad, 1e-9)
    if keep.sum() < min_points:
        return None, int(keep.sum())
    return float(np.exp(np.median(log_r[keep]))), int(keep.sum())


def back_project(pixels: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """N×2 pixels with depths (N,) along z → N×3 points in that camera."""
    ones = np.ones((len(pixels), 1))
    rays = np.hstack([pixels, ones]) @ np.linalg.inv(K).T
    return rays * np.asarray(depth, dtype=np.float64).reshape(-1, 1)


def transfer_px(pts_i: np.ndarray, depth_i: np.ndarray, K: np.ndarray, T_i_j: np.ndarray) -> np.ndarray:
    """Where points of image i with known depth appear in image j.

    Args:
        pts_i: N×2 pixels in image i; depth_i: (N,) their z in camera i (units of ``T_i_j``).
        T_i_j: pose of camera j in camera i.

    Returns:
        N×2 pixels in image j (NaN for points behind camera j).
    """
    pts_i = np.asarray(pts_i, dtype=np.float64).reshape(-1, 2)
    X_i = np.c_[_normalise(pts_i, np.asarray(K, dtype=np.float64)), np.ones(len(pts_i))]
    X_i *= np.asarray(depth_i, dtype=np.float64).reshape(-1, 1)
    T_j_i = invert(T_i_j)
    X_j = X_i @ T_j_i[:3, :3].T + T_j_i[:3, 3]
    uvw = X_j @ np.asarray(K, dtype=np.float64).T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = uvw[:, :2] / uvw[:, 2:3]
    uv[X_j[:, 2] <= 0] = np.nan
    return uv


def derotated_parallax(pts_a: np.ndarray, pts_b: np.ndarray, K: np.ndarray, T_a_b: np.ndarray) -> np.ndarray:
    """(N,) displacement (px) left after removing the rotation of ``T_a_b`` from a ↔ b matches.

    A pure rotation maps pixel a to ``K R_ab^T K⁻¹ a`` in image b; what remains is the parallax that
    the translation caused, the quantity that makes the essential matrix (and triangulation)
    well-posed. Rotation alone can produce large flow with no parallax at all.
    """
    H = K @ T_a_b[:3, :3].T @ np.linalg.inv(K)
    h = np.hstack([pts_a, np.ones((len(pts_a), 1))]) @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        rotated = h[:, :2] / h[:, 2:3]
    return np.linalg.norm(pts_b - rotated, axis=1)


def initial_parallax(pts_a: np.ndarray, pts_b: np.ndarray, K: np.ndarray, T_a_b: np.ndarray,
                     max_over_raw: float = 1.5) -> tuple[float, float, float]:
    """Median parallax (px) of a ↔ b matches for deciding whether a two-view pose can start a map:
    ``(parallax, derotated, raw)``, the median derotated parallax (:func:`derotated_parallax` with the pose's
    own rotation) capped at ``max_over_raw`` × the median raw displacement.

    At low parallax a wrong rotation fits the matches about as well as the right one and leaves more
    derotated parallax, not less. The derotated parallax exceeds the raw displacement only by the share of
    the true rotation's flow that opposes the translation's, which is small where low parallax happens (a
    straight road: 3.2 against 2.7 px on the 25 fps synthetic drive); a multiple of it is the wrong rotation's
    (10.1 against 1.6 px). In a turn the derotated one is the smaller and counts as it is.
    """
    derotated = float(np.median(derotated_parallax(pts_a, pts_b, K, T_a_b)))
    raw = float(np.median(np.linalg.norm(np.asarray(pts_b) - np.asarray(pts_a), axis=1)))
    return min(derotated, max_over_raw * raw), derotated, raw
