"""The firmware builds warning-free for the host and the Crazyflie's Cortex-M4F, within budget."""

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parent.parent / "firmware"
# One robot's controller, linked with libm and start-up code as on the STM32F405
# (1 MB flash, 192 kB RAM, shared with the rest of the Crazyflie firmware).
FLASH_BUDGET = 16 * 1024  # bytes, text + data
RAM_BUDGET = 12 * 1024  # bytes, data + bss


def make(target: str, tmp_path: Path) -> str:
    done = subprocess.run(
        ["make", "--no-print-directory", "-C", str(FIRMWARE), target, f"BUILD={tmp_path}"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "warning" not in done.stderr.lower()
    return done.stdout


def test_host_build_is_warning_free_and_single_precision(tmp_path):
    # -Wdouble-promotion -Wconversion -Werror: any double arithmetic fails the build
    make("host", tmp_path)
    assert (tmp_path / "host" / "libcabletrans.a").stat().st_size > 0


def test_no_double_precision_or_dynamic_memory_in_the_sources():
    for source in list((FIRMWARE / "src").glob("*.[ch]")) + list((FIRMWARE / "include").glob("*.h")):
        code = re.sub(r"/\*.*?\*/", "", source.read_text(), flags=re.S)
        assert not re.search(r"\bdouble\b", code), source
        assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", code), source


@pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None and not os.environ.get("CI"),
    reason="gcc-arm-none-eabi is not installed (CI installs it)",
)
def test_cortex_m4_build_fits_the_budget(tmp_path):
    report = make("size", tmp_path)
    # the last line of the report is the linked footprint: text data bss dec hex file
    text, data, bss = (int(x) for x in report.strip().splitlines()[-1].split()[:3])
    assert text + data <= FLASH_BUDGET
    assert data + bss <= RAM_BUDGET
