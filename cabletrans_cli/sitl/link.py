"""The radio link of one virtual Crazyflie, as the robot sees it: who is at its other end, when
it last heard from them, and the streamed datagrams a lossy link loses (`--drop`)."""

from __future__ import annotations

import math
import random

from cabletrans_cli.firmware import app_channel
from cabletrans_cli.sitl import crtp
from cabletrans_cli.sitl.crtp import Packet
from cabletrans_cli.sitl.service import LINK_TIMEOUT, Counters, Events


class Link:
    def __init__(self, drop: float, rng: random.Random, counters: Counters, events: Events):
        self.drop = drop  # share of streamed datagrams lost in each direction
        self.rng = rng
        self.counters = counters
        self.events = events
        self.client = None  # (host, port) of the last sender of a well-formed packet
        self.last_rx = -math.inf  # s
        self.muted_until = -math.inf  # s; see SitlServer.mute

    def loses(self) -> bool:
        """Whether a streamed datagram is lost on the way (counted when it is)."""
        if self.drop > 0.0 and self.rng.random() < self.drop:
            self.counters.dropped += 1
            return True
        return False

    def belongs_to_another(self, sender, now: float) -> bool:
        """Whether the link is another sender's: its client was heard within LINK_TIMEOUT. A
        client that goes silent for that long is gone, and the next sender may connect."""
        return self.client is not None and sender != self.client and now - self.last_rx <= LINK_TIMEOUT

    def heard(self, sender, now: float) -> None:
        """A well-formed packet from a sender the link does not belong to another makes it the
        link's other end (a reconnecting client comes from a new port, once the old one has
        been silent for LINK_TIMEOUT); garbage from anyone does not take the link over."""
        if self.client != sender or now - self.last_rx > LINK_TIMEOUT:
            self.events.add(now, "link_up", client=f"{sender[0]}:{sender[1]}")
        self.client = sender
        self.last_rx = now


def is_streamed_in(pk: Packet) -> bool:
    """Traffic a lossy link may lose without a client noticing: setpoints, positions, pings.
    Requests and their answers are never dropped (the radio retries them; UDP cannot)."""
    if pk.port in (crtp.COMMANDER, crtp.GENERIC_COMMANDER):
        return pk.channel == crtp.SETPOINT_CHANNEL
    if is_position(pk):
        return True
    if pk.port == crtp.PLATFORM and pk.channel == crtp.PLATFORM_APP:
        return True  # a rigid payload's reference attitude, streamed with the setpoints
    return pk.port == crtp.LINK and pk.channel == crtp.LINK_ECHO


def is_position(pk: Packet) -> bool:
    """External positions and poses, its own or packed ones of the team and the payload, and a
    rigid payload's pose on the app channel."""
    if pk.port == crtp.PLATFORM:
        return pk.channel == crtp.PLATFORM_APP and pk.data[:1] == bytes([app_channel.PAYLOAD_POSE])
    if pk.port != crtp.LOCALIZATION:
        return False
    if pk.channel in (crtp.LOC_POSITION, crtp.LOC_POSITION_PACKED):
        return True
    return pk.channel == crtp.LOC_GENERIC and pk.data[:1] in (bytes([crtp.LOC_EXT_POSE]), bytes([crtp.LOC_EXT_POSE_PACKED]))


def is_streamed_out(pk: Packet) -> bool:
    return pk.port == crtp.LINK and pk.channel == crtp.LINK_ECHO
