"""The metrics as tables: terminal (rich), Markdown, CSV and JSON."""

from __future__ import annotations

import csv
import io
import json
import math

from rich.table import Table

from cabletrans_cli.report.metrics import METRICS, ROBOT_COLUMNS, Metric, NotAvailable, available, bad, format_value


def _unit(metric: Metric) -> str:
    return f" ({metric.unit})" if metric.unit else ""


# shown only when a run has them: a spec's sensing section, a rigid payload
OPTIONAL_GROUPS = ("attitude", "sensing")


def comparison_rows(report) -> list[tuple[Metric, list[str], list[bool]]]:
    """(metric, formatted value per run, warning flag per run), one row per metric; a group of
    OPTIONAL_GROUPS that no run has is left out."""
    rows = []
    for metric in METRICS:
        values = [m[metric.key] for m in report.metrics]
        if metric.group in OPTIONAL_GROUPS and not any(available(v) for v in values):
            continue
        cells = [format_value(metric, v) for v in values]
        flags = [bad(metric.key, v, run) for v, run in zip(values, report.runs)]
        rows.append((metric, cells, flags))
    return rows


TRACKING_LIMIT_CM = 1.0  # settled error at or above this reads as "did not track"


def _fmt(key: str, value) -> str:
    return format_value(next(m for m in METRICS if m.key == key), value)


def glance(report) -> list[tuple[str, list[str], list[bool]]]:
    """The five questions a researcher asks after a run, answered per run in one line each."""
    questions = [
        ("Did it track?", _tracking_answer),
        ("Did robots come too close?", _distance_answer),
        ("Did the QP hold its constraints?", _constraint_answer),
        ("How hard did the motors work?", _effort_answer),
        ("How long did the QP take?", _qp_answer),
    ]
    rows = []
    for question, answer in questions:
        answers = [answer(m, run) for m, run in zip(report.metrics, report.runs)]
        rows.append((question, [a for a, _ in answers], [f for _, f in answers]))
    return rows


def _tracking_answer(m: dict, run) -> tuple[str, bool]:
    what = m["tracked"] if isinstance(m["tracked"], str) else "payload"
    settled = m["error_max_settled_cm"]
    if isinstance(settled, NotAvailable):
        if isinstance(m["error_max_cm"], NotAvailable):
            return f"n/a ({m['error_max_cm'].reason})", False
        return f"{what}: max error {_fmt('error_max_cm', m['error_max_cm'])} cm ({settled.reason})", False
    text = (
        f"{what}: settled error max {_fmt('error_max_settled_cm', settled)} cm, "
        f"RMS {_fmt('error_rms_settled_cm', m['error_rms_settled_cm'])} cm"
    )
    return text, settled >= TRACKING_LIMIT_CM


def _distance_answer(m: dict, run) -> tuple[str, bool]:
    if isinstance(m["collisions"], NotAvailable):
        return f"n/a ({m['collisions'].reason})", False
    closest = f"closest {m['min_distance_m']:.3f} m, limit {m['collision_distance_m']:g} m"
    if m["collisions"]:
        return f"yes: {m['collisions']} collision(s), first {m['first_collision']}; {closest}", True
    return f"no: {closest}", False


def _constraint_answer(m: dict, run) -> tuple[str, bool]:
    failures = m["qp_failures"]
    tail = f"; {failures} QP failure(s)" if isinstance(failures, int) and failures else ""
    violation = m["violation_max_mn"]
    if isinstance(violation, NotAvailable):
        if violation.reason == "auto hyperplanes" and not isinstance(m["separation_min_deg"], NotAvailable):
            return f"auto hyperplanes: cable forces at least {m['separation_min_deg']:.1f} deg apart{tail}", bool(tail)
        return f"n/a ({violation.reason}){tail}", bool(tail)
    # a min-norm run is measured against the same hyperplanes: how far the baseline leaves them
    whose = "" if run.allocation == "qp" else f" ({run.allocation_label} forces)"
    if bad("violation_max_mn", violation, run):
        share = m["violation_share_pct"]
        return f"no{whose}: outside by up to {violation:.3f} mN in {share:.1f} % of samples{tail}", True
    return f"held{whose}: max {_fmt('violation_max_mn', violation)} mN{tail}", bool(tail)


def _effort_answer(m: dict, run) -> tuple[str, bool]:
    if isinstance(m["thrust_peak_n"], NotAvailable):
        return f"n/a ({m['thrust_peak_n'].reason})", False
    return (
        f"peak thrust {m['thrust_peak_n']:.3f} N of {m['thrust_limit_n']:.3f} N, "
        f"a motor saturated {m['saturation_pct']:.1f} % of the time",
        False,
    )


def _qp_answer(m: dict, run) -> tuple[str, bool]:
    if isinstance(m["qp_solve_median_us"], NotAvailable):
        return f"n/a ({m['qp_solve_median_us'].reason})", False
    return (
        f"median {m['qp_solve_median_us']:.1f} us, p99 {m['qp_solve_p99_us']:.1f} us, "
        f"max {m['qp_solve_max_us']:.1f} us",
        False,
    )


def rich_table(report) -> Table:
    table = Table(title=None, show_lines=False, pad_edge=False, header_style="bold")
    table.add_column("metric")
    for run in report.runs:
        table.add_column(run.label, justify="right", overflow="fold")
    rows = comparison_rows(report)
    for k, (metric, cells, flags) in enumerate(rows):
        shown = [f"[red]{c}[/]" if f else c for c, f in zip(cells, flags)]
        last_of_group = k + 1 == len(rows) or rows[k + 1][0].group != metric.group
        table.add_row(metric.label + _unit(metric), *shown, end_section=last_of_group)
    return table


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def markdown(report) -> str:
    lines = ["# cabletrans report", ""]
    lines.append(f"Settling time {report.settle:g} s. Metric definitions: docs/report.md.")
    lines.append("")
    lines += ["## Runs", "", "| run | log | spec | allocation | robots | notes |", "| --- | --- | --- | --- | --- | --- |"]
    for run in report.runs:
        notes = "; ".join([run.scope] * (run.scope is not None) + run.notes) or "-"
        lines.append(
            f"| {_md_cell(run.label)} | {_md_cell(run.path)} | {_md_cell(run.name)} "
            f"| {_md_cell(run.allocation_label)} | {len(run.robots)} | {_md_cell(notes)} |"
        )
    lines += ["", "## At a glance", ""]
    lines.append("| question | " + " | ".join(_md_cell(r.label) for r in report.runs) + " |")
    lines.append("| --- |" + " --- |" * len(report.runs))
    for question, answers, flags in glance(report):
        shown = [f"**{a}**" if f else a for a, f in zip(answers, flags)]
        lines.append(f"| {question} | " + " | ".join(_md_cell(a) for a in shown) + " |")
    lines += ["", "## Metrics", ""]
    lines.append("| metric | " + " | ".join(_md_cell(r.label) for r in report.runs) + " |")
    lines.append("| --- |" + " ---: |" * len(report.runs))
    for metric, cells, flags in comparison_rows(report):
        shown = [f"**{c}**" if f else c for c, f in zip(cells, flags)]
        lines.append(f"| {metric.label}{_unit(metric)} | " + " | ".join(_md_cell(c) for c in shown) + " |")
    lines.append("")
    lines.append("Bold: a warning sign (collision, violated hyperplane, QP failure, run not completed).")
    for run, table in zip(report.runs, report.robot_tables):
        lines += ["", f"## Per robot: {run.label}", ""]
        lines.append("| robot | " + " | ".join(f"{c.label}{_unit(c)}" for c in ROBOT_COLUMNS) + " |")
        lines.append("| --- |" + " ---: |" * len(ROBOT_COLUMNS))
        for robot, row in table.iterrows():
            cells = [format_value(c, row[c.key]) for c in ROBOT_COLUMNS]
            lines.append(f"| {_md_cell(robot)} | " + " | ".join(cells) + " |")
    if report.plots:
        lines += ["", "## Figures", ""]
        lines += [f"![{name}]({path.name})" for name, path in report.plots.items()]
    return "\n".join(lines) + "\n"


def _plain(value):
    """JSON/CSV form of a metric value: numbers and strings as they are, n/a as None."""
    if isinstance(value, NotAvailable) or value is None:
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def csv_text(report) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["run", "log", "allocation", "truncated", "damaged", *(m.key for m in METRICS)])
    for run, metrics in zip(report.runs, report.metrics):
        values = [_plain(metrics[m.key]) for m in METRICS]
        writer.writerow(
            [run.label, str(run.path), run.allocation, run.truncated, run.damaged,
             *("" if v is None else v for v in values)]
        )
    return buffer.getvalue()


def json_text(report) -> str:
    data = {
        "settle_s": report.settle,
        "definitions": {m.key: {"label": m.label, "unit": m.unit, "means": m.means} for m in METRICS},
        "runs": [],
    }
    for run, metrics, table in zip(report.runs, report.metrics, report.robot_tables):
        data["runs"].append(
            {
                "label": run.label,
                "log": str(run.path),
                "spec": run.name,
                "allocation": run.allocation,
                "robots": run.robots,
                "truncated": run.truncated,
                "damaged": run.damaged,
                "window_s": [run.window[0], run.window[1] if run.window[1] != float("inf") else None],
                "notes": run.notes,
                "metrics": {k: _plain(v) for k, v in metrics.items()},
                "not_available": {k: v.reason for k, v in metrics.items() if isinstance(v, NotAvailable)},
                "per_robot": {
                    str(robot): {c.key: _plain(row[c.key]) for c in ROBOT_COLUMNS} for robot, row in table.iterrows()
                },
            }
        )
    return json.dumps(data, indent=2, allow_nan=False) + "\n"
