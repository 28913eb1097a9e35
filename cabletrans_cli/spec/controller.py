"""Spec section `controller`: implementation, allocation, gains and QP options."""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal, Optional

from pydantic import BeforeValidator, Field

from cabletrans_cli.spec.fields import (
    choice,
    finite_number,
    Gains3,
    Model,
    Number,
    Problem,
    show,
    whole_number,
    ZERO,
)

TrackingGains = Gains3(1e4)  # position, payload and cable gains, per axis
from cabletrans_cli.spec.messages import path_part

# ---------------------------------------------------------------------------------------------
# controller


class PayloadGains(Model):
    # Stiffer in z: with the reference acceleration in u_par, the robots' masses join the
    # payload's vertical inertia, so the vertical loop sees only m0 / (m0 + sum m_i cos^2) of it.
    kp: TrackingGains = (10.0, 10.0, 40.0)  # 1/s^2 (times payload mass)
    kd: TrackingGains = (7.0, 7.0, 25.0)  # 1/s
    ki: TrackingGains = ZERO  # 1/s^3


class CableGains(Model):
    kq: TrackingGains = (20.0, 20.0, 20.0)  # 1/s^2
    kw: TrackingGains = (10.0, 10.0, 10.0)  # 1/s


class PositionGains(Model):
    kp: TrackingGains = (7.0, 7.0, 7.0)  # 1/s^2 (times robot mass)
    kd: TrackingGains = (4.0, 4.0, 4.0)  # 1/s
    ki: TrackingGains = ZERO  # 1/s^3


class AttitudeGains(Model):
    kr: Gains3(100.0) = (0.01, 0.01, 0.01)  # N m/rad
    komega: Gains3(100.0) = (0.001, 0.001, 0.002)  # N m s/rad


class PayloadAttitudeGains(Model):
    kr: Gains3(100.0)  # N m/rad
    komega: Gains3(100.0)  # N m s/rad


class Gains(Model):
    payload: PayloadGains = PayloadGains()
    cable: CableGains = CableGains()
    position: PositionGains = PositionGains()
    attitude: AttitudeGains = AttitudeGains()
    # a rigid payload's attitude loop; null: 5 rad/s with damping 0.7 on its principal inertia
    payload_attitude: Optional[PayloadAttitudeGains] = None


class QpConfig(Model):
    """Options of the QP allocation; the defaults give the seed's plain QP (Eq. 9)."""

    # given: only each robot's `hyperplanes`; auto: those plus a separating hyperplane for
    # every pair of robots, recomputed each tick
    hyperplanes: Annotated[Literal["given", "auto"], choice("given", "auto")] = "given"
    # deg; how far past the bisecting plane each robot's cable must lean (auto hyperplanes),
    # measured in the plane of the payload force and the pair. Default:
    # asin(collision_distance / shortest cable): pairs stay 2 collision distances * cos(tilt)
    # apart, tilt being the cables' angle from the payload force.
    safety_angle: Optional[Annotated[float, BeforeValidator(finite_number), Field(gt=0, lt=90)]] = None
    smoothing: Number(0.0, 1e6) = 0.0  # lambda of lambda |mu - mu_previous|^2, dimensionless
    max_tension: Optional[Number(high=1e4, above=0.0)] = None  # N, per cable
    max_weight_share: Optional[Annotated[float, BeforeValidator(finite_number), Field(gt=0, le=1)]] = None
    tolerance: Number(1e-12, 1.0, above=0.0) = 1e-7  # N, solver tolerance (absolute and relative)
    max_iterations: Annotated[int, BeforeValidator(whole_number), Field(ge=1, le=1_000_000)] = 4000


_PARAM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\.[A-Za-z_][A-Za-z0-9_]*")


def _parameter_values(value: Any) -> Any:
    if not isinstance(value, dict):
        raise Problem(f"expected a mapping of parameter names to numbers (got {show(value)})")
    out = {}
    for key, item in value.items():
        if not isinstance(key, str) or not _PARAM_NAME.fullmatch(key):
            raise Problem(f"expected a parameter name group.name (got {show(key)})", path_part(str(key)))
        out[key] = finite_number(item)
    return out


class ControllerConfig(Model):
    # python: the reference controller in cabletrans_cli.control; firmware: the C code in
    # firmware/ (float32, what the Crazyflie runs), called through its Python bindings
    implementation: Annotated[Literal["python", "firmware"], choice("python", "firmware")] = "python"
    allocation: Annotated[Literal["min_norm", "qp"], choice("min_norm", "qp")] = "min_norm"
    payload_acceleration: Annotated[
        Literal["reference", "zero", "estimated"], choice("reference", "zero", "estimated")
    ] = "reference"
    # low-pass weights of the previous estimate: the payload velocity from each new payload
    # position received (with sensing; always on board), the acceleration (estimated) from
    # that velocity at each tick; 0: the bare difference quotient
    payload_velocity_filter: Number(0.0, 0.999) = 0.9
    payload_acceleration_filter: Number(0.0, 0.999) = 0.0
    gains: Gains = Gains()
    qp: QpConfig = QpConfig()
    # the firmware's own parameters by name (docs/firmware-interface.md) that no field above
    # sets: used by --implementation firmware, booted by the SITL, uploaded by fly
    firmware: Annotated[dict[str, float], BeforeValidator(_parameter_values)] = {}
