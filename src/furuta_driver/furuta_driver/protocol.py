"""The serial protocol between the driver and the rig's microcontroller (no rclpy).

Every message is one frame, little-endian::

    offset  size  field
    0       2     sync bytes 0xA5 0x5A
    2       1     protocol version (PROTOCOL_VERSION)
    3       1     message type
    4       2     sequence number, uint16, wraps; each side counts its own frames
    6       1     payload length N (at most MAX_PAYLOAD)
    7       N     payload
    7+N     2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 2 .. 6+N

Messages (payload layouts as ``struct`` formats):

==========  =====  =========  ==================================================
type        code   direction  payload
==========  =====  =========  ==================================================
HELLO       0x01   host->dev  ``<BI``: host's protocol version, requested sample
                              period in microseconds
HELLO_ACK   0x81   dev->host  ``<BIIf``: device's protocol version, its sample
                              period (us), device id, output limit (raw units)
COMMAND     0x02   host->dev  ``<fB``: motor output (raw units, volts on the
                              seed's box), flags (bit 0: enable)
SAMPLE      0x82   dev->host  ``<I6ffB``: device time (us, wraps), the six raw
                              signals in CHANNELS order, the output the device
                              applies now (raw), status flags (bit 0: output
                              enabled, bit 1: the device's own stop)
==========  =====  =========  ==================================================

The handshake: the host sends HELLO until a HELLO_ACK with the same protocol
version arrives; a different version is refused. The device streams SAMPLE
frames at its period and applies the newest COMMAND; it zeroes its output if
no COMMAND arrives for its own watchdog time (the driver has one too).

:class:`FrameDecoder` takes bytes as they come and yields whole frames; it
resynchronises on the sync bytes after garbage, and a frame with a bad CRC,
version or length is dropped and counted, never returned.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Iterator

SYNC = b"\xa5\x5a"
PROTOCOL_VERSION = 1
MAX_PAYLOAD = 64
HEADER = struct.Struct("<2sBBHB")     # sync, version, type, seq, length
CRC = struct.Struct("<H")

HELLO, HELLO_ACK, COMMAND, SAMPLE = 0x01, 0x81, 0x02, 0x82

#: The seed's six measured signals, in the order a SAMPLE carries them: the
#: pendulum angle from the high-resolution top sensor (valid near upright)
#: and from the 360-degree sensor, two pendulum velocity signals, the arm
#: angle and the arm velocity.
CHANNELS = ("theta_top", "theta_360", "theta_dot_a", "theta_dot_b", "phi", "phi_dot")

PAYLOADS = {
    HELLO: struct.Struct("<BI"),
    HELLO_ACK: struct.Struct("<BIIf"),
    COMMAND: struct.Struct("<fB"),
    SAMPLE: struct.Struct("<I6ffB"),
}

ENABLE = 0x01


class ProtocolError(ValueError):
    """A frame could not be built or a payload does not fit its type."""


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value 0x29B1 for b'123456789')."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


@dataclass(frozen=True)
class Frame:
    """A decoded frame: its type, sequence number and payload bytes."""

    type: int
    seq: int
    payload: bytes

    def fields(self) -> tuple:
        """The payload unpacked by its type's layout."""
        layout = PAYLOADS.get(self.type)
        if layout is None or layout.size != len(self.payload):
            raise ProtocolError(f"frame type 0x{self.type:02x} with {len(self.payload)} "
                                "payload bytes has no layout")
        return layout.unpack(self.payload)


def encode(kind: int, seq: int, *values) -> bytes:
    """One frame of type ``kind`` with its payload packed from ``values``."""
    layout = PAYLOADS.get(kind)
    if layout is None:
        raise ProtocolError(f"unknown frame type 0x{kind:02x}")
    payload = layout.pack(*values)
    body = HEADER.pack(SYNC, PROTOCOL_VERSION, kind, seq & 0xFFFF, len(payload))[2:] + payload
    return SYNC + body + CRC.pack(crc16(body))


@dataclass
class DecoderCounts:
    """What the decoder saw besides good frames."""

    frames: int = 0
    crc_errors: int = 0
    bad_headers: int = 0          # wrong version or impossible length
    dropped_bytes: int = 0        # bytes skipped while looking for a frame


@dataclass
class FrameDecoder:
    """Bytes in, whole checked frames out."""

    counts: DecoderCounts = field(default_factory=DecoderCounts)
    _buffer: bytearray = field(default_factory=bytearray)

    def feed(self, data: bytes) -> Iterator[Frame]:
        """Add ``data`` and yield every complete, valid frame now in the buffer."""
        self._buffer += data
        buf = self._buffer
        while True:
            start = buf.find(SYNC)
            if start < 0:
                keep = 1 if buf.endswith(SYNC[:1]) else 0
                self.counts.dropped_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                return
            if start:
                self.counts.dropped_bytes += start
                del buf[:start]
            if len(buf) < HEADER.size:
                return
            _, version, kind, seq, length = HEADER.unpack_from(buf)
            if version != PROTOCOL_VERSION or length > MAX_PAYLOAD:
                self.counts.bad_headers += 1
                self._skip(buf)
                continue
            end = HEADER.size + length + CRC.size
            if len(buf) < end:
                return
            (crc,) = CRC.unpack_from(buf, HEADER.size + length)
            if crc != crc16(bytes(buf[2:HEADER.size + length])):
                self.counts.crc_errors += 1
                self._skip(buf)
                continue
            payload = bytes(buf[HEADER.size:HEADER.size + length])
            del buf[:end]
            self.counts.frames += 1
            yield Frame(kind, seq, payload)

    def _skip(self, buf: bytearray) -> None:
        # Past this sync only: a real frame may start inside the bad one.
        self.counts.dropped_bytes += 2
        del buf[:2]
