"""Per-run metrics from the frames of frames.py; definitions and units in docs/report.md.

A metric the log cannot answer (no such topic, no payload, a min-norm run asked for QP
times, a run shorter than the settling time) is `NotAvailable` with the reason, shown as
"n/a (reason)" and written as null.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import reduce, wraps
from itertools import combinations

import numpy as np
import pandas as pd

from cabletrans_cli.report.frames import VELOCITY, XYZ, Run

# Allocated forces may sit this far outside a hyperplane and still count as on it: OSQP
# stops at a tolerance of about 1e-7 N absolute plus relative, and firmware logs are float32.
VIOLATION_TOLERANCE = 1e-4  # N
DEFAULT_SETTLE = 5.0  # s


class NotAvailable:
    """A metric the log cannot answer, with the reason."""

    __slots__ = ("reason",)

    def __init__(self, reason: str):
        self.reason = reason

    def __repr__(self) -> str:
        return f"n/a ({self.reason})"

    def __eq__(self, other) -> bool:
        return isinstance(other, NotAvailable) and other.reason == self.reason


def available(value) -> bool:
    return value is not None and not isinstance(value, NotAvailable)


NO_CONFIG = "no config in the log"


@dataclass(frozen=True)
class Metric:
    key: str
    label: str
    unit: str
    fmt: str  # format spec, "sig" for 3 significant digits, "text" for strings
    group: str
    means: str = ""


METRICS: tuple[Metric, ...] = (
    Metric("status", "status", "", "text", "run", "How the run ended (the log's exit event)."),
    Metric("duration_s", "logged time", "s", ".2f", "run", "Time of the last logged message."),
    Metric("tracked", "tracked body", "", "text", "tracking",
           "The payload, or the first robot when there is no payload."),
    Metric("error_rms_cm", "tracking error RMS", "cm", "sig", "tracking",
           "Root mean square of |position - reference| over the whole run."),
    Metric("error_max_cm", "tracking error max", "cm", "sig", "tracking",
           "Largest |position - reference| over the whole run."),
    Metric("error_rms_settled_cm", "settled error RMS", "cm", "sig", "tracking",
           "RMS of |position - reference| from the settling time on."),
    Metric("error_max_settled_cm", "settled error max", "cm", "sig", "tracking",
           "Largest |position - reference| from the settling time on."),
    Metric("error_final_cm", "final error", "cm", "sig", "tracking",
           "|position - reference| at the last logged sample."),
    Metric("attitude_error_settled_deg", "settled attitude error", "deg", ".2f", "attitude",
           "A rigid payload's largest angle from its reference attitude (reference.payload_attitude, "
           "turning at reference.payload_rotation) from the settling time on."),
    Metric("attitude_error_final_deg", "final attitude error", "deg", ".2f", "attitude",
           "A rigid payload's angle from its reference attitude at the last logged sample."),
    Metric("min_distance_m", "min robot distance", "m", ".3f", "safety",
           "Smallest distance between two robot centres over the run."),
    Metric("closest_pair", "closest approach", "", "text", "safety", "The pair and time of that distance."),
    Metric("min_distance_settled_m", "settled robot distance", "m", ".3f", "safety",
           "Smallest distance between two robot centres from the settling time on: the formation's spacing."),
    Metric("collision_distance_m", "collision distance", "m", "g", "safety",
           "Robot centres closer than this collide (spec collision_distance)."),
    Metric("collisions", "collisions", "", "d", "safety",
           "Contact episodes: a pair coming closer than the collision distance, counted once per approach."),
    Metric("first_collision", "first collision", "", "text", "safety", "The pair and time of the first contact."),
    Metric("collision_time_s", "time in collision", "s", ".2f", "safety",
           "Time during which at least one pair was in contact."),
    Metric("violation_max_mn", "max hyperplane violation", "mN", "+.3f", "constraints",
           "Largest (n . mu + offset) / |n| over the given hyperplanes, robots and time; "
           "positive = outside, zero or negative = held."),
    Metric("violation_share_pct", "samples outside a hyperplane", "%", ".1f", "constraints",
           "Share of robot samples whose allocated force is outside a hyperplane by more than 0.1 mN."),
    Metric("separation_min_deg", "min cable-force angle", "deg", ".1f", "constraints",
           "Smallest angle between two robots' allocated cable forces over the run."),
    Metric("cable_angle_settled_deg", "settled cable angle", "deg", ".1f", "constraints",
           "Mean angle between each cable (payload to robot) and +z from the settling time on."),
    Metric("cable_angle_max_deg", "max cable angle", "deg", ".1f", "constraints",
           "Largest cable angle from vertical over the run."),
    Metric("load_share_max_pct", "largest load share", "%", ".1f", "constraints",
           "The largest share of the payload's weight one robot's allocated cable force holds up "
           "(its vertical component), mean from the settling time on."),
    Metric("thrust_peak_n", "thrust peak", "N", ".3f", "effort",
           "Largest collective thrust the motors of any robot produced (logs without /robots/<r>/actuation: commanded)."),
    Metric("thrust_limit_n", "thrust limit", "N", ".3f", "effort",
           "4 x max_motor_force: the most thrust the motors can give (smallest over the robots)."),
    Metric("saturation_pct", "motor saturation", "%", ".1f", "effort",
           "Share of command samples with a motor at 0 or at max_motor_force."),
    Metric("view_position_error_mm", "own position estimate error", "mm", "sig", "sensing",
           "Median over robots and samples of |estimated - true position| (runs with sensing)."),
    Metric("view_payload_error_mm", "payload position error as seen", "mm", "sig", "sensing",
           "Median |the payload position a robot has - the true one| (runs with sensing)."),
    Metric("view_payload_velocity_error_mps", "payload velocity error as seen", "m/s", "sig", "sensing",
           "Median |the payload velocity a robot's tracker has - the true one| (runs with sensing)."),
    Metric("frame_age_ms", "frame age", "ms", ".1f", "sensing",
           "Median time since the newest motion-capture frame a robot had was captured (runs with sensing)."),
    Metric("qp_solve_median_us", "QP solve median", "us", ".1f", "qp", "Median allocation solve time."),
    Metric("qp_solve_p99_us", "QP solve p99", "us", ".1f", "qp", "99th percentile of the solve time."),
    Metric("qp_solve_max_us", "QP solve max", "us", ".1f", "qp", "Longest solve."),
    Metric("qp_failures", "QP failures", "", "d", "qp",
           "Solves that returned no usable solution (a fallback force was used)."),
)
BY_KEY = {m.key: m for m in METRICS}

# The per-robot table: run metrics (same unit and format) under their own column labels.
ROBOT_COLUMNS: tuple[Metric, ...] = tuple(
    replace(BY_KEY[key], label=label, means="")
    for key, label in (
        ("min_distance_m", "min distance to another robot"),
        ("cable_angle_settled_deg", "mean cable angle after settling"),
        ("cable_angle_max_deg", "max cable angle"),
        ("load_share_max_pct", "load share after settling"),
        ("violation_max_mn", "max hyperplane violation"),
        ("thrust_peak_n", "thrust peak"),
        ("saturation_pct", "time at motor saturation"),
        ("qp_solve_median_us", "QP solve time median"),
    )
)


def format_value(metric: Metric, value) -> str:
    if isinstance(value, NotAvailable):
        return f"n/a ({value.reason})"
    if value is None:
        return "n/a"
    if metric.fmt == "text":
        return str(value)
    if metric.fmt == "sig":
        return _significant(float(value))
    if metric.fmt == "d":
        return str(int(value))
    return format(float(value), metric.fmt)


def _significant(value: float, digits: int = 3) -> str:
    if value == 0 or not math.isfinite(value):
        return f"{value:g}" if value else "0"
    if abs(value) < 1e-4:  # sub-micrometre in cm: digits after five zeros are unreadable
        return f"{value:.{digits - 1}e}"
    decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(value)))))
    return f"{value:.{decimals}f}"


def bad(metric_key: str, value, run: Run) -> bool:
    """Whether a value is a warning sign (shown in red)."""
    if not available(value):
        return False
    if metric_key == "status":
        return value != "completed"
    if metric_key in ("collisions", "qp_failures"):
        return value > 0
    if metric_key == "min_distance_m":
        return run.collision_distance is not None and value < run.collision_distance
    if metric_key == "violation_max_mn":
        return value > 1e3 * VIOLATION_TOLERANCE
    return False


# ---------------------------------------------------------------------------------------------
# time series shared by the metrics and the plots


def _latest(frame: pd.DataFrame) -> pd.DataFrame:
    """Time-sorted; duplicate stamps (a log written twice over) keep their last message."""
    return frame.drop_duplicates("t", keep="last").sort_values("t")


def _cached(key: str):
    """Compute a run's series once, in run.cache[key]: the metrics and the plots share them."""

    def wrap(compute):
        @wraps(compute)
        def cached(run: Run):
            if key not in run.cache:
                run.cache[key] = compute(run)
            return run.cache[key]

        return cached

    return wrap


def _by_robot(frame: pd.DataFrame | None, robots: list[str]) -> dict[str, pd.DataFrame]:
    if frame is None:
        return {}
    groups = {str(robot): _latest(group) for robot, group in frame.groupby("robot", sort=False)}
    return {r: groups[r] for r in robots if r in groups}


def robot_frames(run: Run, family: str) -> dict[str, pd.DataFrame]:
    """Per-robot frames of a family, in spec order, time-sorted."""
    key = ("by_robot", family)
    if key not in run.cache:
        run.cache[key] = _by_robot(run.frames.get(family), run.robots)
    return run.cache[key]


@_cached("positions")
def positions(run: Run) -> tuple[np.ndarray, list[str], np.ndarray] | None:
    """(t [T], robots, positions [R, T, 3]) on the times all robots were logged at."""
    groups = robot_frames(run, "state")
    if not groups:
        return None
    t = reduce(np.intersect1d, [g["t"].to_numpy() for g in groups.values()])
    stack = [g[["x", "y", "z"]].to_numpy()[np.searchsorted(g["t"].to_numpy(), t)] for g in groups.values()]
    return t, list(groups), np.stack(stack)


def _track(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(t, positions [T, 3]) of a time-sorted frame."""
    return frame["t"].to_numpy(), frame[["x", "y", "z"]].to_numpy()


def payload_positions(run: Run) -> tuple[np.ndarray, np.ndarray] | None:
    frame = run.frames.get("payload")
    if frame is None or not len(frame):
        return None
    return _track(_latest(frame))


@_cached("error")
def tracking_error(run: Run) -> tuple[str, np.ndarray, np.ndarray] | NotAvailable:
    """(tracked body, t, |p - p_ref| in m): the payload, or the first robot without a payload."""
    reference = run.frames.get("reference")
    if reference is None or not len(reference):
        return NotAvailable("no /payload/reference")
    if run.has_payload:
        tracked, body = "payload", payload_positions(run)
        missing = "no /payload/state"
    else:
        tracked = run.robots[0] if run.robots else "robot"
        g = robot_frames(run, "state").get(tracked)
        body = _track(g) if g is not None else None
        missing = f"no state of {tracked}"
    if body is None:
        return NotAvailable(missing)
    ref_t, ref_p = _track(_latest(reference))
    t, ib, ir = np.intersect1d(body[0], ref_t, return_indices=True)
    return tracked, t, np.linalg.norm(body[1][ib] - ref_p[ir], axis=1)


@_cached("pairs")
def pair_distances(run: Run) -> tuple[np.ndarray, list[tuple[str, str]], np.ndarray] | None:
    """(t, pairs, distances [pairs, T] in m) between robot centres; None with < 2 robots."""
    pos = positions(run)
    if pos is None or len(pos[1]) < 2:
        return None
    t, robots, p = pos
    index = list(combinations(range(len(robots)), 2))
    i, j = (np.array(k) for k in zip(*index))
    distances = np.linalg.norm(p[i] - p[j], axis=2)
    return t, [(robots[a], robots[b]) for a, b in index], distances


@_cached("cables")
def cable_angles(run: Run) -> tuple[np.ndarray, list[str], np.ndarray] | None:
    """(t, robots, angle of each cable from vertical [R, T] in deg); None without payload. A
    rigid payload's cables run from their attachment points."""
    pos, payload = positions(run), payload_positions(run)
    if pos is None or payload is None:
        return None
    t, ip, iq = np.intersect1d(pos[0], payload[0], return_indices=True)
    points = np.broadcast_to(payload[1][iq][None, :, :], (len(pos[1]), len(iq), 3))
    rotations = payload_rotations(run)
    if rotations is not None and run.config is not None:
        attachments = {r.name: np.array(r.attachment) for r in run.config.robots}
        arms = np.stack([rotations[iq] @ attachments[name] for name in pos[1]])
        points = points + arms
    d = pos[2][:, ip, :] - points
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = d[..., 2] / np.linalg.norm(d, axis=2)
    return t, pos[1], np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def payload_rotations(run: Run) -> np.ndarray | None:
    """A rigid payload's attitude at each of payload_positions' samples, [T, 3, 3] (body to
    world); None for a point mass."""
    frame = run.frames.get("payload")
    if frame is None or "qw" not in frame or run.config is None or not run.config.has_rigid_payload:
        return None
    q = _latest(frame)[["qx", "qy", "qz", "qw"]].to_numpy(dtype=float)
    return rotation_matrices(q / np.linalg.norm(q, axis=1, keepdims=True))


def turned(rate: np.ndarray, t: np.ndarray) -> np.ndarray:
    """[T, 3, 3]: exp(hat(rate) t), the turn of a steady body rate over each time (Rodrigues)."""
    speed = float(np.linalg.norm(rate))
    if speed == 0.0:
        return np.broadcast_to(np.eye(3), (len(t), 3, 3))
    k = rate / speed
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    angle = speed * np.asarray(t)[:, None, None]
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def rotation_matrices(q: np.ndarray) -> np.ndarray:
    """[T, 3, 3] rotations of [T, 4] unit quaternions (x, y, z, w)."""
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)


@_cached("mu")
def allocated_forces(run: Run) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """robot -> (t, mu [T, 3] in N): the command's mu_desired, else the allocation's own row."""
    out = {}
    commands = robot_frames(run, "command")
    for robot in run.robots:
        for source in (commands.get(robot), lambda: run.allocated_rows(robot)):
            if callable(source):
                source = source()  # decoded only when the command cannot answer
            if source is None:
                continue
            source = _latest(source)
            mu = source[["mu_x", "mu_y", "mu_z"]].to_numpy()
            keep = np.all(np.isfinite(mu), axis=1)
            if keep.any():
                out[robot] = (source["t"].to_numpy()[keep], mu[keep])
                break
    return out


def violations(run: Run) -> dict[str, tuple[np.ndarray, np.ndarray]] | NotAvailable:
    """robot -> (t, max over its hyperplanes of (n . mu + offset) / |n| in N), given planes only."""
    if run.config is None:
        return NotAvailable(NO_CONFIG)
    if run.auto_hyperplanes:
        return NotAvailable("auto hyperplanes")
    hyperplanes = {r: run.hyperplanes(r) for r in run.robots}
    if not any(hyperplanes.values()):
        return NotAvailable("no hyperplanes")
    forces = allocated_forces(run)
    if not forces:
        return NotAvailable("no allocated cable forces")
    out = {}
    for robot, rows in hyperplanes.items():
        if not rows or robot not in forces:
            continue
        t, mu = forces[robot]
        normals = np.array([n / np.linalg.norm(n) for n, _ in rows])
        offsets = np.array([a / np.linalg.norm(n) for n, a in rows])
        out[robot] = (t, (mu @ normals.T + offsets).max(axis=1))
    return out


# ---------------------------------------------------------------------------------------------
# metrics


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def run_metrics(run: Run, settle: float = DEFAULT_SETTLE) -> dict:
    """metric key -> value (float, int, str or NotAvailable), in METRICS order."""
    m: dict = {}
    m["status"] = _status(run)
    m["duration_s"] = run.end_time
    failed = None
    for group in (lambda: _tracking(run, settle), lambda: _attitude(run, settle), lambda: _safety(run, settle),
                  lambda: _constraints(run, settle), lambda: _effort(run), lambda: _sensing(run), lambda: _qp(run)):
        try:
            m.update(group())
        except Exception as exc:  # noqa: BLE001 - a log no metric foresaw: its group is n/a, the report goes on
            failed = NotAvailable(f"could not be computed: {type(exc).__name__}")
            run.notes.append(f"some metrics could not be computed ({type(exc).__name__}: {exc})")
    return {metric.key: m.get(metric.key, failed) for metric in METRICS}


def _status(run: Run) -> str:
    status = "cut short (truncated log)" if run.truncated else "unknown (no exit event)"
    events = run.frames.get("events")
    if events is not None:
        exits = events[events["kind"] == "exit"]
        if len(exits):
            detail = exits["detail"].iloc[-1]
            status = str(detail.get("message") or detail.get("status") or "unknown")
    return f"{status} (damaged log, see its notes)" if run.damaged else status


def _tracking(run: Run, settle: float) -> dict:
    keys = ("error_rms_cm", "error_max_cm", "error_rms_settled_cm", "error_max_settled_cm", "error_final_cm")
    error = tracking_error(run)
    if isinstance(error, NotAvailable):
        return {"tracked": error, **{k: error for k in keys}}
    tracked, t, e = error
    finite = np.isfinite(e)  # a malformed sample must not turn the whole run into NaN
    t, e = t[finite], e[finite]
    out = {"tracked": tracked}
    if not len(e):
        return {**out, **{k: NotAvailable("no samples") for k in keys}}
    out["error_rms_cm"] = 100 * _rms(e)
    out["error_max_cm"] = 100 * float(np.max(e))
    after = e[t >= settle]
    if len(after):
        out["error_rms_settled_cm"] = 100 * _rms(after)
        out["error_max_settled_cm"] = 100 * float(np.max(after))
    else:
        out["error_rms_settled_cm"] = out["error_max_settled_cm"] = _too_short(settle)
    out["error_final_cm"] = 100 * float(e[-1])
    return out


def _attitude(run: Run, settle: float) -> dict:
    keys = ("attitude_error_settled_deg", "attitude_error_final_deg")
    rotations = payload_rotations(run)
    if rotations is None:
        return dict.fromkeys(keys, NotAvailable("not a rigid payload"))
    t = _latest(run.frames["payload"])["t"].to_numpy()
    body = run.config.payload.rigid
    held = rotation_matrices(np.array([body.held_attitude]))[0] @ turned(np.array(body.held_rate), t)
    cos = (np.einsum("tij,tij->t", held, rotations) - 1.0) / 2.0  # (trace(R_r^T R) - 1) / 2
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    after = angle[t >= settle]
    return {"attitude_error_settled_deg": float(after.max()) if len(after) else _too_short(settle),
            "attitude_error_final_deg": float(angle[-1])}


def _too_short(settle: float) -> NotAvailable:
    return NotAvailable(f"run shorter than the {settle:g} s settling time")


def _safety(run: Run, settle: float) -> dict:
    contacts = ("collisions", "first_collision", "collision_time_s")
    limit = run.collision_distance
    out = {"collision_distance_m": limit if limit is not None else NotAvailable(NO_CONFIG)}
    pairs = pair_distances(run)
    if pairs is None:
        reason = NotAvailable("one robot" if len(run.robots) < 2 else "no robot states")
        return {**out, **dict.fromkeys(("min_distance_m", "closest_pair", "min_distance_settled_m", *contacts), reason)}
    t, names, d = pairs
    k, at = np.unravel_index(np.argmin(d), d.shape)
    out["min_distance_m"] = float(d[k, at])
    out["closest_pair"] = f"{names[k][0]}-{names[k][1]} at {t[at]:.2f} s"
    settled = d[:, t >= settle]
    out["min_distance_settled_m"] = float(settled.min()) if settled.size else _too_short(settle)
    if limit is None:
        return {**out, **dict.fromkeys(contacts, NotAvailable(NO_CONFIG))}
    contact = d < limit
    # a contact episode starts where a pair goes from apart to in contact (or starts so)
    starts = contact[:, :1].sum() + (contact[:, 1:] & ~contact[:, :-1]).sum()
    out["collisions"] = int(starts)
    if contact.any():
        first = int(np.argmax(contact.any(axis=0)))
        k = int(np.argmax(contact[:, first]))
        out["first_collision"] = f"{names[k][0]}-{names[k][1]} at {t[first]:.2f} s"
    else:
        out["first_collision"] = "none"
    out["collision_time_s"] = float(contact.any(axis=0).sum() * _sample_interval(t))
    return out


def _sample_interval(t: np.ndarray) -> float:
    return float(np.median(np.diff(t))) if len(t) > 1 else 0.0


def _constraints(run: Run, settle: float) -> dict:
    out: dict = {}
    v = violations(run)
    if isinstance(v, NotAvailable):
        out["violation_max_mn"] = out["violation_share_pct"] = v
    elif not v:
        reason = NotAvailable("no allocated forces of robots with hyperplanes")
        out["violation_max_mn"] = out["violation_share_pct"] = reason
    else:
        values = np.concatenate([x for _, x in v.values()])
        out["violation_max_mn"] = 1e3 * float(np.max(values))
        out["violation_share_pct"] = 100.0 * float(np.mean(values > VIOLATION_TOLERANCE))
    out["separation_min_deg"] = _separation(run)
    cables = cable_angles(run)
    if cables is None:
        reason = NotAvailable("no payload" if not run.has_payload else "no payload or robot states")
        out["cable_angle_settled_deg"] = out["cable_angle_max_deg"] = reason
    else:
        t, _, angles = cables
        out["cable_angle_max_deg"] = float(np.nanmax(angles))
        after = angles[:, t >= settle]
        out["cable_angle_settled_deg"] = float(np.nanmean(after)) if after.size else _too_short(settle)
    shares = load_shares(run, settle)
    out["load_share_max_pct"] = max(shares.values()) if isinstance(shares, dict) and shares else (
        shares if isinstance(shares, NotAvailable) else NotAvailable("no allocated cable forces"))
    return out


def load_shares(run: Run, settle: float) -> dict[str, float] | NotAvailable:
    """robot -> % of the payload's weight its allocated cable force holds up (vertical part),
    mean from the settling time on."""
    if run.config is None or run.config.payload is None:
        return NotAvailable(NO_CONFIG if run.config is None else "no payload")
    weight = run.config.payload.mass * run.config.gravity
    out = {}
    for robot, (t, mu) in allocated_forces(run).items():
        after = mu[t >= settle, 2]
        if len(after):
            out[robot] = 100.0 * float(np.nanmean(after)) / weight
    return out if out else _too_short(settle)


def _separation(run: Run):
    """Smallest angle between two robots' allocated cable forces over the run, deg."""
    forces = allocated_forces(run)
    if len(run.robots) < 2:
        return NotAvailable("one robot")
    if len(forces) < 2:
        return NotAvailable("no allocated cable forces")
    robots = list(forces)
    t = reduce(np.intersect1d, [forces[r][0] for r in robots])
    if not len(t):
        return NotAvailable("no common samples")
    units = []
    for r in robots:
        tr, mu = forces[r]
        mu = mu[np.searchsorted(tr, t)]
        with np.errstate(invalid="ignore", divide="ignore"):
            units.append(mu / np.linalg.norm(mu, axis=1, keepdims=True))
    smallest = math.inf
    for a, b in combinations(range(len(units)), 2):
        cos = np.clip(np.sum(units[a] * units[b], axis=1), -1.0, 1.0)
        smallest = min(smallest, float(np.nanmin(np.degrees(np.arccos(cos)))))
    return smallest


def _effort(run: Run) -> dict:
    commands = robot_frames(run, "command")
    out: dict = {}
    if run.robots:
        limits = [run.max_motor_force(r) for r in run.robots]
        out["thrust_limit_n"] = 4.0 * min(limits) if None not in limits else NotAvailable(NO_CONFIG)
    if not commands:
        reason = NotAvailable("no commands")
        return {**out, "thrust_peak_n": reason, "saturation_pct": reason}
    produced = robot_frames(run, "actuation") or commands
    out["thrust_peak_n"] = float(max(np.nanmax(g["thrust"].to_numpy()) for g in produced.values()))
    if run.config is None:
        return {**out, "saturation_pct": NotAvailable(NO_CONFIG)}
    saturated = sum(int(_saturated(run, r, g).sum()) for r, g in commands.items())
    out["saturation_pct"] = 100.0 * saturated / sum(len(g) for g in commands.values())
    return out


SENSING_KEYS = ("view_position_error_mm", "view_payload_error_mm", "view_payload_velocity_error_mps", "frame_age_ms")


def _sensing(run: Run) -> dict:
    """Each robot's view (what its controller got) against the truth at the same samples."""
    views, states = run.frames.get("view"), run.frames.get("state")
    if views is None or states is None:
        return dict.fromkeys(SENSING_KEYS, NotAvailable("no sensing in this run"))
    seen = views.merge(states, on=["t", "robot"], suffixes=("", "_true"))
    own = np.linalg.norm(seen[list(XYZ)].to_numpy() - seen[[f"{c}_true" for c in XYZ]].to_numpy(), axis=1)
    out = {"view_position_error_mm": 1000.0 * float(np.median(own)),
           "frame_age_ms": 1000.0 * float(np.median(views["t"].to_numpy() + run.window[0] - views["frame_time"].to_numpy()))}
    payload = run.frames.get("payload")
    if payload is None or views["px"].isna().all():
        reason = NotAvailable("no payload")
        return {**out, "view_payload_error_mm": reason, "view_payload_velocity_error_mps": reason}
    both = views.merge(payload, on="t", suffixes=("", "_payload"))
    position = both[["px", "py", "pz"]].to_numpy() - both[[f"{c}_payload" for c in XYZ]].to_numpy()
    velocity = both[["pvx", "pvy", "pvz"]].to_numpy() - both[[f"{c}_payload" for c in VELOCITY]].to_numpy()
    out["view_payload_error_mm"] = 1000.0 * float(np.nanmedian(np.linalg.norm(position, axis=1)))
    out["view_payload_velocity_error_mps"] = float(np.nanmedian(np.linalg.norm(velocity, axis=1)))
    return out


def _saturated(run: Run, robot: str, commands: pd.DataFrame) -> np.ndarray:
    """Per command sample: is any motor at 0 or at max_motor_force?"""
    top = run.max_motor_force(robot)
    tolerance = 1e-6 * top  # float32 firmware logs round 0.12 to 0.11999999731779099
    f = commands[["f1", "f2", "f3", "f4"]].to_numpy()
    return np.any((f <= tolerance) | (f >= top - tolerance), axis=1)


def _qp_rows(run: Run) -> pd.DataFrame | None:
    frame = run.frames.get("allocation")
    if frame is None:
        return None
    rows = frame[frame["method"] == "qp"]
    return rows if len(rows) else None


def _qp(run: Run) -> dict:
    keys = ("qp_solve_median_us", "qp_solve_p99_us", "qp_solve_max_us", "qp_failures")
    rows = _qp_rows(run)
    if rows is None:
        reason = "no allocations" if run.frames.get("allocation") is None else run.allocation_label
        return dict.fromkeys(keys, NotAvailable(reason))
    times = rows["solve_time_us"].to_numpy()
    times = times[np.isfinite(times)]
    out: dict = {}
    if len(times):
        out["qp_solve_median_us"] = float(np.median(times))
        out["qp_solve_p99_us"] = float(np.percentile(times, 99))
        out["qp_solve_max_us"] = float(np.max(times))
    else:
        out.update(dict.fromkeys(keys[:3], NotAvailable("no solve times")))
    # qp_failure events are written at the control rate, the allocation topic at the log rate
    events = run.frames.get("events")
    failures = int((events["kind"] == "qp_failure").sum()) if events is not None else 0
    out["qp_failures"] = failures if failures else int((rows["status"] != "solved").sum())
    return out


def robot_table(run: Run, settle: float = DEFAULT_SETTLE) -> pd.DataFrame:
    """One row per robot: ROBOT_COLUMNS (values may be NotAvailable)."""
    rows = {r: {} for r in run.robots}
    pairs = pair_distances(run)
    if pairs is not None:
        _, names, d = pairs
        closest = d.min(axis=1)
        for (a, b), value in zip(names, closest):
            for r in (a, b):
                rows[r]["min_distance_m"] = min(rows[r].get("min_distance_m", math.inf), float(value))
    cables = cable_angles(run)
    if cables is not None:
        t, robots, angles = cables
        for r, a in zip(robots, angles):
            rows[r]["cable_angle_max_deg"] = float(np.nanmax(a))
            after = a[t >= settle]
            if len(after):
                rows[r]["cable_angle_settled_deg"] = float(np.nanmean(after))
    shares = load_shares(run, settle)
    if isinstance(shares, dict):
        for r, share in shares.items():
            rows[r]["load_share_max_pct"] = share
    v = violations(run)
    if not isinstance(v, NotAvailable):
        for r, (_, values) in v.items():
            rows[r]["violation_max_mn"] = 1e3 * float(np.max(values))
    for r, g in robot_frames(run, "command").items():
        rows[r]["thrust_peak_n"] = float(np.nanmax(g["thrust"].to_numpy()))
        rows[r]["saturation_pct"] = 100.0 * float(_saturated(run, r, g).mean())
    qp = _qp_rows(run)
    if qp is not None:
        for r, g in qp.groupby("robot", sort=False):
            times = g["solve_time_us"].to_numpy()
            if np.isfinite(times).any():
                rows[str(r)]["qp_solve_median_us"] = float(np.nanmedian(times))
    frame = pd.DataFrame.from_dict(rows, orient="index", columns=[c.key for c in ROBOT_COLUMNS])
    frame.index.name = "robot"
    return frame.astype(object).where(frame.notna(), None)
