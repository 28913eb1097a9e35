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
FLASH_BUDGET = 28 * 1024  # bytes, text + data
RAM_BUDGET = 12 * 1024  # bytes, data + bss
# The controller runs on the stabilizer task's 1,800 B stack: less the task's own frames above
# it (stabilizerTask 88, the controller dispatch 8, the glue's controllerOutOfTree 40) and an
# exception's frame with the FPU's registers (104), 1,560 B are left; the budget keeps a third
# of a kilobyte of that for libm's leaf calls and later changes.
STACK_BUDGET = 1200  # bytes, the deepest chain of frames from a controller's entry point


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


def deepest_chains(folder: Path) -> dict[str, tuple[int, list[str]]]:
    """For every function, the bytes of its deepest chain of static frames and the chain, from
    gcc's -fstack-usage -fcallgraph-info=su output in folder."""
    frames, calls = {}, {}
    for info in folder.glob("*.ci"):
        text = info.read_text()
        for title, label in re.findall(r'node: \{ title: "([^"]+)" label: "([^"]*)"', text):
            size = re.search(r"(\d+) bytes \((\w+)", label)
            if size:
                assert size.group(2) == "static", (title, label)  # no frame sized at run time
                frames[title] = int(size.group(1))
        for source, target in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
            calls.setdefault(source, set()).add(target)

    def deepest(name, seen=()):
        assert name not in seen, f"recursion through {name}"
        below = [deepest(c, (*seen, name)) for c in calls.get(name, ())]
        size, chain = max(below, default=(0, []))
        return frames.get(name, 0) + size, [name.split(":")[-1], *chain]

    return {name.split(":")[-1]: deepest(name) for name in frames}


@pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None and not os.environ.get("CI"),
    reason="gcc-arm-none-eabi is not installed (CI installs it)",
)
@pytest.mark.parametrize("optimisation", ["-Os", "-O2"])  # crazyflie-firmware's, the Makefile's
def test_a_controller_tick_fits_the_stabilizer_tasks_stack(optimisation, tmp_path):
    flags = ["-std=c99", optimisation, "-fno-math-errno", f"-I{FIRMWARE / 'include'}", "-mcpu=cortex-m4", "-mthumb",
             "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-fstack-usage", "-fcallgraph-info=su"]
    for source in ("controller", "allocation", "wrench", "qp"):
        subprocess.run(["arm-none-eabi-gcc", *flags, "-c", str(FIRMWARE / "src" / f"{source}.c"),
                        "-o", str(tmp_path / f"{source}.o")], check=True, cwd=tmp_path)
    chains = deepest_chains(tmp_path)
    for entry in ("ct_payload_update", "ct_single_update"):
        size, chain = chains[entry]
        assert 0 < size <= STACK_BUDGET, (entry, size, chain)
    assert "solve_from" in chains["ct_payload_update"][1]  # the QP is on the deepest chain


# -- the out-of-tree build against crazyflie-firmware itself -----------------------------------

CHECKOUT = os.environ.get("CRAZYFLIE_FIRMWARE")  # a crazyflie-firmware tree with its submodules


@pytest.fixture(scope="module")
def linked_image(tmp_path_factory):
    """firmware/crazyflie built with crazyflie-firmware's own make (its flags: -Os -Werror ...)."""
    if not CHECKOUT:
        pytest.skip("CRAZYFLIE_FIRMWARE does not name a crazyflie-firmware checkout (CI has none)")
    root = tmp_path_factory.mktemp("oot") / "firmware"
    for part in ("crazyflie", "include", "src"):
        shutil.copytree(FIRMWARE / part, root / part, ignore=shutil.ignore_patterns("build"))
    done = subprocess.run(["make", f"CRAZYFLIE_BASE={CHECKOUT}", "-j2"], cwd=root / "crazyflie",
                          capture_output=True, text=True, timeout=900)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output[-4000:]
    return root / "crazyflie" / "build", output


def out_of_tree_entry() -> int:
    """ControllerTypeOot of the checkout: the enumerators before it in controller.h."""
    header = (Path(CHECKOUT) / "src" / "modules" / "interface" / "controller" / "controller.h").read_text()
    body = header[header.index("typedef enum") : header.index("ControllerTypeOot")]
    return len(re.findall(r"\bControllerType\w+\s*,", body))


def test_the_out_of_tree_controller_builds_warning_free_with_the_firmwares_make(linked_image):
    build, output = linked_image
    assert "warning:" not in output and "error:" not in output
    assert (build / "cf2.bin").stat().st_size > 300_000


def test_every_name_and_type_fly_uses_is_in_the_linked_image(linked_image):
    from firmware_image import Image

    from cabletrans_cli.firmware.params import upload_values
    from cabletrans_cli.firmware.table import load_table
    from cabletrans_cli.flight.preflight import MARKER
    from cabletrans_cli.flight.telemetry import needed_variables
    from cabletrans_cli.inputs import Target, load_config

    image = Image(linked_image[0] / "cf2.elf")
    try:
        table = load_table()
        config = load_config(FIRMWARE.parent / "experiments" / "paper_hover_qp.yaml", Target.fly)
        uploaded = set(upload_values(config, 0)) | {"stabilizer.controller", MARKER}
        for name in uploaded:
            entry = image.params[name]
            assert (entry.type, entry.readonly) == (table.param(name).type.name, table.param(name).readonly), name
        for name in needed_variables():
            assert image.logs[name].type == table.log(name).type.name, name
        # and the whole table: what the library and the glue define, and the stock firmware's
        # entries as the SITL serves them; the SITL's own statistics only there
        for p in table.params:
            assert image.params[p.full_name].type == p.type.name, p.full_name
        for v in table.logs:
            if v.home == "sitl":
                assert v.full_name not in image.logs
            else:
                assert image.logs[v.full_name].type == v.type.name, v.full_name
        # the glue publishes the firmware's own out-of-tree entry
        marker = image.params[MARKER]
        assert image.read(marker.address, 1)[0] == out_of_tree_entry()
    finally:
        image.close()
