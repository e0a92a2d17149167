"""Byte transports between the driver and a device (no rclpy).

A transport moves bytes; framing is :mod:`furuta_driver.protocol`'s. One is
here now, the serial line (pyserial; a pseudo-terminal works the same, which
is how the device emulator is reached). Another kind (a DAQ card's driver, a
UDP socket) slots in beside it by implementing :class:`Transport` and adding
itself to :data:`TRANSPORTS`.
"""
from __future__ import annotations

import abc
from typing import Callable


class TransportError(OSError):
    """The device cannot be opened, read or written; the message says which and why."""


class Transport(abc.ABC):
    """An open-able byte channel to one device."""

    @abc.abstractmethod
    def open(self) -> None:
        """Open the channel; raises :class:`TransportError`."""

    @abc.abstractmethod
    def close(self) -> None:
        """Close the channel (idempotent)."""

    @abc.abstractmethod
    def read(self, timeout_s: float) -> bytes:
        """Whatever bytes arrive within ``timeout_s`` (b'' if none); raises TransportError."""

    @abc.abstractmethod
    def write(self, data: bytes) -> None:
        """Send ``data``; raises :class:`TransportError`."""

    @property
    @abc.abstractmethod
    def is_open(self) -> bool:
        """Whether the channel is open."""


class SerialTransport(Transport):
    """A serial port (or a pseudo-terminal) through pyserial.

    Parameters
    ----------
    port : str
        Device path, e.g. ``/dev/ttyACM0`` or the emulator's ``/dev/pts/N``.
    baud : int
        Line speed, bits/s (a pty ignores it).
    """

    def __init__(self, port: str, baud: int = 921600) -> None:
        self.port = port
        self.baud = baud
        self._serial = None

    def open(self) -> None:
        import serial
        try:
            self._serial = serial.Serial(self.port, self.baud, timeout=0, write_timeout=0.05)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._serial = None
            raise TransportError(f"cannot open {self.port}: {exc}") from None

    def close(self) -> None:
        if self._serial is not None:
            try:
                self._serial.close()
            except OSError:
                pass
            self._serial = None

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    def read(self, timeout_s: float) -> bytes:
        import serial
        if self._serial is None:
            raise TransportError(f"{self.port} is not open")
        try:
            self._serial.timeout = timeout_s
            first = self._serial.read(1)
            if not first:
                return b""
            return first + self._serial.read(self._serial.in_waiting)
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"reading {self.port}: {exc}") from None

    def write(self, data: bytes) -> None:
        import serial
        if self._serial is None:
            raise TransportError(f"{self.port} is not open")
        try:
            self._serial.write(data)
        except (serial.SerialException, serial.SerialTimeoutException, OSError) as exc:
            raise TransportError(f"writing {self.port}: {exc}") from None


#: Transport kinds by the driver's ``transport`` parameter.
TRANSPORTS: dict[str, Callable[..., Transport]] = {"serial": SerialTransport}
