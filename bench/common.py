"""What the benchmark scripts share: machine facts, Markdown tables, statistics and their teams.

The scripts run as files from the repository root, so their own folder is on sys.path and
they `import common`.
"""

from __future__ import annotations

import os
import platform
import shlex
import statistics
import subprocess
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CABLE_LENGTH = 1.0  # m
MASS_PER_ROBOT = 0.005  # kg of payload per robot (the seed carries 10 g with 2)


# ---------------------------------------------------------------------------------------------
# machine and command


def cpu_model(default: str = "unknown") -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return default


def revision() -> str:
    """`git describe` of the checkout, "unknown" when git cannot say."""
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            cwd=ROOT, capture_output=True, text=True, timeout=10, check=True,
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def tool_version(cmd: list[str]) -> str:
    """The first line a tool prints for cmd (e.g. `gcc --version`), "unknown" if it cannot."""
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=30).stdout.splitlines()[0].strip()
    except (OSError, IndexError, subprocess.SubprocessError):
        return "unknown"


def machine(**tools: str) -> dict:
    """CPU, Python and platform, then the given tool versions, cabletrans and the load."""
    from cabletrans_cli import __version__

    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "platform": platform.platform(),
        **tools,
        "cabletrans": __version__,
        "revision": revision(),
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }


def command_line() -> str:
    return shlex.join([sys.executable, *sys.argv])


def print_header(info: dict, command: str, tools: str = "", date: str | None = None) -> None:
    """The lines a result starts with; tools is the version text before cabletrans's."""
    if date is not None:
        print(f"date: {date}")
    print(f"command: `{command}`")
    print(f"machine: {info['cpu']}, {info['cores']} cores, {info['python']}, {info['platform']}")
    print(f"{tools}cabletrans {info['cabletrans']} at {info['revision']}, load average {info['load_average']}")
    print()


# ---------------------------------------------------------------------------------------------
# tables and statistics


def markdown_table(head: str, rows: Iterable[str]) -> str:
    """head, its rule and the rows; an escaped \\| in head is text, not a column."""
    columns = head.count("|") - head.count("\\|") - 1
    return "\n".join([head, "|" + " --- |" * columns, *rows])


def percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(values, q))


def best_and_median(values: Sequence[float]) -> tuple[float, float]:
    """The least disturbed of the repeats and their median."""
    return min(values), statistics.median(values)


def drift(x, step: float, reversion: float, rng: np.random.Generator):
    """One step of a mean-reverting random walk: x <- (1 - r) x + N(0, step^2) per element."""
    return (1.0 - reversion) * x + rng.normal(0.0, step, np.shape(x))


# ---------------------------------------------------------------------------------------------
# teams


def ring_robots(n: int, from_vertical, start: float = 90.0, **fields) -> list[dict]:
    """Spec entries cf1..cfn evenly spaced in azimuth from start (deg) on CABLE_LENGTH cables.

    from_vertical (deg) is one angle for all or one per robot; fields go into every entry.
    The +90 deg default puts cf1 on +y and cf2 on -y, the seed's layout for n = 2.
    """
    angles = from_vertical if isinstance(from_vertical, Sequence) else [from_vertical] * n
    return [
        {
            "name": f"cf{i + 1}",
            **fields,
            "cable": {
                "length": CABLE_LENGTH,
                "angles": {"from_vertical": angles[i], "azimuth": start + 360.0 * i / n},
            },
        }
        for i in range(n)
    ]
