"""``vo-eval --gt G --est E --plot OUT.png``: the aligned estimate over ground truth, as ``evo_ape --plot``.

Drawn with evo's own plotting (``evo.tools.plot.prepare_axis`` / ``traj``) in the frame the metrics
were computed in: both re-based on the estimate's first frame, the estimate aligned as named.
``xz`` (default) is top-down for camera-convention poses (KITTI: x right, z forward, y down); ``xy``
is top-down for world-convention poses (TUM, EuRoC).
"""

from __future__ import annotations

from pathlib import Path

from .alignment import ALIGN_DESCRIPTIONS
from .evaluate import TrajectoryEvaluation
from .files import save_figure_atomic

__all__ = ["PLOT_MODES", "plot_aligned"]

PLOT_MODES = ("xz", "xy", "yz", "3d")


def plot_aligned(path: Path, ev: TrajectoryEvaluation, mode: str = "xz", title: str = "") -> None:
    """Write ``path``: ground truth (dashed grey) and the aligned estimate, in ``mode``'s projection."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from evo.core.trajectory import PosePath3D
    from evo.tools import plot

    pm = plot.PlotMode.xyz if mode == "3d" else plot.PlotMode[mode]
    fig = plt.figure(figsize=(7.0, 6.5), dpi=110)
    ax = plot.prepare_axis(fig, pm)
    plot.traj(ax, pm, PosePath3D(poses_se3=list(ev.gt_rebased)), "--", "gray", "ground truth")
    label = f"estimate ({ev.align}; {ev.frames_evaluated} frames, {ev.frames_missing} missing)"
    if ev.alignment is not None and ev.align in ("scale", "scale_7dof", "7dof"):
        label += f", scale {ev.alignment.scale:.4g}"
    plot.traj(ax, pm, PosePath3D(poses_se3=list(ev.est_aligned)), "-", "tab:blue", label)
    ax.legend(loc="best", fontsize=7)
    ax.set_title(f"{title}\n{mode} view; estimate aligned {ev.align}: {ALIGN_DESCRIPTIONS[ev.align]}", fontsize=8)
    try:
        save_figure_atomic(fig, path, "--plot")
    finally:
        plt.close(fig)
