"""What ``vo-eval`` prints and writes: tables with the protocol beside every number, CSV, plots.

* :func:`metrics_table` — the terminal table of one evaluation (metric, value, protocol);
* :func:`results_markdown` / :func:`write_results_csv` — one row per method × sequence;
* :func:`plot_trajectories` — top-down x–z view, every method over ground truth, aligned as named;
* :func:`plot_errors` — devkit t_err and r_err against segment length, as the devkit's plots.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from vo_core.atomic import atomic_output

from .alignment import ALIGN_DESCRIPTIONS
from .evaluate import TrajectoryEvaluation, protocol_sentence

__all__ = ["COLUMNS", "column_protocols", "metrics_table", "results_markdown", "write_results_csv",
           "method_colors", "plot_trajectories", "plot_errors", "fmt"]

#: (key, heading, unit) of the metric columns.
COLUMNS = [
    ("t_err_pct", "t_err", "%"),
    ("r_err_deg_per_100m", "r_err", "deg/100 m"),
    ("ate_rmse_m", "ATE", "m"),
    ("rpe_trans_m", "RPE trans", "m"),
    ("rpe_rot_deg", "RPE rot", "deg"),
]


def fmt(value, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "n/a"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return f"{value:.{digits}g}" if abs(value) < 1e-3 or abs(value) >= 1e4 else f"{value:.{digits}f}"


def column_protocols(align: str, lengths=(100.0, 800.0), step: int = 10, snippet_sizes=(5, 3)) -> dict[str, str]:
    """Short protocol label per metric key (printed beside every number)."""
    seg = f"KITTI devkit {lengths[0]:g}-{lengths[-1]:g} m segments every {step} frames, pooled, {align}"
    out = {"t_err_pct": seg, "r_err_deg_per_100m": seg,
           "ate_rmse_m": f"RMSE of positions, {align}",
           "rpe_trans_m": f"mean over consecutive frame pairs, {align}",
           "rpe_rot_deg": f"mean rotation-vector angle over consecutive frame pairs, {align}"}
    for n in snippet_sizes:
        out[f"snippet_ate_{n}"] = f"SfMLearner {n}-frame snippets, per-window LS scale, mean ± population std"
    return out


def metrics_table(ev: TrajectoryEvaluation) -> str:
    """Plain-text table of one evaluation: metric | value | protocol."""
    cfg = ev.config
    prot = column_protocols(ev.align, cfg.segment_lengths_m, cfg.segment_step_frames, cfg.snippet_sizes)
    vals = ev.metric_values()
    lines = []
    for key, head, unit in COLUMNS:
        v = fmt(vals[key]) if vals[key] is not None else f"n/a ({ev.not_computed.get(key, '')})"
        lines.append((f"{head} [{unit}]", v, prot[key]))
    for n in cfg.snippet_sizes:
        m, s = vals[f"snippet_ate_{n}_mean"], vals[f"snippet_ate_{n}_std"]
        v = f"{fmt(m)} ± {fmt(s)}" if m is not None else f"n/a ({ev.not_computed.get(f'snippet_ate_{n}_mean', '')})"
        lines.append((f"snippet ATE {n} [m]", v, prot[f"snippet_ate_{n}"]))
    lines.append(("frames", f"{ev.frames_evaluated} evaluated, {ev.frames_missing} missing", ev.missing_definition))
    w0 = max(len(a) for a, _, _ in lines)
    w1 = max(len(b) for _, b, _ in lines)
    w2 = max(len(c) for _, _, c in lines)
    out = [f"{'metric':<{w0}}  {'value':<{w1}}  protocol", "-" * (w0 + w1 + w2 + 4)]
    out += [f"{a:<{w0}}  {b:<{w1}}  {c}" for a, b, c in lines]
    out.append(f"alignment: {ev.align} = {ALIGN_DESCRIPTIONS[ev.align]}")
    return "\n".join(out)


def _row_values(row) -> dict:
    ev = row.evaluation
    return ev.metric_values() if ev is not None else {}


def results_markdown(rows, align: str, snippet_sizes=(5, 3), lengths=(100.0, 800.0), step: int = 10,
                     title: str = "vo-eval results", threads: int | None = None) -> str:
    """Markdown: a protocol section, then one table per sequence with the protocol in every header."""
    prot = column_protocols(align, lengths, step, snippet_sizes)
    heads = [f"{h} [{u}] ({prot[k]})" for k, h, u in COLUMNS]
    heads += [f"snippet ATE {n} [m] ({prot[f'snippet_ate_{n}']})" for n in snippet_sizes]
    heads += ["frames evaluated / missing", "fps (frames/s, front end + back end)", "status", "note"]
    ok = [r for r in rows if r.evaluation is not None]
    text = [f"# {title}", "", "## Protocol", ""]
    text.append(protocol_sentence(ok[0].evaluation, with_counts=False) if ok else
                f"No method produced an evaluable trajectory; alignment would be {align}: {ALIGN_DESCRIPTIONS[align]}.")
    text.append("")
    text.append("Per-row protocols (frames counted as missing, metrics not computed and why) are in "
                "`results.csv`, column `protocol`; `n/a` marks a metric that could not be computed, with the "
                "reason in `note`." + (f" fps measured with {threads} torch/OpenCV thread(s)." if threads else ""))
    for seq in dict.fromkeys(r.sequence for r in rows):
        text += ["", f"## Sequence {seq}", "", "| method | " + " | ".join(heads) + " |",
                 "|" + "---|" * (len(heads) + 1)]
        for r in (r for r in rows if r.sequence == seq):
            v = _row_values(r)
            cells = [fmt(v.get(k)) for k, _, _ in COLUMNS]
            for n in snippet_sizes:
                m, s = v.get(f"snippet_ate_{n}_mean"), v.get(f"snippet_ate_{n}_std")
                cells.append(f"{fmt(m)} ± {fmt(s)}" if m is not None else "n/a")
            ev = r.evaluation
            cells.append(f"{ev.frames_evaluated} / {ev.frames_missing}" if ev is not None else "n/a")
            cells.append(fmt(r.fps, 3) if r.fps is not None else "n/a")
            cells += [r.status, r.note.replace("|", "/")]
            text.append(f"| {r.method} | " + " | ".join(cells) + " |")
    return "\n".join(text) + "\n"


def write_results_csv(path: Path, rows, snippet_sizes=(5, 3), threads: int | None = None) -> None:
    """One row per method × sequence: every metric, frame counts, fps (and the torch/OpenCV thread count
    it was measured with), status, note and protocol."""
    keys = [k for k, _, _ in COLUMNS] + [f"snippet_ate_{n}_{s}" for n in snippet_sizes for s in ("mean", "std")]
    header = ["sequence", "method", "frontend", "backend", "status", "align", *keys,
              "frames_evaluated", "frames_missing", "lost_frames", "fallback_frames", "fps", "threads", "note",
              "protocol"]
    with atomic_output(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            ev = r.evaluation
            v = _row_values(r)
            w.writerow([r.sequence, r.method, r.frontend, r.backend, r.status, ev.align if ev else "",
                        *[("" if v.get(k) is None else repr(float(v[k]))) for k in keys],
                        ev.frames_evaluated if ev else "", ev.frames_missing if ev else "",
                        _count(getattr(r, "lost_frames", None)), _count(getattr(r, "fallback_frames", None)),
                        "" if r.fps is None else repr(float(r.fps)), "" if threads is None else int(threads), r.note,
                        protocol_sentence(ev) if ev else ""])


def _count(v) -> str:
    return "" if v is None else str(int(v))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def method_colors(labels) -> dict:
    """One colour per method, by its place in the suite's fixed method order, so a method keeps its
    colour in every figure whichever methods failed on a sequence."""
    import matplotlib

    cycle = matplotlib.colormaps["tab10"].colors + matplotlib.colormaps["Dark2"].colors
    return {m: matplotlib.colors.to_hex(cycle[k % len(cycle)]) for k, m in enumerate(dict.fromkeys(labels))}


def plot_trajectories(path: Path, sequence: str, rows, align: str, colors: dict | None = None) -> bool:
    """Top-down (x right, z forward) view of every evaluated method over ground truth.

    Each estimate is drawn as evaluated: re-based on its first frame and aligned with ``align``
    (named in the title and legend). Returns False when no row has a trajectory.
    """
    colors = colors or method_colors(r.method for r in rows)
    evs = [(r.method, r.evaluation) for r in rows if r.evaluation is not None and r.evaluation.est_aligned is not None]
    if not evs:
        return False
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 6.5), dpi=110)
    gt = evs[0][1].gt_rebased
    # All rows share one ground-truth grid, but each is re-based on its own first frame: draw GT in
    # the frame of the first row and bring every estimate into it (rigid, so the plot is faithful).
    ref_first = int(evs[0][1].grid_index[0])
    ax.plot(gt[:, 0, 3], gt[:, 2, 3], "k-", lw=2.2, label="ground truth")
    for label, ev in evs:
        first = int(ev.grid_index[0])
        est = ev.est_aligned
        if first != ref_first:
            est = gt[first][None] @ est  # gt_rebased[first] maps this row's base into the reference one
        ax.plot(est[:, 0, 3], est[:, 2, 3], "-", lw=1.3, color=colors[label],
                label=f"{label} ({align}; {ev.frames_evaluated} frames, {ev.frames_missing} missing)")
        ax.plot(est[:1, 0, 3], est[:1, 2, 3], "o", color=ax.lines[-1].get_color(), ms=4)
    ax.set_xlabel("x [m] (right)")
    ax.set_ylabel("z [m] (forward)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    ax.set_title(f"sequence {sequence}, top-down (x-z); estimates aligned {align}:\n{ALIGN_DESCRIPTIONS[align]}",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


def plot_errors(path: Path, sequence: str, rows, align: str, lengths=(100.0, 200.0, 300.0, 400.0, 500.0, 600.0,
                                                                      700.0, 800.0), colors: dict | None = None) -> bool:
    """Devkit-style t_err (%) and r_err (deg/100 m) against segment length, one line per method.

    When no row has a devkit segment (a sequence shorter than the shortest segment), the figure says
    so and why instead of being left out. Returns whether any curve was drawn.
    """
    colors = colors or method_colors(r.method for r in rows)
    evs = [(r.method, r.evaluation.devkit) for r in rows if r.evaluation is not None and r.evaluation.devkit]
    plt = _plt()
    fig, (a_t, a_r) = plt.subplots(1, 2, figsize=(10.0, 4.2), dpi=110)
    if not evs:
        reasons = sorted({r.evaluation.not_computed.get("t_err_pct", "") for r in rows if r.evaluation is not None}
                         - {""}) or ["no method produced an evaluable trajectory"]
        for a in (a_t, a_r):
            a.text(0.5, 0.5, "t_err / r_err = n/a:\n" + "\n".join(reasons), ha="center", va="center",
                   fontsize=8, wrap=True, transform=a.transAxes)
    for label, dk in evs:
        L = sorted(dk.per_length)
        a_t.plot(L, [dk.per_length[x][0] for x in L], "s-", color=colors[label],
                 label=f"{label}: mean {dk.t_err_pct:.2f} % over {dk.num_segments} segments")
        a_r.plot(L, [dk.per_length[x][1] for x in L], "s-", color=colors[label],
                 label=f"{label}: mean {dk.r_err_deg_per_100m:.3f} deg/100 m")
    a_t.set_xlabel("path length [m]")
    a_t.set_ylabel("translation error [%]")
    a_r.set_xlabel("path length [m]")
    a_r.set_ylabel("rotation error [deg/100 m]")
    for k, a in enumerate((a_t, a_r)):
        a.set_xticks(list(lengths))
        a.set_xlim(lengths[0] - 50.0, lengths[-1] + 50.0)
        a.grid(alpha=0.3)
        if evs:
            a.legend(fontsize=7)
            top = max(v[k] for _, dk in evs for v in dk.per_length.values())
            a.set_ylim(0.0, 1.25 * top if top > 0 else 1.0)  # headroom: single points sit below the legend
    fig.suptitle(f"sequence {sequence}: KITTI devkit drift per segment length, estimates aligned {align}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return bool(evs)
