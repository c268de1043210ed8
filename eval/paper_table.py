"""``vo-eval ... --table md|latex|csv``: the paper table, methods × sequences, in the spirit of
``evo_res --save_table``.

Layout: one block of rows per sequence (one row per method, in the fixed method order), then a
``mean`` block (per method, the mean over the sequences where the metric exists); one column per
metric (``--table-columns``, short headers, fixed decimals per metric); the best value of each column
within each block in bold (md/latex; lowest error, highest fps; ties at the printed precision are all
marked); the protocol once, as a footnote (md, latex caption). CSV carries the same rounded numbers
without marks or footnote (the full-precision numbers and per-row protocol are ``results.csv``).

A method without a value on a sequence where others have one gets ``n/a`` as its mean: a mean over
fewer sequences would not be comparable.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field

import numpy as np

from vo_core.errors import InputError

from .alignment import ALIGN_DESCRIPTIONS

__all__ = ["TABLE_FORMATS", "DEFAULT_COLUMNS", "Column", "TableRecord", "parse_columns", "build_table",
           "render_table", "records_from_rows", "records_from_results_csv"]

TABLE_FORMATS = ("md", "latex", "csv")
DEFAULT_COLUMNS = "t_err,r_err,ate,rpe_rot,snippet_5,fps"


@dataclass(frozen=True)
class Column:
    name: str  # --table-columns name
    key: str  # metric key (snippet: the mean's key)
    head: str
    unit: str
    decimals: int
    higher_is_better: bool = False
    std_key: str | None = None  # snippet ATE: printed as mean ± std


_FIXED = {
    "t_err": Column("t_err", "t_err_pct", "t_err", "%", 2),
    "r_err": Column("r_err", "r_err_deg_per_100m", "r_err", "deg/100 m", 2),
    "ate": Column("ate", "ate_rmse_m", "ATE", "m", 3),
    "rpe_trans": Column("rpe_trans", "rpe_trans_m", "RPE trans", "m", 3),
    "rpe_rot": Column("rpe_rot", "rpe_rot_deg", "RPE rot", "deg", 3),
    "fps": Column("fps", "fps", "fps", "frames/s", 1, higher_is_better=True),
    # Frames the front end could not measure (pose held) and frames a fallback posed (hybrid's PnP/PoseNet).
    "lost": Column("lost", "lost_frames", "lost", "frames", 0),
    "fallback": Column("fallback", "fallback_frames", "fallback", "frames", 0),
}


def parse_columns(spec: str, snippet_sizes) -> list[Column]:
    """``"t_err,ate,snippet_5"`` → columns; unknown names and snippet sizes not evaluated are refused."""
    out = []
    for name in (s.strip() for s in spec.split(",") if s.strip()):
        if name in _FIXED:
            out.append(_FIXED[name])
        elif name.startswith("snippet_") and name[8:].isdigit() and int(name[8:]) in snippet_sizes:
            n = int(name[8:])
            out.append(Column(name, f"snippet_ate_{n}_mean", f"snippet ATE {n}", "m", 3,
                              std_key=f"snippet_ate_{n}_std"))
        else:
            sizes = ", ".join(f"snippet_{n}" for n in snippet_sizes)
            raise InputError(f"unknown --table-columns entry {name!r}",
                             f"choose from {', '.join(_FIXED)}, {sizes}")
    if not out:
        raise InputError("--table-columns is empty", f"pass e.g. {DEFAULT_COLUMNS}")
    return out


@dataclass
class TableRecord:
    """One method on one sequence, as the table needs it (from a suite row or a results.csv line)."""

    sequence: str
    method: str
    status: str  # ok | unavailable | failed
    values: dict = field(default_factory=dict)  # metric key (and "fps") → float or None


def records_from_rows(rows) -> list[TableRecord]:
    out = []
    for r in rows:
        vals = dict(r.evaluation.metric_values()) if r.evaluation is not None else {}
        vals["fps"] = r.fps
        vals["lost_frames"] = getattr(r, "lost_frames", None)
        vals["fallback_frames"] = getattr(r, "fallback_frames", None)
        out.append(TableRecord(r.sequence, r.method, r.status, vals))
    return out


def records_from_results_csv(path) -> tuple[list[TableRecord], str, int | None]:
    """Records, alignment and thread count of a ``results.csv`` written by ``vo-eval`` (re-tabulates a
    suite without running it again)."""
    from .files import read_text

    lines = list(csv.DictReader(io.StringIO(read_text(path, "results"))))
    need = {"sequence", "method", "status", "align"}
    if not lines or not need <= set(lines[0]):
        raise InputError(f"{path} is not a vo-eval results.csv (needs columns {', '.join(sorted(need))})",
                         "pass the results.csv of a vo-eval suite")
    recs, aligns, threads = [], {r["align"] for r in lines if r["align"]}, None
    for r in lines:
        vals = {}
        for k, v in r.items():
            if k in ("sequence", "method", "status", "align", "frontend", "backend", "note", "protocol"):
                continue
            try:
                vals[k] = float(v) if v not in ("", None) else None
            except ValueError:
                vals[k] = None
        if vals.get("threads") is not None:
            threads = int(vals["threads"])
        recs.append(TableRecord(r["sequence"], r["method"], r["status"], vals))
    if len(aligns) > 1:
        raise InputError(f"{path} mixes alignments {sorted(aligns)}", "tabulate one alignment at a time")
    return recs, (aligns.pop() if aligns else "7dof"), threads


@dataclass
class Table:
    columns: list[Column]
    blocks: list[tuple[str, list[tuple[str, str, dict]]]]  # (sequence or "mean", [(method, status, values)])
    best: dict  # (block, column name) → set of methods
    mean_over: dict  # column name → sequences its mean covers
    sequences: list[str]


def _round(v, d):
    return None if v is None or not np.isfinite(v) else round(float(v), d) + 0.0  # + 0.0: no "-0.000"


def build_table(records: list[TableRecord], columns: list[Column]) -> Table:
    seqs = list(dict.fromkeys(r.sequence for r in records))
    methods = list(dict.fromkeys(r.method for r in records))
    by = {(r.sequence, r.method): r for r in records}
    if any(c.key == "fps" for c in columns) and not any(r.values.get("fps") is not None for r in records):
        columns = [c for c in columns if c.key != "fps"]  # scored files, not runs: no speed to report
    blocks = []
    for s in seqs:
        blocks.append((s, [(m, by[(s, m)].status, by[(s, m)].values) for m in methods if (s, m) in by]))
    mean_over, means = {}, {m: {} for m in methods}
    for c in columns:
        keys = [c.key] + ([c.std_key] if c.std_key else [])
        have = [s for s in seqs if any(by[(s, m)].values.get(c.key) is not None for m in methods if (s, m) in by)]
        mean_over[c.name] = have
        for m in methods:
            for k in keys:
                v = [by[(s, m)].values.get(k) if (s, m) in by else None for s in have]
                means[m][k] = float(np.mean(v)) if have and all(x is not None for x in v) else None
    if len(seqs) > 1:
        blocks.append(("mean", [(m, "ok", means[m]) for m in methods]))
    best = {}
    for name, rows in blocks:
        for c in columns:
            vals = {m: _round(v.get(c.key), c.decimals) for m, _, v in rows}
            vals = {m: v for m, v in vals.items() if v is not None}
            if len(vals) >= 2:
                target = max(vals.values()) if c.higher_is_better else min(vals.values())
                best[(name, c.name)] = {m for m, v in vals.items() if v == target}
    return Table(columns, blocks, best, mean_over, seqs)


def _cell(values: dict, c: Column, with_std: bool = True) -> str:
    v = _round(values.get(c.key), c.decimals)
    if v is None:
        return "n/a"
    text = f"{v:.{c.decimals}f}"
    s = _round(values.get(c.std_key), c.decimals) if c.std_key and with_std else None
    return text + (f" ± {s:.{c.decimals}f}" if s is not None else "")


#: What a method's row is, where its name could be read as something else.
METHOD_NOTES = {
    "orb": "orb: ORB features matched to keyframes with monovo's two-view geometry, not ORB-SLAM (no map, no "
           "bundle adjustment, no relocalisation)",
    "orb-map": "orb-map: ORB features tracked against a local map with a local bundle adjustment (ORB-SLAM's "
               "tracking thread, no loop closing; experimental)",
    "colmap": "colmap: offline incremental SfM over all frames at once",
}


#: What a ``+backend`` suffix means.
BACKEND_NOTES = {
    "gtsam": "+gtsam: online ISAM2 fixed-lag pose graph over the front end's relative poses",
    "gtsam-ba": "+gtsam-ba: sliding-window bundle adjustment (GTSAM) over the front end's keyframe tracks",
}


def footnote(table: Table, align: str, lengths=(100.0, 800.0), step: int = 10, threads: int | None = None) -> str:
    """The protocol of every column, in one paragraph."""
    parts = []
    names = {c.name for c in table.columns}
    if names & {"t_err", "r_err"}:
        parts.append(f"t_err [%] / r_err [deg/100 m]: KITTI devkit drift over {lengths[0]:g}–{lengths[-1]:g} m "
                     f"segments starting every {step} frames, all segments pooled")
    if "ate" in names:
        parts.append("ATE [m]: RMSE of camera positions")
    if "rpe_trans" in names or "rpe_rot" in names:
        parts.append("RPE: mean over consecutive frame pairs of the relative-pose error (translation [m], "
                     "rotation angle [deg])")
    parts.append(f"all after the {align} alignment, {ALIGN_DESCRIPTIONS[align]}")
    for c in table.columns:
        if c.std_key:
            n = c.name[8:]
            parts.append(f"snippet ATE {n} [m]: SfMLearner protocol, {n}-frame windows, one least-squares scale per "
                         "window, mean ± population std (independent of the alignment)")
    if names & {"lost", "fallback"}:
        parts.append("lost: frames the front end could not measure (pose held); fallback: frames posed by a "
                     "fallback instead of the main geometry (hybrid: PnP, then PoseNet)")
    if "fps" in names:
        parts.append("fps: frames per second of front end + back end" +
                     (f" with {threads} thread(s)" if threads else ""))
    labels = {m for _, rows in table.blocks for m, _, _ in rows}
    methods = {m.split("+")[0] for m in labels}
    for name, what in METHOD_NOTES.items():
        if name in methods:
            parts.append(what)
    back_ends = {m.split("+", 1)[1] for m in labels if "+" in m}
    for name, what in BACKEND_NOTES.items():
        if name in back_ends:
            parts.append(what)
    text = "; ".join(parts) + ". Best value per sequence in bold."
    if len(table.sequences) > 1:
        partial = [f"{c.head} over {', '.join(table.mean_over[c.name])}" for c in table.columns
                   if table.mean_over[c.name] and len(table.mean_over[c.name]) < len(table.sequences)]
        text += (" mean: per method, the mean over the sequences" + (f" ({'; '.join(partial)})" if partial else "")
                 + "; n/a where the method lacks a value on one of them" +
                 (", snippet ATE as the mean of the per-sequence means" if any(c.std_key for c in table.columns)
                  else "") + ".")
    return text + " n/a: not computed (the reason is in results.csv)."


def _label(method: str, status: str) -> str:
    return method if status == "ok" else f"{method} ({status})"


def _md(table: Table, note: str) -> str:
    heads = ["sequence", "method"] + [f"{c.head} [{c.unit}]" for c in table.columns]
    out = ["| " + " | ".join(heads) + " |", "|" + "---|" * 2 + "---:|" * len(table.columns)]
    for name, rows in table.blocks:
        for k, (m, status, vals) in enumerate(rows):
            cells = []
            for c in table.columns:
                t = _cell(vals, c, name != "mean")
                cells.append(f"**{t}**" if m in table.best.get((name, c.name), ()) else t)
            out.append(f"| {name if k == 0 else ''} | {_label(m, status)} | " + " | ".join(cells) + " |")
    return "\n".join(out) + f"\n\n{note}\n"


def _tex(s: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#"),
                 ("±", r"$\pm$"), ("–", "--")):
        s = s.replace(a, b)
    return s


def _latex(table: Table, note: str) -> str:
    heads = ["sequence", "method"] + [f"{c.head} [{c.unit}]" for c in table.columns]
    out = ["% vo-eval --table latex; needs \\usepackage{booktabs}", r"\begin{table}[t]", r"\centering",
           r"\begin{tabular}{ll" + "r" * len(table.columns) + "}", r"\toprule",
           " & ".join(_tex(h) for h in heads) + r" \\", r"\midrule"]
    for b, (name, rows) in enumerate(table.blocks):
        if b:
            out.append(r"\midrule")
        for k, (m, status, vals) in enumerate(rows):
            cells = []
            for c in table.columns:
                t = _tex(_cell(vals, c, name != "mean"))
                cells.append(f"\\textbf{{{t}}}" if m in table.best.get((name, c.name), ()) else t)
            out.append(" & ".join([_tex(name) if k == 0 else "", _tex(_label(m, status))] + cells) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", f"\\caption{{{_tex(note)}}}", r"\end{table}"]
    return "\n".join(out) + "\n"


def _csv(table: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    heads = ["sequence", "method", "status"]
    for c in table.columns:
        heads += [f"{c.head} [{c.unit}]"] + ([f"{c.head} std [{c.unit}]"] if c.std_key else [])
    w.writerow(heads)
    for name, rows in table.blocks:
        for m, status, vals in rows:
            cells = []
            for c in table.columns:
                for k in [c.key] + ([c.std_key] if c.std_key else []):
                    v = _round(vals.get(k), c.decimals)
                    cells.append("" if v is None else f"{v:.{c.decimals}f}")
            w.writerow([name, m, status] + cells)
    return buf.getvalue()


def render_table(records: list[TableRecord], fmt: str, columns: list[Column], align: str,
                 lengths=(100.0, 800.0), step: int = 10, threads: int | None = None) -> str:
    """The table of ``records`` as Markdown, LaTeX or CSV."""
    if fmt not in TABLE_FORMATS:
        raise InputError(f"unknown table format {fmt!r}", f"choose one of {', '.join(TABLE_FORMATS)}")
    if not records:
        raise InputError("nothing to tabulate", "evaluate at least one method on one sequence")
    table = build_table(records, columns)
    if fmt == "csv":
        return _csv(table)
    note = footnote(table, align, lengths, step, threads)
    return _md(table, note) if fmt == "md" else _latex(table, note)
