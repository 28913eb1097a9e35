"""Reference trajectories for the payload (or a single robot).

Every trajectory is a callable ``traj(t) -> Reference``. They are evaluated 500 times per
simulated second inside a loop that must run well faster than real time, so ``__call__`` uses
plain floats and ``math`` only; any numpy work happens once, in the constructors.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from typing import Any, NamedTuple, Optional, Protocol, Sequence

import numpy as np

from cabletrans_cli import vec3 as v
from cabletrans_cli.config import (
    CsvReference,
    Figure8Reference,
    HoverReference,
    ReferenceConfig,
    WaypointsReference,
)

Vec3 = tuple[float, float, float]
_ZERO: Vec3 = (0.0, 0.0, 0.0)


class AttitudeReference(NamedTuple):
    """What a rigid payload's attitude loop tracks: an attitude and its body rate."""

    attitude: tuple[float, float, float, float]  # body to world, (x, y, z, w)
    body_rate: Vec3  # rad/s, in the body frame of that attitude


class Reference(NamedTuple):
    position: Vec3  # m, world frame
    velocity: Vec3  # m/s
    acceleration: Vec3  # m/s^2
    yaw: float  # rad
    # a rigid payload's attitude at this time; None: the config's (reference.payload_attitude,
    # turning at reference.payload_rotation), as the trajectories leave it
    payload_attitude: Optional[AttitudeReference] = None


class Trajectory(Protocol):
    def __call__(self, t: float) -> Reference: ...


def _vec3(v: Sequence[float], what: str) -> Vec3:
    if len(v) != 3:
        raise ValueError(f"{what} must have 3 components (x, y, z), got {len(v)}")
    return (float(v[0]), float(v[1]), float(v[2]))


class Hover:
    """Hold one position at rest."""

    def __init__(self, position: Sequence[float], yaw: float = 0.0) -> None:
        # Built once: a hover reference never changes.
        self._ref = Reference(_vec3(position, "position"), _ZERO, _ZERO, float(yaw))

    def __call__(self, t: float) -> Reference:
        return self._ref


class Waypoints:
    """Rest-to-rest minimum-jerk segments between timed waypoints.

    Each segment is the quintic with zero velocity and acceleration at both ends, so the
    reference stops at every waypoint. Before the first time the first waypoint is held,
    after the last time the last one.
    """

    def __init__(
        self,
        times: Sequence[float],
        positions: Sequence[Sequence[float]],
        yaw: float = 0.0,
    ) -> None:
        if len(times) == 0:
            raise ValueError("waypoints need at least one entry")
        if len(times) != len(positions):
            raise ValueError(
                f"got {len(times)} waypoint times but {len(positions)} positions"
            )
        self._times = [float(t) for t in times]
        for k in range(1, len(self._times)):
            if not self._times[k] > self._times[k - 1]:
                raise ValueError(
                    f"waypoint times must increase strictly, but time[{k}] = "
                    f"{self._times[k]} follows {self._times[k - 1]}"
                )
        self._points = [_vec3(p, f"waypoint {k} position") for k, p in enumerate(positions)]
        self._yaw = float(yaw)
        # Endpoint holds are constant: precompute them.
        self._first = Reference(self._points[0], _ZERO, _ZERO, self._yaw)
        self._last = Reference(self._points[-1], _ZERO, _ZERO, self._yaw)
        # Per segment: start time, duration, start point, displacement.
        self._segments = [
            (
                self._times[k],
                self._times[k + 1] - self._times[k],
                self._points[k],
                tuple(b - a for a, b in zip(self._points[k], self._points[k + 1])),
            )
            for k in range(len(self._times) - 1)
        ]

    def __call__(self, t: float) -> Reference:
        times = self._times
        if t <= times[0]:
            return self._first
        if t >= times[-1]:
            return self._last
        t0, T, p0, d = self._segments[bisect_right(times, t) - 1]
        u = (t - t0) / T
        u2 = u * u
        u3 = u2 * u
        # s(u) = 10u^3 - 15u^4 + 6u^5 and its time derivatives.
        s = u3 * (10.0 - 15.0 * u + 6.0 * u2)
        ds = 30.0 * u2 * (1.0 - 2.0 * u + u2) / T
        dds = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) / (T * T)
        dx, dy, dz = d
        return Reference(
            (p0[0] + s * dx, p0[1] + s * dy, p0[2] + s * dz),
            (ds * dx, ds * dy, ds * dz),
            (dds * dx, dds * dy, dds * dz),
            self._yaw,
        )


class Figure8:
    """Figure-8 (lemniscate of Gerono) in the horizontal plane at constant height.

    x = cx + ax sin(phi), y = cy + ay sin(2 phi): ``amplitude`` is the peak offset from the
    centre along each axis, and the figure starts at the centre (phi = 0 at t = 0). With
    ``ramp`` > 0 the phase rate rises from 0 to 2 pi / period along a quintic smoothstep, so
    the reference starts at rest and velocity and acceleration stay continuous; without a
    ramp it starts at full speed. Before t = 0 the centre is held at rest.
    """

    def __init__(
        self,
        center: Sequence[float],
        amplitude: Sequence[float],
        period: float,
        ramp: float = 0.0,
        yaw: float = 0.0,
    ) -> None:
        if len(amplitude) != 2:
            raise ValueError(f"amplitude must be (ax, ay), got {len(amplitude)} values")
        if not period > 0.0:
            raise ValueError(f"period must be positive, got {period}")
        if not ramp >= 0.0:
            raise ValueError(f"ramp must be zero or positive, got {ramp}")
        self._c = _vec3(center, "center")
        self._ax = float(amplitude[0])
        self._ay = float(amplitude[1])
        self._w = 2.0 * math.pi / float(period)
        self._ramp = float(ramp)
        self._yaw = float(yaw)
        self._rest = Reference(self._c, _ZERO, _ZERO, self._yaw)

    def _phase(self, t: float) -> tuple[float, float, float]:
        """phi, dphi/dt, d2phi/dt2 at t >= 0."""
        w, R = self._w, self._ramp
        if t >= R:
            # The ramp covers half the phase a full-rate start would (integral of smoothstep
            # over [0, 1] is 1/2), hence the R/2 lag.
            return w * (t - 0.5 * R), w, 0.0
        u = t / R
        u2 = u * u
        u3 = u2 * u
        # rate = w * s(u), s the quintic smoothstep; phi is its integral.
        phi = w * R * u2 * u2 * (2.5 - 3.0 * u + u2)
        rate = w * u3 * (10.0 - 15.0 * u + 6.0 * u2)
        acc = w * 30.0 * u2 * (1.0 - 2.0 * u + u2) / R
        return phi, rate, acc

    def __call__(self, t: float) -> Reference:
        if t < 0.0:
            return self._rest
        phi, dphi, ddphi = self._phase(t)
        s1, c1 = math.sin(phi), math.cos(phi)
        s2, c2 = math.sin(2.0 * phi), math.cos(2.0 * phi)
        ax, ay = self._ax, self._ay
        cx, cy, cz = self._c
        dphi2 = dphi * dphi
        return Reference(
            (cx + ax * s1, cy + ay * s2, cz),
            (ax * c1 * dphi, 2.0 * ay * c2 * dphi, 0.0),
            (
                ax * (c1 * ddphi - s1 * dphi2),
                ay * (2.0 * c2 * ddphi - 4.0 * s2 * dphi2),
                0.0,
            ),
            self._yaw,
        )


class CsvTrajectory:
    """Sampled reference: each column interpolated linearly, clamped outside [t0, tN]."""

    def __init__(self, t: Any, pos: Any, vel: Any, acc: Any, yaw: float = 0.0) -> None:
        t = np.asarray(t, dtype=float).reshape(-1)
        arrays = {}
        for name, a in (("pos", pos), ("vel", vel), ("acc", acc)):
            a = np.asarray(a, dtype=float).reshape(-1, 3)
            if a.shape[0] != t.shape[0]:
                raise ValueError(f"{name} has {a.shape[0]} rows but t has {t.shape[0]}")
            arrays[name] = a
        if t.shape[0] == 0:
            raise ValueError("a sampled trajectory needs at least one row")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise ValueError("sample times must be finite and strictly increasing")
        self._yaw = float(yaw)
        # Python lists: indexing numpy scalars in __call__ would cost far more than the math.
        self._t = t.tolist()
        self._rows = np.hstack([arrays["pos"], arrays["vel"], arrays["acc"]]).tolist()
        self._first = self._ref(self._rows[0])
        self._last = self._ref(self._rows[-1])

    def _ref(self, r: Sequence[float]) -> Reference:
        return Reference((r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8]), self._yaw)

    @classmethod
    def from_rows(cls, rows: Sequence[Sequence[float]], yaw: float = 0.0) -> CsvTrajectory:
        """From rows of t, x, y, z, vx, vy, vz, ax, ay, az (the spec's csv reference, read and
        checked once when the spec is validated)."""
        data = np.asarray(rows, dtype=float).reshape(-1, 10)
        return cls(data[:, 0], data[:, 1:4], data[:, 4:7], data[:, 7:10], yaw=yaw)

    def __call__(self, t: float) -> Reference:
        ts = self._t
        if t <= ts[0]:
            return self._first
        if t >= ts[-1]:
            return self._last
        k = bisect_right(ts, t) - 1
        a = self._rows[k]
        b = self._rows[k + 1]
        w = (t - ts[k]) / (ts[k + 1] - ts[k])
        r = [x + w * (y - x) for x, y in zip(a, b)]
        return self._ref(r)


def make_trajectory(reference: ReferenceConfig) -> Trajectory:
    """The trajectory a config's reference describes."""
    if isinstance(reference, HoverReference):
        return Hover(reference.position, yaw=reference.yaw)
    if isinstance(reference, WaypointsReference):
        return Waypoints(reference.times, reference.positions, yaw=reference.yaw)
    if isinstance(reference, Figure8Reference):
        return Figure8(reference.center, reference.amplitude, reference.period, ramp=reference.ramp, yaw=reference.yaw)
    if isinstance(reference, CsvReference):
        return CsvTrajectory.from_rows(reference.rows, yaw=reference.yaw)
    raise TypeError(f"not a reference of a config: {reference!r}")


def reference_attitude(attitude, rate: Vec3, t: float):
    """A rigid payload's reference attitude at time t (s): `attitude` (x, y, z, w) turned at the
    steady body rate `rate` (rad/s) from t = 0."""
    return v.quat_integrate(attitude, rate, t) if any(rate) else attitude


def payload_attitude_at(reference: Reference, attitude, rate: Vec3, t: float) -> AttitudeReference:
    """What a rigid payload's attitude loop tracks at time t (s): the reference's own attitude
    (a flight's blend), else `attitude` (x, y, z, w) turned at the steady body rate `rate`
    (rad/s) from t = 0 (the config's reference.payload_attitude and payload_rotation)."""
    if reference.payload_attitude is not None:
        return reference.payload_attitude
    return AttitudeReference(reference_attitude(attitude, rate, t), rate)


def attitude_blend(start, goal, duration: float):
    """`tau -> AttitudeReference`: from attitude start to goal (x, y, z, w) at rest, the shorter
    way round about one axis, on the minimum-jerk profile of a position blend (procedure.min_jerk)
    over `duration` s; tau is the time since its start (s), clamped to [0, duration]."""
    angle = v.quat_turn(start, goal)  # rad, start's body frame; the axis stays put in the turning frame

    def at(tau: float) -> AttitudeReference:
        x = min(max(tau / duration, 0.0), 1.0) if duration > 0.0 else 1.0
        s = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
        ds = 30.0 * x * x * (1.0 - x) ** 2 / duration if duration > 0.0 else 0.0
        return AttitudeReference(v.quat_integrate(start, angle, s), v.scale(ds, angle))

    return at
