"""CRTP as it travels over cflib's UDP driver: one packet per datagram.

Byte 0 is the header, (port << 4) | 0x0C | channel (bits 2-3 are set for the bootloader's
sake and carry nothing); up to 30 data bytes follow. Port and channel numbers below are the
Crazyflie firmware's.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

MAX_DATA = 30

# ports
CONSOLE = 0x0
PARAM = 0x2
COMMANDER = 0x3  # legacy roll/pitch/yawrate/thrust setpoints
MEM = 0x4
LOG = 0x5
LOCALIZATION = 0x6
GENERIC_COMMANDER = 0x7
HIGH_LEVEL = 0x8
SUPERVISOR = 0x9
PLATFORM = 0xD
LINK = 0xF

# link port channels; header 0xFF (port 15, channel 3) is the radio's null packet
LINK_ECHO, LINK_SOURCE, LINK_SINK, LINK_NULL = 0, 1, 2, 3
LINK_SOURCE_TEXT = b"Bitcraze Crazyflie"

# platform port
PLATFORM_COMMAND, PLATFORM_VERSION, PLATFORM_APP = 0, 1, 2
VERSION_PROTOCOL, VERSION_FIRMWARE, VERSION_DEVICE_TYPE = 0, 1, 2
PLATFORM_ARMING, PLATFORM_CRASH_RECOVERY = 1, 2

# TOC channel commands, shared by the param and log ports (version 2: 16-bit ids)
TOC_CHANNEL = 0
TOC_ITEM_V2, TOC_INFO_V2 = 2, 3

# param port
PARAM_READ, PARAM_WRITE, PARAM_MISC = 1, 2, 3
MISC_SET_BY_NAME, MISC_VALUE_UPDATED = 0, 1
MISC_GET_EXTENDED_TYPE, MISC_GET_DEFAULT, MISC_GET_EXTENDED_TYPE_V2, MISC_GET_DEFAULT_V2 = 2, 6, 7, 8

# log port
LOG_SETTINGS, LOG_DATA = 1, 2
LOG_CREATE, LOG_APPEND, LOG_DELETE, LOG_START, LOG_STOP, LOG_RESET = 0, 1, 2, 3, 4, 5
LOG_CREATE_V2, LOG_APPEND_V2, LOG_START_V2 = 6, 7, 8
LOG_MAX_BLOCKS = 16
LOG_MAX_OPS = 128
LOG_MAX_PAYLOAD = 26  # bytes of variables per block: 30 minus id and 3-byte timestamp

# memory port
MEM_INFO, MEM_INFO_COUNT = 0, 1

# localization port
LOC_POSITION, LOC_GENERIC, LOC_POSITION_PACKED = 0, 1, 2
LOC_EMERGENCY_STOP, LOC_EMERGENCY_STOP_WATCHDOG, LOC_EXT_POSE, LOC_EXT_POSE_PACKED = 3, 4, 8, 9

# generic commander: channel 0 setpoints by type, channel 1 meta commands
SETPOINT_CHANNEL, META_CHANNEL = 0, 1
SP_STOP, SP_VELOCITY_LEGACY, SP_ZDISTANCE_LEGACY, SP_CPPM, SP_ALTHOLD = 0, 1, 2, 3, 4
SP_HOVER_LEGACY, SP_FULL_STATE, SP_POSITION, SP_VELOCITY, SP_ZDISTANCE = 5, 6, 7, 8, 9
SP_HOVER, SP_MANUAL = 10, 11
META_NOTIFY_SETPOINT_STOP = 0

# high-level commander
HL_SET_GROUP_MASK, HL_TAKEOFF, HL_LAND, HL_STOP, HL_GO_TO = 0, 1, 2, 3, 4
HL_START_TRAJECTORY, HL_DEFINE_TRAJECTORY, HL_TAKEOFF_2, HL_LAND_2 = 5, 6, 7, 8
HL_TAKEOFF_WITH_VELOCITY, HL_LAND_WITH_VELOCITY, HL_SPIRAL, HL_GO_TO_2 = 9, 10, 11, 12
HL_START_TRAJECTORY_2 = 13

# supervisor
SUPERVISOR_INFO, SUPERVISOR_COMMAND = 0, 1
SUP_ARM, SUP_RECOVER, SUP_EMERGENCY_STOP, SUP_EMERGENCY_STOP_WATCHDOG = 0x01, 0x02, 0x03, 0x04
SUP_GET_STATE_BITFIELD = 0x0C
SUP_RESPONSE = 0x80

# errno values the firmware answers with
ENOENT, ENOEXEC, ENOMEM, EEXIST, EINVAL, E2BIG, EACCES = 2, 8, 12, 17, 22, 7, 13


class Packet(NamedTuple):
    port: int
    channel: int
    data: bytes

    @classmethod
    def decode(cls, datagram: bytes) -> "Packet | None":
        """None for what cannot be a CRTP packet (empty or longer than 31 bytes)."""
        if not 1 <= len(datagram) <= MAX_DATA + 1:
            return None
        header = datagram[0]
        return cls(header >> 4, header & 0x03, bytes(datagram[1:]))

    def encode(self) -> bytes:
        assert len(self.data) <= MAX_DATA, (self.port, self.channel, len(self.data))
        return bytes([(self.port & 0x0F) << 4 | 0x0C | (self.channel & 0x03)]) + self.data


def decompress_quaternion(comp: int) -> tuple[float, float, float, float]:
    """The firmware's quatdecompress: 2 bits for the largest component, then three 10-bit
    fields (sign bit and 9-bit magnitude in units of 1/sqrt(2)/511), last component lowest."""
    largest = comp >> 30
    q = [0.0, 0.0, 0.0, 0.0]
    total = 0.0
    for i in (3, 2, 1, 0):
        if i == largest:
            continue
        magnitude = comp & 0x1FF
        negative = (comp >> 9) & 1
        comp >>= 10
        value = math.sqrt(0.5) * magnitude / 511.0
        q[i] = -value if negative else value
        total += value * value
    q[largest] = math.sqrt(max(0.0, 1.0 - total))
    return q[0], q[1], q[2], q[3]


def unpack(fmt: str, data: bytes, offset: int = 0) -> tuple:
    """struct.unpack_from that insists on the exact length (extra bytes are malformed too)."""
    if struct.calcsize(fmt) != len(data) - offset:
        raise struct.error(f"expected {struct.calcsize(fmt)} bytes, got {len(data) - offset}")
    return struct.unpack_from(fmt, data, offset)
