"""The Cortex-M4 benchmark's short version (bench/bench_m4.py): it builds the firmware for the
Crazyflie's processor, counts instructions under QEMU and replays recorded runs. Skipped where
the ARM toolchain, QEMU or the shared counter are missing; CI installs the first two."""

import json
import os
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
COUNTER = Path(os.environ.get("M4COUNT", ROOT.parent / "shared" / "tools" / "m4count"))

pytestmark = pytest.mark.skipif(
    not (shutil.which("arm-none-eabi-gcc") and shutil.which("qemu-system-arm") and (COUNTER / "measure.sh").is_file()),
    reason="needs arm-none-eabi-gcc, qemu-system-arm and the m4count counter",
)


def test_m4_benchmark_counts_the_seed_qp_and_recorded_ticks(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    sys.modules.pop("bench_m4", None)
    import bench_m4

    out = tmp_path / "m4.json"
    assert bench_m4.main(["--solves", "200", "--ticks", "100", "--teams", "2", "5", "--rigid", "plate_figure8_qp",
                          "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    seed = {r["start"]: r for r in result["seed_qp"]}
    for r in seed.values():
        assert r["driver"]["solved"] == r["calls"] == 200
        assert 0 < r["min"] <= r["median"] <= r["max"]
    # the warm start (active set and factor kept) costs less than starting cold
    assert seed["warm"]["mean"] < seed["cold"]["mean"]
    for r in result["ticks"]:
        assert r["calls"] == 100 * r["robots"] and r["driver"]["infeasible"] == 0
        # the work bound stops a cold start's solve; the ticks after it go on and solve
        assert r["driver"]["solved"] >= 0.9 * r["calls"]
        assert r["min"] <= r["median"] <= r["p99"] <= r["max"]
    small, large, plate = (r["median"] for r in result["ticks"])
    assert small < large  # the tick grows with the team (its QP rows)
    assert result["ticks"][2]["run"] == "plate_figure8_qp" and result["ticks"][2]["driver"]["fallbacks"] == 0
