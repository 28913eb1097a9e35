"""A sweep's report.html: where runs fail.

- success (the run completed, no collision, tracked, no QP failure) over each pair of axes,
  one heatmap per implementation and allocation, each cell with the number of runs behind it;
- with both allocations, the share of otherwise equal runs where min-norm collides and QP does
  not, over each pair of axes;
- the distributions of the report's metrics per allocation;
- the worst runs, with their logs and the command that reruns one alone.

Sampled fields count as axes, their values in equal bins. Figures are PNG files next to the
page (figures/), drawn with matplotlib's Agg canvas.
"""

from __future__ import annotations

import itertools
import os
import shlex
from datetime import datetime
from html import escape
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from cabletrans_cli import __version__
from cabletrans_cli.report.metrics import BY_KEY
from cabletrans_cli.sweep.store import Store

SAMPLE_BINS = 5
DISTRIBUTION_METRICS = ("error_rms_settled_cm", "min_distance_m", "load_share_max_pct", "cable_angle_settled_deg",
                        "collision_time_s", "qp_failures")
WORST = 16  # rows of the worst runs' table, shared among the implementations and allocations


def group_label(row) -> str:
    return f"{str(row['allocation']).replace('_', '-')} ({row['implementation']})"


def axis_frame(table: pd.DataFrame, meta: dict) -> tuple[pd.DataFrame, list[str]]:
    """The table with one column per axis (sampled fields binned) and the axes that vary."""
    frame = table.copy()
    axes = [a for a, values in meta.get("axes", {}).items() if len(values) > 1]
    for field in meta.get("sampled", []):
        values = pd.to_numeric(frame[field], errors="coerce")
        if values.notna().all() and values.nunique() > SAMPLE_BINS:
            frame[field] = pd.cut(values, SAMPLE_BINS).map(lambda b: f"{b.left:.3g}..{b.right:.3g}")
        axes.append(field)
    return frame, axes


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per implementation and allocation: runs, successes and each way of failing."""
    if table.empty:
        return pd.DataFrame()
    frame = table.assign(group=table.apply(group_label, axis=1))
    ran = ~frame["status"].isin(["error", "timeout", "crashed"])
    rows = []
    for group, runs in frame.groupby("group", sort=False):
        r = ran[runs.index]
        rows.append({
            "runs": len(runs),
            "success": int(runs["success"].fillna(False).astype(bool).sum()),
            "collided": int(runs["collided"].fillna(False).astype(bool).sum()),
            "untracked": int((r & ~runs["tracked"].fillna(False).astype(bool)).sum()),
            "QP failed": int(runs["qp_failed"].fillna(False).astype(bool).sum()),
            "stopped": int((r & (runs["status"] != "completed")).sum()),
            "errors": int((~r).sum()),
            "group": group,
        })
    out = pd.DataFrame(rows).set_index("group")
    out.insert(2, "rate", out["success"] / out["runs"])
    return out


def _ordered(values) -> list:
    try:
        return sorted(set(values), key=lambda v: float(str(v).split("..")[0]))
    except ValueError:
        return sorted(set(values), key=str)


def _heat(ax, rates: np.ndarray, counts: np.ndarray, xs: list, ys: list, xlabel: str, ylabel: str, title: str,
          cmap: str) -> object:
    image = ax.imshow(np.ma.masked_invalid(rates), origin="lower", vmin=0.0, vmax=1.0, cmap=cmap, aspect="auto")
    for (i, j), n in np.ndenumerate(counts):
        if n:
            r, g, b, _ = image.cmap(image.norm(rates[i, j]))
            ax.text(j, i, f"{rates[i, j]:.0%}\n({n})", ha="center", va="center", fontsize=7,
                    color="black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white")
    ax.set_xticks(range(len(xs)), [f"{x:g}" if isinstance(x, float) else str(x) for x in xs], fontsize=7, rotation=30)
    ax.set_yticks(range(len(ys)), [f"{y:g}" if isinstance(y, float) else str(y) for y in ys], fontsize=7)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.set_title(title, fontsize=9)
    return image


def _grid(frame: pd.DataFrame, x: str, y: str | None, value: str) -> tuple[np.ndarray, np.ndarray, list, list]:
    xs = _ordered(frame[x])
    ys = _ordered(frame[y]) if y is not None else [""]
    rates = np.full((len(ys), len(xs)), np.nan)
    counts = np.zeros((len(ys), len(xs)), dtype=int)
    for (i, yv), (j, xv) in itertools.product(enumerate(ys), enumerate(xs)):
        cell = frame[(frame[x] == xv) & ((frame[y] == yv) if y is not None else True)]
        if len(cell):
            counts[i, j] = len(cell)
            rates[i, j] = cell[value].astype(float).mean()
    return rates, counts, xs, ys


def _pairs(axes: list[str]) -> list[tuple[str, str | None]]:
    if len(axes) == 1:
        return [(axes[0], None)]
    return list(itertools.combinations(axes, 2))


def success_figure(frame: pd.DataFrame, x: str, y: str | None) -> Figure:
    groups = list(dict.fromkeys(frame["group"]))
    fig = Figure(figsize=(3.6 * len(groups) + 0.8, 3.2 if y is not None else 1.9), layout="constrained")
    axes = fig.subplots(1, len(groups), squeeze=False)[0]
    image = None
    for ax, group in zip(axes, groups):
        rates, counts, xs, ys = _grid(frame[frame["group"] == group].assign(ok=lambda f: f["success"].fillna(False)),
                                      x, y, "ok")
        image = _heat(ax, rates, counts, xs, ys, x, y or "", group, "RdYlGn")
    fig.colorbar(image, ax=list(axes), label="success rate", shrink=0.9)
    return fig


def contrast(table: pd.DataFrame) -> pd.DataFrame | None:
    """Runs that differ only in their allocation, side by side: one row per min-norm run with
    a QP twin, `contrast` True where min-norm collides and QP does not."""
    params = [c for c in table.columns if c in _param_columns(table)]
    if not {"min_norm", "qp"} <= set(table["allocation"]):
        return None
    keys = [c for c in params if c != "allocation"]
    a = table[table["allocation"] == "min_norm"]
    b = table[table["allocation"] == "qp"]
    both = a.merge(b, on=keys, suffixes=("_mn", "_qp"))
    if both.empty:
        return None
    both["contrast"] = both["collided_mn"].fillna(False).astype(bool) & ~both["collided_qp"].fillna(True).astype(bool)
    return both


def _param_columns(table: pd.DataFrame) -> list[str]:
    """The parameter columns: everything between the key and the status."""
    columns = list(table.columns)
    return columns[columns.index("key") + 1:columns.index("status")]


def contrast_figure(both: pd.DataFrame, pairs: list[tuple[str, str | None]]) -> Figure:
    fig = Figure(figsize=(max(5.5, 3.7 * len(pairs) + 0.8), 3.4), layout="constrained")
    axes = fig.subplots(1, len(pairs), squeeze=False)[0]
    image = None
    for ax, (x, y) in zip(axes, pairs):
        rates, counts, xs, ys = _grid(both, x, y, "contrast")
        image = _heat(ax, rates, counts, xs, ys, x, y or "", f"{x} x {y}" if y else x, "Reds")
    fig.colorbar(image, ax=list(axes), label="share: min-norm collides, QP does not", shrink=0.9)
    fig.suptitle("Where min-norm collides and QP does not (pairs of runs per cell)", fontsize=10)
    return fig


def distribution_figure(frame: pd.DataFrame) -> Figure | None:
    metrics = [m for m in DISTRIBUTION_METRICS if m in frame and pd.to_numeric(frame[m], errors="coerce").notna().any()]
    if not metrics:
        return None
    groups = list(dict.fromkeys(frame["group"]))
    fig = Figure(figsize=(3.2 * min(3, len(metrics)), 2.8 * ((len(metrics) + 2) // 3)), layout="constrained")
    axes = fig.subplots((len(metrics) + 2) // 3, min(3, len(metrics)), squeeze=False).ravel()
    for ax, key in zip(axes, metrics):
        data = [pd.to_numeric(frame.loc[frame["group"] == g, key], errors="coerce").dropna().to_numpy() for g in groups]
        ax.boxplot([d if len(d) else [np.nan] for d in data])
        ax.set_xticks(range(1, len(groups) + 1), groups)
        metric = BY_KEY[key]
        ax.set_title(f"{metric.label} ({metric.unit})" if metric.unit else metric.label, fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes[len(metrics):]:
        ax.set_visible(False)
    return fig


def worst(table: pd.DataFrame, n: int = WORST) -> pd.DataFrame:
    """The runs that went worst: errors, then runs that did not complete, collided, failed a QP
    or lost track; within each the closest approach first."""
    frame = table.copy()
    errors = frame["status"].isin(["error", "timeout", "crashed"])
    rank = np.select(
        [errors, frame["status"] != "completed", frame["collided"].fillna(False).astype(bool),
         frame["qp_failed"].fillna(False).astype(bool), ~frame["tracked"].fillna(False).astype(bool)],
        [0, 1, 2, 3, 4], 5)
    frame = frame.assign(_rank=rank, _d=pd.to_numeric(frame["min_distance_m"], errors="coerce").fillna(np.inf))
    frame = frame[frame["_rank"] < 5].sort_values(["_rank", "_d"], kind="stable")
    return frame.drop(columns=["_rank", "_d"]).head(n)


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _value(v) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "n/a"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_sweep_report(store: Store, out_dir: str | os.PathLike | None = None) -> Path:
    """report.html (and its figures) for the folder's table, in out_dir (default the folder)."""
    meta = store.meta()
    table = store.table(meta)
    out = Path(out_dir) if out_dir is not None else store.folder
    figures: list[tuple[str, str]] = []  # (file relative to the page, caption)
    parts: list[str] = []
    if not table.empty:
        frame, axes = axis_frame(table, meta)
        frame["group"] = frame.apply(group_label, axis=1)
        pairs = _pairs(axes)
        for k, (x, y) in enumerate(pairs):
            path = _save(success_figure(frame, x, y), out / "figures" / f"success-{k + 1}.png")
            figures.append((path, f"Success rate over {x}" + (f" and {y}" if y else "") +
                            " (other axes pooled); runs per cell in brackets."))
        both = contrast(frame)
        if both is not None and pairs:
            path = _save(contrast_figure(both, pairs), out / "figures" / "min-norm-vs-qp.png")
            figures.append((path, "Share of runs (equal but for their allocation) where min-norm collides and QP "
                                  "does not; pairs of runs per cell in brackets."))
        fig = distribution_figure(frame)
        if fig is not None:
            path = _save(fig, out / "figures" / "distributions.png")
            figures.append((path, "The report's metrics per allocation (box: quartiles; whiskers: 1.5 IQR)."))
    parts.append(_summary_html(table, meta))
    for path, caption in figures:
        rel = os.path.relpath(path, out)
        parts.append(f'<figure><img src="{escape(rel)}" alt="{escape(caption)}"><figcaption>{escape(caption)}</figcaption></figure>')
    if not table.empty:
        parts.append(_worst_html(table, store.folder, out))
    html = _PAGE.format(name=escape(meta.get("name", "sweep")), version=__version__,
                        when=datetime.now().strftime("%Y-%m-%d %H:%M"), body="\n".join(parts))
    path = out / "report.html"
    path.write_text(html, encoding="utf-8")
    return path


def _summary_html(table: pd.DataFrame, meta: dict) -> str:
    lines = [f"<p>{len(table)} of {len(meta.get('keys', []))} runs have a result. Base spec "
             f"<code>{escape(str(meta.get('base_spec')))}</code>, sweep file <code>{escape(str(meta.get('sweep_file')))}</code>. "
             f"Success: the run completed, no collision, tracked (RMS tracking error after settling below "
             f"{meta.get('tracked_below_cm', 5.0):g} cm) and no QP failure.</p>"]
    s = summary(table)
    if not s.empty:
        head = "".join(f"<th>{escape(c)}</th>" for c in ["", *s.columns])
        rows = "".join(
            "<tr><td>" + escape(g) + "</td>" + "".join(
                f'<td class="num">{v:.0%}</td>' if c == "rate" else f'<td class="num">{int(v)}</td>'
                for c, v in r.items()) + "</tr>"
            for g, r in s.iterrows())
        lines.append(f"<table><tr>{head}</tr>{rows}</table>")
    return "\n".join(lines)


def _worst_html(table: pd.DataFrame, folder: Path, out: Path) -> str:
    # the worst of each implementation and allocation: one that fails everywhere must not hide the other
    groups = table.groupby(table.apply(group_label, axis=1), sort=False)
    rows = pd.concat([worst(runs, max(3, WORST // groups.ngroups)) for _, runs in groups])
    if rows.empty:
        return "<h2>Worst runs</h2><p>Every run succeeded.</p>"
    params = _param_columns(table)
    head = "".join(f"<th>{escape(c)}</th>" for c in ["run", *params, "status", "min distance (m)",
                                                      "settled error RMS (cm)", "log", "rerun alone"])
    body = []
    for _, r in rows.iterrows():
        status = r["status"] + (f": {r['error']}" if r.get("error") else "")
        flags = [w for w, on in (("collided", r["collided"]), ("QP failed", r["qp_failed"]),
                                 ("not tracked", r["tracked"] is False or r["tracked"] == 0)) if on is True or on == 1]
        if flags:
            status += " (" + ", ".join(flags) + ")"
        log = r.get("log")
        link = f'<a href="{escape(os.path.relpath(log, out))}">{escape(Path(log).name)}</a>' if isinstance(log, str) and log else "not kept"
        command = shlex.join(["cabletrans", "sim", str(r["spec"])])
        cells = [str(r["run"]), *(_value(r[p]) for p in params), status, _value(r["min_distance_m"]),
                 _value(r["error_rms_settled_cm"])]
        body.append("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in cells) + f"<td>{link}</td><td><code>{escape(command)}</code></td></tr>")
    return f"<h2>Worst runs</h2><table><tr>{head}</tr>{''.join(body)}</table>"


_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>sweep {name}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1300px; padding: 0 1em; color: #222; }}
table {{ border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.88em; }}
th, td {{ border-bottom: 1px solid #ddd; padding: 0.25em 0.6em; text-align: left; }}
td.num {{ text-align: right; font-variant-numeric: tabular-nums; }}
figure img {{ max-width: 100%; border: 1px solid #eee; }}
figcaption {{ color: #555; font-size: 0.9em; }}
code {{ font-size: 0.9em; }}
</style></head><body>
<h1>Sweep {name}</h1>
<p style="color:#666">cabletrans {version}, {when}; definitions of the metrics in docs/report.md, of the sweep in docs/sweep.md</p>
{body}
</body></html>
"""
