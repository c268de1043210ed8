"""One estimate against its ground truth: every trajectory metric, each with the reason when it is n/a.

:func:`evaluate_trajectory` composes the pure metric modules (:mod:`.alignment`,
:mod:`.kitti_odometry`, :mod:`.trajectory_metrics`, :mod:`.snippet_ate`) on a
:class:`~eval.matching.MatchedTrajectories`; :func:`protocol_sentence` names each definition for
every printed or saved number.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vo_core.errors import InputError

from .alignment import ALIGN_DESCRIPTIONS, Alignment, fit_alignment, rebase_on
from .config import TrajectoryMetricsConfig
from .kitti_odometry import DevkitResult, devkit_errors, trajectory_distances
from .matching import MatchedTrajectories
from .snippet_ate import SnippetATE, snippet_ate, snippet_ate_from_windows
from .trajectory_metrics import ate_rmse, rpe

__all__ = ["TrajectoryEvaluation", "evaluate_trajectory", "protocol_sentence", "METRIC_KEYS"]


def _snippet_keys(sizes) -> list[str]:
    return [k for n in sizes for k in (f"snippet_ate_{n}_mean", f"snippet_ate_{n}_std")]


#: The JSON keys of one evaluation (default snippet sizes 5 and 3), in order.
METRIC_KEYS = ["t_err_pct", "r_err_deg_per_100m", "ate_rmse_m", "rpe_trans_m", "rpe_rot_deg",
               *_snippet_keys((5, 3)), "frames_evaluated", "frames_missing", "align", "protocol"]


@dataclass
class TrajectoryEvaluation:
    """All metrics of one estimate; a metric that could not be computed is None with a reason."""

    align: str
    frames_evaluated: int
    frames_missing: int
    missing_definition: str
    t_err_pct: float | None = None
    r_err_deg_per_100m: float | None = None
    ate_rmse_m: float | None = None
    rpe_trans_m: float | None = None
    rpe_rot_deg: float | None = None
    snippets: dict[int, SnippetATE | None] = field(default_factory=dict)
    #: metric name → why it is n/a (one short clause)
    not_computed: dict[str, str] = field(default_factory=dict)
    devkit: DevkitResult | None = None
    alignment: Alignment | None = None
    #: N×4×4 ground truth re-based on the estimate's first frame (the full grid), for plots
    gt_rebased: np.ndarray | None = None
    #: M×4×4 aligned estimate at ``grid_index``, for plots
    est_aligned: np.ndarray | None = None
    grid_index: np.ndarray | None = None
    gt_path_length_m: float = 0.0
    #: the rigid poses both were re-based on (ground truth at, and estimate of, the estimate's first frame)
    gt_base: np.ndarray | None = None
    est_base: np.ndarray | None = None
    snippet_source: str = "trajectory"
    config: TrajectoryMetricsConfig = field(default_factory=TrajectoryMetricsConfig)

    @property
    def anything_computed(self) -> bool:
        return any(v is not None for v in self.metric_values().values())

    def metric_values(self) -> dict[str, float | None]:
        out = {"t_err_pct": self.t_err_pct, "r_err_deg_per_100m": self.r_err_deg_per_100m,
               "ate_rmse_m": self.ate_rmse_m, "rpe_trans_m": self.rpe_trans_m, "rpe_rot_deg": self.rpe_rot_deg}
        for n in self.config.snippet_sizes:
            s = self.snippets.get(n)
            out[f"snippet_ate_{n}_mean"] = None if s is None else s.mean
            out[f"snippet_ate_{n}_std"] = None if s is None else s.std
        return out

    def to_json(self) -> dict:
        """The issue's JSON record: metrics (null when n/a), frame counts, ``align`` and ``protocol``."""
        out = dict(self.metric_values())
        out.update(frames_evaluated=self.frames_evaluated, frames_missing=self.frames_missing,
                   align=self.align, protocol=protocol_sentence(self))
        return out

    def alignment_record(self) -> dict | None:
        """The fitted alignment for the JSON: as fitted (on the re-based trajectories) and composed into
        the files' own frames, ``p_gt ≈ scale · rotation @ p_est + translation`` on positions as written."""
        a = self.alignment
        if a is None:
            return None
        Rg, tg = self.gt_base[:3, :3], self.gt_base[:3, 3]
        Re, te = self.est_base[:3, :3], self.est_base[:3, 3]
        R_f = Rg @ a.rotation @ Re.T
        t_f = Rg @ a.translation - a.scale * R_f @ te + tg
        return {"mode": a.mode, "scale": a.scale, "rotation": a.rotation.tolist(), "translation": a.translation.tolist(),
                "frame": "both trajectories re-based on the estimate's first frame; p_aligned = scale * rotation @ p "
                         "+ translation",
                "in_file_frames": {"scale": a.scale, "rotation": R_f.tolist(), "translation": t_f.tolist(),
                                   "definition": "p_gt ~ scale * rotation @ p_est + translation, positions as written "
                                                 "in the two files"}}

    def reasons_line(self) -> str:
        """One line: what was not computed and why ('' when everything was); metrics sharing a reason
        are named together."""
        by_reason: dict[str, list[str]] = {}
        for k, v in self.not_computed.items():
            by_reason.setdefault(v, []).append(k)
        return "; ".join(f"{', '.join(ks)} = n/a ({v})" for v, ks in by_reason.items())


def _na(ev: TrajectoryEvaluation, keys, reason: str) -> None:
    for k in keys:
        ev.not_computed.setdefault(k, reason)


def evaluate_trajectory(matched: MatchedTrajectories, config: TrajectoryMetricsConfig | None = None,
                        pose_windows: dict | None = None) -> TrajectoryEvaluation:
    """Every trajectory metric of ``matched`` under ``config.align``.

    Args:
        matched: ground-truth grid and the estimate at the frames it has.
        config: protocol (alignment, devkit segments, snippet sizes).
        pose_windows: optional per-window predictions, ``{N: (starts, W×N×4×4)}`` where ``starts``
            are grid positions of each window's first frame; used for snippet ATE of size N instead
            of windows cut from the trajectory.

    Raises :class:`InputError` only when the estimate has fewer than 2 frames matched (nothing can
    be computed); every other shortfall is a None metric with its reason in ``not_computed``.
    """
    cfg = config or TrajectoryMetricsConfig()
    if matched.num_present < 2:
        raise InputError(f"only {matched.num_present} estimated pose(s) match the ground truth; nothing was computed",
                         "pass the estimate and ground truth of the same sequence")
    gt_grid = np.asarray(matched.gt_poses, dtype=np.float64)
    k0 = int(matched.grid_index[0])
    gt_rb, gt_base = rebase_on(gt_grid, k0, with_base=True)
    est_rb, est_base = rebase_on(matched.est_poses, 0, with_base=True)
    gt_at_est = gt_rb[matched.grid_index]
    ev = TrajectoryEvaluation(align=cfg.align, frames_evaluated=matched.num_present,
                              frames_missing=matched.frames_missing, missing_definition=matched.missing_definition,
                              gt_rebased=gt_rb, grid_index=matched.grid_index, config=cfg,
                              gt_base=gt_base, est_base=est_base,
                              gt_path_length_m=float(trajectory_distances(gt_grid[:, :3, 3])[-1]))
    aligned_keys = ["t_err_pct", "r_err_deg_per_100m", "ate_rmse_m", "rpe_trans_m", "rpe_rot_deg"]
    try:
        ev.alignment = fit_alignment(gt_at_est[:, :3, 3], est_rb[:, :3, 3], cfg.align)
    except InputError as err:
        _na(ev, aligned_keys, f"{cfg.align} alignment failed: {err}")
    if ev.alignment is not None:
        est_al = ev.alignment.apply(est_rb)
        ev.est_aligned = est_al
        ev.devkit = devkit_errors(gt_rb, matched.est_on_grid(est_al), cfg.segment_lengths_m, cfg.segment_step_frames)
        if ev.devkit is not None:
            ev.t_err_pct, ev.r_err_deg_per_100m = ev.devkit.t_err_pct, ev.devkit.r_err_deg_per_100m
        elif ev.gt_path_length_m <= min(cfg.segment_lengths_m):
            _na(ev, aligned_keys[:2], f"ground-truth path is {ev.gt_path_length_m:.1f} m, not beyond the shortest "
                                      f"segment ({min(cfg.segment_lengths_m):g} m)")
        else:
            _na(ev, aligned_keys[:2], "no devkit segment has both its first and last frame in the estimate")
        ev.ate_rmse_m = ate_rmse(gt_at_est, est_al)
        frame_idx = matched.grid_index
        r = rpe(gt_at_est, est_al, frame_idx)
        if r is None:
            _na(ev, aligned_keys[3:], "no two consecutive frames in the estimate")
        else:
            ev.rpe_trans_m, ev.rpe_rot_deg = r.trans_m, r.rot_deg
    pose_windows = pose_windows or {}
    for n in cfg.snippet_sizes:
        if n in pose_windows:
            starts, windows = pose_windows[n]
            starts = np.asarray(starts, dtype=np.int64)
            if starts.size and (starts.min() < 0 or starts.max() + n > matched.num_grid):
                raise InputError(f"per-window predictions of size {n} start outside the ground truth's "
                                 f"{matched.num_grid} frames", "pass windows of the same sequence")
            gt_w = np.stack([gt_grid[s:s + n] for s in starts]) if starts.size else np.zeros((0, n, 4, 4))
            ev.snippets[n] = snippet_ate_from_windows(gt_w, windows) if starts.size else None
            ev.snippet_source = "per-window predictions"
        else:
            ev.snippets[n] = snippet_ate(gt_at_est, est_rb, n, matched.grid_index)
        if ev.snippets[n] is None:
            _na(ev, [f"snippet_ate_{n}_mean", f"snippet_ate_{n}_std"], f"no window of {n} consecutive frames")
    return ev


def protocol_sentence(ev: TrajectoryEvaluation, with_counts: bool = True) -> str:
    """One sentence naming each definition behind ``ev``'s numbers; with ``with_counts`` also its frame
    counts and why any metric is n/a (without: the protocol shared by every row of a suite)."""
    cfg = ev.config
    lengths = cfg.segment_lengths_m
    align = f"{ev.align}: {ALIGN_DESCRIPTIONS[ev.align]}"
    sizes = " / ".join(str(n) for n in cfg.snippet_sizes)
    text = (
        f"t_err (%) and r_err (deg/100 m): KITTI odometry devkit drift, segments of {lengths[0]:g}-{lengths[-1]:g} m "
        f"(step {lengths[1] - lengths[0] if len(lengths) > 1 else lengths[0]:g} m) by ground-truth path length "
        f"starting every {cfg.segment_step_frames} frames, all segments pooled into one mean, after {align}; "
        f"ATE (m): RMSE of positions after the same alignment; RPE: mean over consecutive frame pairs of the "
        f"relative-pose error's translation norm (m) and rotation-vector angle (deg), after the same alignment; "
        f"snippet ATE (m, SfMLearner protocol, from {ev.snippet_source}): windows of {sizes} consecutive frames, both "
        f"re-based on the window's first frame, one least-squares scale per window, sqrt(sum |gt - s est|^2)/N, mean "
        f"and population std over all windows, independent of the alignment; ")
    if not with_counts:
        return text + f"missing frames ({ev.missing_definition}) are counted, never interpolated."
    text += (f"frames: {ev.frames_evaluated} evaluated, {ev.frames_missing} missing ({ev.missing_definition}), "
             "never interpolated")
    if ev.not_computed:
        text += f"; not computed: {ev.reasons_line()}"
    return text + "."
