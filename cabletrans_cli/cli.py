"""The `cabletrans` command line: parse, call one function, print, set the exit code."""

from __future__ import annotations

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

from cabletrans_cli.errors import InputError

app = typer.Typer(
    help="Simulate, fly and compare cable-suspended payload transport with teams of Crazyflies.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console()
err = Console(stderr=True)
_debug = False


class AllocationChoice(str, Enum):
    min_norm = "min-norm"
    qp = "qp"


class ImplementationChoice(str, Enum):
    python = "python"
    firmware = "firmware"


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
def validate(spec: Annotated[Path, typer.Argument(help="Experiment spec (YAML).")]):
    """Check an experiment spec and print what it describes."""

    def run():
        from cabletrans_cli.build import check_allocation_at_hover
        from cabletrans_cli.spec import load_spec

        exp = load_spec(spec)
        check_allocation_at_hover(exp, str(spec))
        payload = "no payload" if exp.payload is None else f"payload {exp.payload.mass * 1000:g} g"
        out.print(
            f"[green]ok[/] {escape(str(spec))}: '{escape(exp.name)}', {len(exp.robots)} robot(s), {payload}, "
            f"{exp.duration:g} s, reference {exp.reference.type}, allocation {exp.controller.allocation}",
            highlight=False,
            soft_wrap=True,
        )

    _guard(run)


@app.command()
def sim(
    spec: Annotated[Path, typer.Argument(help="Experiment spec (YAML).")],
    out_path: Annotated[
        Optional[Path], typer.Option("--out", help="MCAP log to write [default: logs/NAME-ALLOCATION-TIME.mcap].")
    ] = None,
    duration: Annotated[
        Optional[float], typer.Option("--duration", help="Override the spec's duration (s).", min=0.0)
    ] = None,
    allocation: Annotated[
        Optional[AllocationChoice], typer.Option("--allocation", help="Override the cable-force allocation.")
    ] = None,
    implementation: Annotated[
        Optional[ImplementationChoice],
        typer.Option("--implementation", help="Run the Python controller or the C firmware's."),
    ] = None,
):
    """Simulate an experiment (software in the loop) and write its MCAP log."""

    def run():
        from cabletrans_cli.build import check_allocation_at_hover
        from cabletrans_cli.sim import simulate
        from cabletrans_cli.spec import load_spec, with_overrides

        exp = with_overrides(
            load_spec(spec),
            duration=duration,
            allocation=allocation.value if allocation else None,
            implementation=implementation.value if implementation else None,
        )
        check_allocation_at_hover(exp, str(spec))
        log_path = out_path or default_log_path(exp)
        result = simulate(exp, log_path, progress=_progress_bar(exp.duration))
        _print_summary(exp, result)
        raise typer.Exit(result.status.exit_code)

    _guard(run)


def default_log_path(exp) -> Path:
    """logs/NAME-ALLOCATION-TIME.mcap, never an existing file (runs may start in one second)."""
    stem = f"{exp.name}-{exp.controller.allocation}-{datetime.now():%Y%m%d-%H%M%S}"
    path, k = Path("logs") / f"{stem}.mcap", 1
    while path.exists():
        k += 1
        path = Path("logs") / f"{stem}-{k}.mcap"
    return path


def _progress_bar(duration: float):
    """A progress callback that shows a bar only once the run has taken a second."""
    state = {"start": time.perf_counter(), "bar": None}

    def update(t: float) -> None:
        bar = state["bar"]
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
        bar.update(0, completed=t)
        if t >= duration - 1.0 / 50:
            bar.stop()

    return update


def _print_summary(exp, result) -> None:
    from cabletrans_cli.sim import Status

    table = Table(show_header=False, box=None, pad_edge=False)
    colour = "green" if result.status is Status.completed else "red"
    table.add_row("status", f"[{colour}]{result.status.value}[/]")
    if result.final_payload_error is not None:
        what = "payload" if exp.payload is not None else exp.robots[0].name
        table.add_row(f"final {what} error", f"{result.final_payload_error * 100:.2f} cm")
        table.add_row(f"RMS {what} error", f"{result.rms_error * 100:.2f} cm")
    if len(exp.robots) > 1:
        table.add_row(
            "min robot distance",
            f"{result.min_distance:.3f} m (collision distance {exp.collision_distance:g} m)",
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
    if exp.controller.allocation == "qp":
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


if __name__ == "__main__":
    sys.exit(app())
