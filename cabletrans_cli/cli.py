"""The `cabletrans` command line: parse, call one function, print, set the exit code."""

from __future__ import annotations

import re
import sys
import time
from datetime import datetime
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from cabletrans_cli.config.types import AllocationMethod, Implementation
from cabletrans_cli.errors import InputError
from cabletrans_cli.outcome import Outcome

app = typer.Typer(
    help="Simulate, fly and compare cable-suspended payload transport with teams of Crazyflies.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console()
err = Console(stderr=True)
_debug = False


# the allocations as the command line spells them (min-norm, qp)
AllocationChoice = Enum("AllocationChoice", {m.name: m.label for m in AllocationMethod}, type=str)


@app.callback()
def main(debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False):
    global _debug
    _debug = debug


def _fail(message: str, code: int) -> None:
    # escape: paths and names are user text, not markup; soft_wrap: the sentence stays on one line
    err.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def _guard(func):
    """Run a command body: bad input -> one sentence and exit 2; surprises -> exit 1."""
    try:
        return func()
    except (typer.Exit, typer.Abort):
        raise
    except InputError as exc:
        if _debug:
            raise
        _fail(str(exc), 2)
    except Exception as exc:  # a bug or an environment problem: say so briefly
        if _debug:
            raise
        _fail(f"{type(exc).__name__}: {exc} (run with --debug for the traceback)", 1)


@app.command()
def validate(spec: Annotated[Path, typer.Argument(help="Experiment spec or sweep file (YAML).")]):
    """Check an experiment spec (or a sweep file and every run it makes) and print what it describes."""

    def run():
        from cabletrans_cli.inputs import Target, load_config
        from cabletrans_cli.sweep import is_sweep_file

        if is_sweep_file(spec):
            _validate_sweep(spec)
            return
        config = load_config(spec, Target.validate)
        payload = "no payload" if config.payload is None else (
            f"{'rigid ' if config.has_rigid_payload else ''}payload {config.payload.mass * 1000:g} g")
        out.print(
            f"[green]ok[/] {escape(str(spec))}: '{escape(config.name)}', {len(config.robots)} robot(s), {payload}, "
            f"{config.duration:g} s, reference {config.reference.type}, allocation {config.controller.allocation.value}",
            highlight=False,
            soft_wrap=True,
        )

    _guard(run)


def _validate_sweep(path: Path) -> None:
    from cabletrans_cli.sweep import make_plan

    plan = make_plan(path)
    axes = ", ".join(f"{a} ({len(v)})" for a, v in plan.axes.items()) or "no grid"
    if plan.sampled:
        axes += f", {plan.sweep.samples.count} samples of {', '.join(plan.sampled)}"
    if plan.sweep.seeds is not None:
        axes += f", {len(plan.sweep.seeds)} noise seeds"
    out.print(
        f"[green]ok[/] {escape(str(path))}: sweep '{escape(plan.name)}' of {len(plan.runs)} runs over {escape(axes)}; "
        f"{escape(' and '.join(dict.fromkeys(str(r.params['implementation']) for r in plan.runs)))} with "
        f"{escape(' and '.join(dict.fromkeys(AllocationMethod(r.params['allocation']).label for r in plan.runs)))}, "
        f"base spec {escape(str(plan.base_path))}",
        highlight=False,
        soft_wrap=True,
    )


@app.command()
def sim(
    spec: Annotated[Path, typer.Argument(help="Experiment spec (YAML).")],
    out_path: Annotated[
        Optional[Path], typer.Option("--out", help="MCAP log to write \\[default: logs/NAME-ALLOCATION-TIME.mcap].")
    ] = None,
    duration: Annotated[
        Optional[float], typer.Option("--duration", help="Override the spec's duration (s).", min=0.0)
    ] = None,
    allocation: Annotated[
        Optional[AllocationChoice], typer.Option("--allocation", help="Override the cable-force allocation.")
    ] = None,
    implementation: Annotated[
        Optional[Implementation],
        typer.Option("--implementation", help="Run the Python controller or the C firmware's."),
    ] = None,
    compare: Annotated[
        bool,
        typer.Option(
            "--compare",
            help="Run the spec with min-norm and then with QP allocation; write both logs and their "
            "comparison report. Logs go to logs/ under the default names, the report to reports/NAME-TIME/; "
            "with --out X.mcap they are X-min_norm.mcap, X-qp.mcap and X-report/.",
        ),
    ] = False,
):
    """Simulate an experiment (software in the loop) and write its MCAP log."""

    def run():
        from cabletrans_cli.inputs import load_config
        from cabletrans_cli.sim import run_length, simulate

        if compare:
            if allocation is not None:
                raise InputError("--compare runs both allocations (min-norm and qp); leave out --allocation.")
            _compare(spec, out_path, duration, implementation)
        config = load_config(
            spec,
            duration=duration,
            allocation=AllocationMethod.parse(allocation.value) if allocation else None,
            implementation=implementation,
        )
        log_path = out_path or default_log_path(config)
        result = simulate(config, log_path, progress=_progress_bar(run_length(config)))
        _print_summary(config, result)
        raise typer.Exit(result.status.exit_code)

    from cabletrans_cli.stops import stops

    with stops(then_exit=True):  # a Ctrl-C or SIGTERM after the first waits for the summary
        _guard(run)


def _compare(spec: Path, out_path: Path | None, duration: float | None, implementation: Implementation | None) -> None:
    """sim --compare: min-norm run, QP run, comparison report; exits with the worse run's code."""
    from cabletrans_cli.inputs import load_config
    from cabletrans_cli.report import make_report
    from cabletrans_cli.sim import run_length, simulate

    # both checked before either runs
    configs = [
        load_config(spec, duration=duration, allocation=a, implementation=implementation)
        for a in (AllocationMethod.min_norm, AllocationMethod.qp)
    ]
    if out_path is not None:
        stem = out_path.stem if out_path.suffix == ".mcap" else out_path.name
        paths = [out_path.with_name(f"{stem}-{c.controller.allocation.value}.mcap") for c in configs]
        report_dir = out_path.with_name(f"{stem}-report")
    else:
        paths = [default_log_path(c) for c in configs]
        report_dir = default_report_dir(configs[0].name)
    codes = []
    for config, path in zip(configs, paths):
        result = simulate(config, path, progress=_progress_bar(run_length(config)))
        colour = "green" if result.status is Outcome.completed else "red"
        out.print(
            f"{config.controller.allocation.label:<9} [{colour}]{result.status.value}[/], "
            f"{result.sim_time:.2f} s simulated in {result.wall_time:.2f} s "
            f"({result.real_time_factor:.1f}x real time), log {escape(str(path))}",
            highlight=False,
            soft_wrap=True,
        )
        codes.append(result.status.exit_code)
        if result.status in (Outcome.interrupted, Outcome.terminated):
            raise typer.Exit(result.status.exit_code)
    out.print()
    _print_report(make_report(paths, report_dir))
    raise typer.Exit(max(codes))


@app.command()
def report(
    logs: Annotated[list[Path], typer.Argument(help="MCAP logs; several are compared side by side. Or one sweep's folder.")],
    out_dir: Annotated[
        Optional[Path],
        typer.Option(
            "--out",
            help="Folder for report.html, report.md, metrics.csv, metrics.json and the figures "
            "\\[default: reports/NAME-TIME/, NAME from the first log's spec].",
        ),
    ] = None,
    settle: Annotated[
        float,
        typer.Option("--settle", help="Settling time (s): the 'settled' metrics use the samples from here on.", min=0.0),
    ] = 5.0,
):
    """Metrics, comparison table, figures and an HTML page from one or more run logs, or a sweep's report from its folder."""

    def run():
        from cabletrans_cli.report import analyse, write_report
        from cabletrans_cli.sweep import is_sweep_folder

        if len(logs) == 1 and is_sweep_folder(logs[0]):
            from cabletrans_cli.sweep.report import write_sweep_report
            from cabletrans_cli.sweep.store import Store

            store = Store(logs[0])
            html = write_sweep_report(store, out_dir)
            _print_sweep_summary(store.table())
            out.print(f"report   {html}", highlight=False, soft_wrap=True, markup=False)
            return
        if any(Path(p).is_dir() for p in logs):
            folder = next(p for p in logs if Path(p).is_dir())
            raise InputError(f"{folder}: a folder is read as a sweep's, alone, and this one has no sweep.json.")
        analysis = analyse(logs, settle)
        _print_report(write_report(analysis, out_dir or default_report_dir(analysis.runs[0].name)))

    _guard(run)


@app.command()
def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="Sweep file (YAML, docs/sweep.md).")],
    out_dir: Annotated[
        Optional[Path],
        typer.Option("--out", help="The sweep's folder \\[default: sweeps/NAME/]; running the sweep again there resumes it."),
    ] = None,
    workers: Annotated[
        Optional[int], typer.Option("--workers", help="Local worker processes \\[default: one per core].", min=1)
    ] = None,
    cluster: Annotated[
        Optional[str],
        typer.Option("--cluster", help="Run on a Dask distributed scheduler, e.g. tcp://HOST:8786 (pip install 'cabletrans\\[cluster]')."),
    ] = None,
    retry: Annotated[
        bool, typer.Option("--retry", help="Run again the runs that raised, timed out or crashed before.")
    ] = False,
):
    """Run a parameter study or Monte Carlo: every run of the sweep file, on all local cores or a Dask cluster.

    The folder gets runs.parquet and runs.csv (every run's parameters, status and the report's metrics), the runs' specs and logs, and report.html (where runs fail). A run that raises or outlives the time limit is recorded and the sweep goes on; Ctrl-C stops it (exit 130) with every finished run kept, and running it again runs only what is missing. Exit codes: 0 every run has its result, 1 some run raised, timed out or crashed, 2 bad input, 130 Ctrl-C, 143 SIGTERM.
    """

    def run():
        from cabletrans_cli.sweep import folder_for, make_plan, run_plan
        from cabletrans_cli.sweep.store import Store

        if cluster is not None and workers is not None:
            raise InputError("--workers is for the local executor; a Dask cluster has its own workers (leave out one of them).")
        plan = make_plan(sweep_file)
        folder = out_dir or folder_for(plan)
        if cluster is not None:
            from cabletrans_cli.sweep.cluster import DaskExecutor

            executor = DaskExecutor(cluster)
        else:
            from cabletrans_cli.sweep.local import LocalExecutor

            executor = LocalExecutor(workers)
        def opened(r) -> None:
            if r.base_changed:
                err.print(f"[yellow]warning:[/] the base spec {escape(str(plan.base_path))} changed since this folder's "
                          f"last sweep; its runs are new runs" + (f" and {r.set_aside} earlier results are set aside "
                          "(kept in runs.jsonl, left out of the table)" if r.set_aside else ""),
                          highlight=False, soft_wrap=True)
            elif r.set_aside:
                err.print(f"[yellow]note:[/] {r.set_aside} earlier results of {escape(str(folder))} are no run of this "
                          "sweep file; set aside (kept in runs.jsonl, left out of the table)", highlight=False, soft_wrap=True)

        bar = _SweepProgress()
        try:
            result = run_plan(plan, folder, executor, progress=bar.update, retry=retry, opened=opened)
        finally:
            bar.stop()
        r = result.resume
        out.print(
            f"sweep '{escape(plan.name)}': {len(plan.runs)} runs, {len(r.done)} already done, {result.ran} run now "
            f"on {escape(executor.name)}" + (f", [red]{result.missing} missing (interrupted)[/]" if result.missing else ""),
            highlight=False, soft_wrap=True,
        )
        _print_sweep_summary(result.table)
        store = Store(folder)
        out.print(f"table    {store.path('runs.parquet')}, {store.path('runs.csv')}", highlight=False, soft_wrap=True, markup=False)
        if result.report is not None:
            out.print(f"report   {result.report}", highlight=False, soft_wrap=True, markup=False)
        if result.stopped is not None:
            raise typer.Exit(result.stopped.exit_code)
        failed = result.table["status"].isin(["error", "timeout", "crashed"]).any() if len(result.table) else False
        raise typer.Exit(1 if failed else 0)

    _guard(run)


class _SweepProgress:
    """The sweep's bar: runs done of all, runs per minute, time left."""

    def __init__(self):
        from rich.progress import MofNCompleteColumn, ProgressColumn
        from rich.text import Text

        class Rate(ProgressColumn):
            def render(self, task):
                speed = task.finished_speed or task.speed
                return Text(f"{speed * 60:.0f} runs/min" if speed else "-- runs/min")

        self.bar = Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), Rate(), TimeRemainingColumn(),
                            console=err, transient=True)
        self.task = None
        self.started = 0

    def update(self, done: int, total: int) -> None:
        if self.task is None:
            self.bar.start()
            # the runs done before this call are not this call's rate
            self.task = self.bar.add_task("sweep", total=total - done)
            self.started = done
            return
        self.bar.update(self.task, completed=done - self.started)

    def stop(self) -> None:
        self.bar.stop()


def _print_sweep_summary(table) -> None:
    from cabletrans_cli.sweep.report import summary

    s = summary(table)
    if s.empty:
        out.print("no run has a result yet", highlight=False)
        return
    t = Table(box=None, pad_edge=False)
    t.add_column("", no_wrap=True)
    for column in s.columns:
        t.add_column(column, justify="right")
    for group, row in s.iterrows():
        t.add_row(group, *(f"{v:.0%}" if c == "rate" else str(int(v)) for c, v in row.items()))
    out.print(t)


def file_stem(name: str) -> str:
    """A spec name as the start of a file name any file system takes: letters, digits, `_`,
    `.` and `-` (anything else becomes `_`), at most 100 bytes."""
    stem = re.sub(r"[^\w.-]+", "_", name).strip("._") or "run"
    while len(stem.encode()) > 100:
        stem = stem[:-1]
    return stem


def default_report_dir(name: str) -> Path:
    """reports/NAME-TIME/, never an existing folder."""
    stem = f"{file_stem(name)}-{datetime.now():%Y%m%d-%H%M%S}"
    path, k = Path("reports") / stem, 1
    while path.exists():
        k += 1
        path = Path("reports") / f"{stem}-{k}"
    return path


def _print_report(report) -> None:
    from cabletrans_cli.report.tables import rich_table

    for run in report.runs:
        for note in run.notes:
            err.print(f"[yellow]warning:[/] {escape(str(run.path))}: {escape(note)}.", highlight=False, soft_wrap=True)
        if run.scope is not None:
            out.print(f"{run.label}: {run.scope}", highlight=False, soft_wrap=True, markup=False)
    out.print(rich_table(report))
    out.print(f"settled = from {report.settle:g} s on; definitions in docs/report.md", highlight=False)
    out.print(f"report   {report.html_path}", highlight=False, soft_wrap=True, markup=False)


def default_log_path(config, tag: str | None = None) -> Path:
    """logs/NAME-TAG-TIME.mcap (TAG: the allocation, or sitl / flight), never an existing file:
    runs may start within one second."""
    stem = f"{file_stem(config.name)}-{tag or config.controller.allocation.value}-{datetime.now():%Y%m%d-%H%M%S}"
    path, k = Path("logs") / f"{stem}.mcap", 1
    while path.exists():
        k += 1
        path = Path("logs") / f"{stem}-{k}.mcap"
    return path


def _progress_bar(duration: float):
    """A progress callback that shows a bar only once the run has taken a second."""
    state = {"start": time.perf_counter(), "bar": None, "done": False}

    def update(t: float) -> None:
        bar = state["bar"]
        if state["done"]:
            return
        if bar is None:
            if time.perf_counter() - state["start"] < 1.0:
                return
            bar = Progress(
                TextColumn("simulating"),
                BarColumn(),
                TextColumn("{task.completed:.1f}/{task.total:.1f} s"),
                TimeRemainingColumn(),
                console=err,
                transient=True,
            )
            bar.start()
            bar.add_task("sim", total=duration)
            state["bar"] = bar
        bar.update(0, completed=min(t, duration))
        if t >= duration - 1.0 / 50:
            bar.stop()
            state["done"] = True

    return update


def _print_summary(config, result) -> None:
    table = Table(show_header=False, box=None, pad_edge=False)
    colour = "green" if result.status is Outcome.completed else "red"
    table.add_row("status", f"[{colour}]{result.status.value}[/]" + (f" ({escape(result.message)})" if result.message else ""))
    if result.final_payload_error is not None:
        what = "payload" if config.payload is not None else config.robots[0].name
        table.add_row(f"final {what} error", f"{result.final_payload_error * 100:.2f} cm")
        table.add_row(f"RMS {what} error", f"{result.rms_error * 100:.2f} cm")
    if len(config.robots) > 1:
        table.add_row(
            "min robot distance",
            f"{result.min_distance:.3f} m (collision distance {config.collision_distance:g} m)",
        )
        if result.collisions:
            first = result.collisions[0]
            table.add_row(
                "collisions",
                f"[red]{len(result.collisions)}[/], first at {first.time:.2f} s: "
                f"{first.pair[0]}-{first.pair[1]} at {first.distance:.3f} m",
            )
        else:
            table.add_row("collisions", "0")
    if config.controller.allocation is AllocationMethod.qp:
        colour = "red" if result.qp_failures else "green"
        table.add_row("QP fallbacks", f"[{colour}]{result.qp_failures}[/] (infeasible or unconverged solves)")
    if result.slack_events:
        table.add_row("cable slack events", f"[yellow]{result.slack_events}[/]")
    table.add_row(
        "wall time",
        f"{result.wall_time:.2f} s for {result.sim_time:.2f} s simulated "
        f"(real-time factor {result.real_time_factor:.1f}x)",
    )
    out.print(table)
    # outside the table, which would crop a long path to the terminal width
    label_width = max(len(str(label)) for label in table.columns[0].cells) + 2
    out.print(f"{'log':<{label_width}}{result.log_path}", highlight=False, soft_wrap=True, markup=False)


class SitlParamsChoice(str, Enum):
    spec = "spec"
    defaults = "defaults"


class SitlFirmwareChoice(str, Enum):
    cabletrans = "cabletrans"
    stock = "stock"


class SitlReleaseChoice(str, Enum):
    r2026_08 = "2026.08"
    r2023_11 = "2023.11"


@app.command()
def sitl(
    spec: Annotated[Path, typer.Argument(help="Experiment spec (YAML).")],
    port: Annotated[
        int, typer.Option("--port", help="UDP port of the first robot; the others follow in spec order.", min=1, max=65535)
    ] = 19850,
    mocap_port: Annotated[
        Optional[int], typer.Option("--mocap-port", help="UDP port of the motion-capture stream \\[default: PORT - 1].", min=1, max=65535)
    ] = None,
    out_path: Annotated[
        Optional[Path], typer.Option("--out", help="MCAP log to write \\[default: logs/NAME-sitl-TIME.mcap].")
    ] = None,
    duration: Annotated[
        Optional[float], typer.Option("--duration", help="Stop after this much time (s) \\[default: run until Ctrl-C].", min=0.0)
    ] = None,
    drop: Annotated[
        float, typer.Option("--drop", help="Share of streamed datagrams (setpoints, positions, log data, pings) lost in each direction.", min=0.0, max=0.99)
    ] = 0.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the --drop losses.")] = 0,
    params: Annotated[
        SitlParamsChoice,
        typer.Option("--params", help="Boot the robots' parameters from the spec (as if uploaded) or from the firmware defaults."),
    ] = SitlParamsChoice.spec,
    firmware: Annotated[
        SitlFirmwareChoice,
        typer.Option("--firmware", help="The image: cabletrans's out-of-tree build, or a stock build without the payload controller."),
    ] = SitlFirmwareChoice.cabletrans,
    release: Annotated[
        SitlReleaseChoice,
        typer.Option("--release", help="Whose stabilizer.controller numbers: 2026.08 (5 Lee, 6 out-of-tree) or 2023.11 (5 out-of-tree); the rest is always 2026.08's."),
    ] = SitlReleaseChoice.r2026_08,
):
    """Serve a virtual Crazyflie team to cflib over CRTP/UDP on 127.0.0.1 (software in the loop).

    Each robot is a UDP endpoint, udp://127.0.0.1:PORT, PORT+1, ... in spec order, that answers as a Crazyflie running crazyflie-firmware 2026.08 with our C controller as its out-of-tree controller: parameters, log blocks, high-level and streaming setpoints, external positions into its estimator, the supervisor (commander watchdog: level out after 0.5 s, locked after 2 s), emergency stop. The simulator runs paced to the wall clock; a motion-capture stream of the team is served on PORT - 1 (docs/sitl.md).

    Start state: a team on the floor (physics: hybrid, e.g. experiments/paper_flight_qp.yaml) boots there, the cables slack, as real robots do; a team in the air is held on a stand in the spec's initial configuration with taut cables, motors off, until the first tick a motor of any robot runs; then it flies. Each robot boots as the firmware does: on the out-of-tree controller (stabilizer.controller 6, 5 with --release 2023.11; PID, 1, with --firmware stock), the high-level commander idle.

    Ctrl-C stops it (exit 130) with the MCAP log finished; --duration ends it with exit 0.
    """

    def run():
        from cabletrans_cli.inputs import Target, load_config
        from cabletrans_cli.sitl.release import Release
        from cabletrans_cli.sitl.server import SitlServer, SitlSettings, endpoints

        config = load_config(spec, Target.sitl)
        n = len(config.robots)
        if port + n - 1 > 65535:
            raise InputError(f"--port {port}: {n} robots need ports up to {port + n - 1}, beyond 65535.")
        mocap = port - 1 if mocap_port is None else mocap_port
        if not 1 <= mocap <= 65535 or port <= mocap < port + n:
            raise InputError(f"--mocap-port {mocap}: choose a port from 1 to 65535 outside the robots' {port}-{port + n - 1}.")
        settings = SitlSettings(
            log_path=out_path or default_log_path(config, "sitl"),
            base_port=port,
            mocap_port=mocap,
            duration=duration or None,
            drop=drop,
            seed=seed,
            boot_params=params.value,
            release=Release(release.value, firmware.value),
        )

        def ready(server) -> None:
            for name, uri in endpoints(config, port):
                out.print(f"{name:<12}{uri}", highlight=False, markup=False)
            out.print(f"{'mocap':<12}udp://127.0.0.1:{mocap} (send {{\"cmd\": \"subscribe\"}})", highlight=False, markup=False)
            out.print(f"{'log':<12}{settings.log_path}", highlight=False, markup=False, soft_wrap=True)
            out.print(f"{'firmware':<12}{settings.release.describe()}", highlight=False, markup=False, soft_wrap=True)
            out.print("ready: serving in real time, Ctrl-C to stop", highlight=False)
            sys.stdout.flush()

        result = SitlServer(config, settings, on_ready=ready).run()
        _print_sitl_summary(result)
        raise typer.Exit(result.status.exit_code)

    _guard(run)


def _print_sitl_summary(result) -> None:
    t = result.timing
    table = Table(show_header=False, box=None, pad_edge=False)
    status = result.status.value + (" (duration reached)" if result.status is Outcome.completed else "")
    table.add_row("status", status)
    table.add_row(
        "time",
        f"{t.sim_time:.2f} s simulated in {t.wall_time:.2f} s (real-time factor {t.real_time_factor:.3f})",
    )
    if t.lateness_ms:
        late, period = t.lateness_ms, t.period_ms
        table.add_row(
            "control ticks",
            f"{t.ticks}, late by {late['p50']:.2f} ms (median), {late['p99']:.2f} ms (99%), {late['max']:.2f} ms (max)"
            + (f"; period std {period['std']:.2f} ms" if period else "")
            + (f"; {t.stalls} stalls" if t.stalls else ""),
        )
    for name, c in result.robots.items():
        table.add_row(
            name,
            f"{c['received']} packets in, {c['sent']} out, {c['bad_packets']} bad, {c['dropped']} dropped, "
            f"{c['external_positions']} external positions" + (", emergency-stopped" if c["emergency_stopped"] else ""),
        )
    if result.ground_contact is not None:
        table.add_row("ground contact", f"at {result.ground_contact:.2f} s")
    out.print(table, highlight=False)
    out.print(f"{'log':<16}{result.log_path}", highlight=False, soft_wrap=True, markup=False)


@app.command()
def fly(
    spec: Annotated[Path, typer.Argument(help="Experiment spec (YAML) with robot URIs and a flight section.")],
    dry_run: Annotated[
        bool,
        typer.Option("--dry-run", help="Connect, run the preflight (parameter upload and read-back, mocap) and stop: no takeoff, setpoint or arming command is sent."),
    ] = False,
    out_path: Annotated[
        Optional[Path], typer.Option("--out", help="MCAP log to write \\[default: logs/NAME-flight-TIME.mcap].")
    ] = None,
    cache: Annotated[
        Path, typer.Option("--cache", help="cflib's TOC cache folder (reconnects skip the TOC download).")
    ] = Path(".cache/cflib"),
):
    """Fly the spec on Crazyflies (radio://) or the SITL (udp://127.0.0.1): take off with the single-robot controller, switch to the payload controller once every cable is taut, track the payload reference, switch back and land (docs/flight.md).

    Any fault (Ctrl-C, a lost link, a mocap gap, low battery, an error) lands the team; robots that cannot be reached get an emergency stop. Exit codes: 0 flown (or dry run passed), 1 aborted or preflight failed, 2 bad input, 130 Ctrl-C.
    """

    def run():
        from cabletrans_cli.flight.run import Flight
        from cabletrans_cli.inputs import Target, load_config

        config = load_config(spec, Target.fly)

        def say(line: str) -> None:
            out.print(line, highlight=False, markup=False, soft_wrap=True)
            sys.stdout.flush()

        log_path = out_path or default_log_path(config, "flight")
        result = Flight(config, log_path, dry_run=dry_run, say=say, cache_dir=cache).run()
        colour = "green" if result.status.exit_code == 0 else "red"
        out.print(f"[{colour}]{escape(result.summary)}[/]", highlight=False, soft_wrap=True)
        out.print(f"{'log':<9}{result.log_path}", highlight=False, soft_wrap=True, markup=False)
        raise typer.Exit(result.status.exit_code)

    _guard(run)


if __name__ == "__main__":
    sys.exit(app())
