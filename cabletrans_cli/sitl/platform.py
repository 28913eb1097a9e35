"""The link, platform and memory ports of one virtual Crazyflie: echo and null packets (cflib's
ping and scan), version queries, the platform's arming command, the (empty) memory list."""

from __future__ import annotations

import struct

from cabletrans_cli.sitl import crtp
from cabletrans_cli.sitl.crtp import Packet
from cabletrans_cli.sitl.service import Counters, Malformed
from cabletrans_cli.sitl.supervisor import Supervisor

PROTOCOL_VERSION = 12  # the CRTP protocol of current firmware (supervisor port, TOC v2)
DEVICE_TYPE = b"CF21"


class Platform:
    def __init__(self, supervisor: Supervisor, counters: Counters, firmware_version: str, app_channel=None):
        """app_channel: (data, now) -> None, the app task's receiver (None: the image has none)."""
        self.supervisor = supervisor
        self.counters = counters
        self.firmware_version = firmware_version.encode("ascii")  # the release's tag, as the image reports it
        self.app_channel = app_channel

    def handle_link(self, pk: Packet, now: float):
        if pk.channel == crtp.LINK_ECHO:
            return [pk]
        if pk.channel == crtp.LINK_SOURCE:
            return [Packet(crtp.LINK, crtp.LINK_SOURCE, crtp.LINK_SOURCE_TEXT.ljust(crtp.MAX_DATA, b"\0"))]
        if pk.channel == crtp.LINK_NULL:
            return [Packet(crtp.LINK, crtp.LINK_NULL, b"")]
        return []  # sink: swallowed, as on board

    def handle_platform(self, pk: Packet, now: float):
        if pk.channel == crtp.PLATFORM_VERSION:
            command = pk.data[0]
            if command == crtp.VERSION_PROTOCOL:
                return [Packet(crtp.PLATFORM, pk.channel, bytes([command]) + struct.pack("<i", PROTOCOL_VERSION))]
            if command == crtp.VERSION_FIRMWARE:
                return [Packet(crtp.PLATFORM, pk.channel, bytes([command]) + self.firmware_version)]
            if command == crtp.VERSION_DEVICE_TYPE:
                return [Packet(crtp.PLATFORM, pk.channel, bytes([command]) + DEVICE_TYPE)]
            raise Malformed()
        if pk.channel == crtp.PLATFORM_COMMAND:
            if not pk.data:
                raise Malformed()
            if pk.data[0] == crtp.PLATFORM_ARMING and len(pk.data) >= 2:
                self.supervisor.request_arming(bool(pk.data[1]))
            return [pk]  # the firmware echoes platform commands
        if pk.channel == crtp.PLATFORM_APP and self.app_channel is not None:
            self.counters.app_packets += 1
            self.app_channel(pk.data, now)  # the out-of-tree build's app task takes it
            return []
        self.counters.unsupported += 1
        return []

    def handle_mem(self, pk: Packet, now: float):
        if pk.channel == crtp.MEM_INFO and pk.data[0] == crtp.MEM_INFO_COUNT:
            return [Packet(crtp.MEM, pk.channel, bytes([crtp.MEM_INFO_COUNT, 0]))]  # no memories
        self.counters.unsupported += 1
        return []
