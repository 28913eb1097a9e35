"""The sweep report's reading of a results table: runs paired across allocations, sampled
fields binned into axes, the worst runs first, the summary's counts."""

from __future__ import annotations

import pandas as pd

from cabletrans_cli.sweep.report import axis_frame, contrast, summary, worst


def table() -> pd.DataFrame:
    rows = []
    for k, (mass, length) in enumerate([(0.01, 0.5), (0.01, 1.0), (0.02, 0.5), (0.02, 1.0)]):
        for allocation, collided in (("min_norm", length < 1.0 or mass > 0.015), ("qp", mass > 0.015 and length < 1.0)):
            rows.append({"run": len(rows), "key": f"{k}{allocation}", "payload.mass": mass, "robots[*].cable.length": length,
                         "implementation": "firmware", "allocation": allocation, "status": "completed", "error": "",
                         "min_distance_m": 0.05 if collided else 0.5, "collided": collided, "tracked": True,
                         "qp_failed": False, "success": not collided})
    return pd.DataFrame(rows)


def test_runs_equal_but_for_their_allocation_are_paired():
    both = contrast(table())
    assert len(both) == 4
    # min-norm collides in three (short cables or the heavy payload), the QP in one of those
    # (both): only min-norm collides with 10 g on 0.5 m and with 20 g on 1 m
    assert both["contrast"].tolist() == [True, False, False, True]
    assert both[["payload.mass", "robots[*].cable.length"]].values.tolist()[3] == [0.02, 1.0]


def test_sampled_fields_become_binned_axes():
    frame = table()
    frame["sample"] = range(len(frame))
    frame["payload.mass"] = [0.001 * k for k in range(len(frame))]
    binned, axes = axis_frame(frame, {"axes": {"robots[*].cable.length": [0.5, 1.0]}, "sampled": ["payload.mass"]})
    assert axes == ["robots[*].cable.length", "payload.mass"]
    assert binned["payload.mass"].nunique() == 5  # 8 distinct values in 5 equal bins


def test_the_worst_runs_are_errors_then_collisions_closest_first():
    frame = table().astype({"collided": object, "tracked": object, "qp_failed": object})  # None: a run that raised
    frame.loc[3, ["status", "error", "collided", "tracked", "qp_failed", "success"]] = ["error", "ValueError: x", None, None, None, False]
    frame.loc[4, "min_distance_m"] = 0.01
    ranked = worst(frame)
    assert ranked["run"].iloc[0] == 3  # the run that raised
    assert ranked["run"].iloc[1] == 4  # then the closest collision
    assert set(ranked["run"]) == set(frame.loc[~frame["success"], "run"])


def test_the_summary_counts_each_way_of_failing():
    s = summary(table())
    assert s.loc["min-norm (firmware)", "runs"] == 4 and s.loc["min-norm (firmware)", "collided"] == 3
    assert s.loc["qp (firmware)", "success"] == 3 and s.loc["qp (firmware)", "rate"] == 0.75
