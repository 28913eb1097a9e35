"""The radio budget of a flight: the packets a second that the config's rates ask of each
Crazyradio, against what one carries.

Each link exchanges one packet per radio transaction: the computer's packet out (a setpoint,
packed positions, or a null packet that only polls) and the robot's acknowledgement back,
which carries the robot's log data. A link therefore needs max(packets out, packets in)
transactions a second. A Crazyradio serves its links one transaction at a time, one per USB
round trip of about a millisecond (RADIO_CAPACITY), so the links that share a radio
(radio://N/...) share its budget.
"""

from __future__ import annotations

import math

from cabletrans_cli.config import TeamConfig
from cabletrans_cli.flight.mocap import ITEMS_PER_PACKET
from cabletrans_cli.flight.telemetry import block_periods

RADIO_CAPACITY = 1000.0  # transactions a second one Crazyradio carries (about one per ms)
WARN_SHARE = 0.8  # of the capacity: beyond it the flight warns


def link_packets(config: TeamConfig) -> tuple[float, float]:
    """(out, in) packets a second of one robot's link."""
    flight = config.flight
    position_packets = math.ceil((len(config.robots) + 1) / ITEMS_PER_PACKET)  # the team and the payload
    if config.has_rigid_payload:  # its pose per frame, its reference attitude with each setpoint
        position_packets += 1
    out = (2 if config.has_rigid_payload else 1) * flight.setpoint_rate + flight.mocap.rate * position_packets
    into = sum(1000.0 / ms for ms in block_periods(flight.log_rate).values())
    return out, into


def radio_load(config: TeamConfig) -> dict[str, tuple[list[str], float]]:
    """radio -> (its robots, transactions a second), for the radio:// robots."""
    out, into = link_packets(config)
    per_link = max(out, into)
    radios: dict[str, tuple[list[str], float]] = {}
    for robot in config.robots:
        uri = robot.uri or ""
        if not uri.startswith("radio://"):
            continue
        radio = uri.removeprefix("radio://").split("/", 1)[0]
        names, load = radios.get(radio, ([], 0.0))
        radios[radio] = (names + [robot.name], load + per_link)
    return radios


def warnings(config: TeamConfig) -> list[str]:
    """One sentence per radio the config asks too much of."""
    found = []
    for radio, (names, load) in radio_load(config).items():
        if load > WARN_SHARE * RADIO_CAPACITY:
            found.append(
                f"Crazyradio {radio} would carry about {load:,.0f} packets/s for {', '.join(names)} (one carries about "
                f"{RADIO_CAPACITY:,.0f}): lower flight.mocap.rate, flight.setpoint_rate or flight.log_rate, or give "
                "some robots another radio (radio://1/...)"
            )
    return found
