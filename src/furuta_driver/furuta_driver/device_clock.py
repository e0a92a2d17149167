"""Stamps from the device's clock: its sample times mapped onto the host's clock.

A SAMPLE carries the time the device took it (a 32-bit microsecond counter
that wraps every 71.6 min). Its arrival on the host is that time plus a
fixed offset between the clocks plus a transport delay that is never
negative and jitters (serial buffering, USB polling, a loaded host, several
frames read at once). Stamping on arrival puts that jitter into every
interval; stamping with ``device time + offset`` does not, if the offset is
the *least* delay seen, the lower envelope of ``arrival - device time``.

The envelope may rise only as fast as the clocks can drift apart
(``drift_ppm``), so a burst of late samples never moves it up, while an
earlier-than-ever arrival moves it down at once. It starts afresh when the
device's time goes backwards (the device restarted), when told to (a
reconnect), and when every sample has been later than the envelope by over
``resync_s`` for ``resync_span_s`` of device time (the host clock was set
forward). Stamps never go backwards.
"""
from __future__ import annotations

from typing import Optional

_WRAP_US = 1 << 32


class DeviceClock:
    """Maps device sample times (us, wrapping) to host stamps (ns).

    Parameters
    ----------
    drift_ppm
        Largest rate, in parts per million, at which the device's clock and
        the host's may drift apart (a crystal: tens of ppm).
    resync_s
        A delay above the envelope by more than this (s) counts as a host
        clock step, if it lasts ``resync_span_s`` (s of device time).
    resync_span_s
        See ``resync_s``; longer than any stall the driver lives through
        (its ``device_timeout_s`` closes and resets the link first).
    """

    def __init__(self, *, drift_ppm: float = 200.0, resync_s: float = 0.5,
                 resync_span_s: float = 2.0) -> None:
        if drift_ppm < 0.0 or resync_s <= 0.0 or resync_span_s <= 0.0:
            raise ValueError(f"DeviceClock: drift_ppm {drift_ppm} must be >= 0, resync_s "
                             f"{resync_s} and resync_span_s {resync_span_s} > 0")
        self.drift = drift_ppm * 1e-6
        self.resync_ns = int(resync_s * 1e9)
        self.resync_span_ns = int(resync_span_s * 1e9)
        self.resets = 0
        self._last_stamp_ns: Optional[int] = None
        self.reset()

    def reset(self) -> None:
        """Forget the offset (the next sample starts it again); stamps stay monotonic."""
        self._raw_us: Optional[int] = None
        self._device_ns = 0                    # unwrapped device time since the reset
        self._envelope_at_ns = 0               # device time the envelope was last moved to
        self._offset_ns: Optional[float] = None
        self._late_since_ns: Optional[int] = None

    @property
    def offset_ns(self) -> Optional[float]:
        """The current offset, host minus device time (ns); None before a sample."""
        return self._offset_ns

    def stamp(self, device_time_us: int, arrival_ns: int) -> int:
        """The host stamp (ns) of a sample the device took at ``device_time_us``.

        ``arrival_ns`` is when it arrived, on the clock the stamps are wanted on.
        """
        if self._raw_us is not None:
            step_us = (device_time_us - self._raw_us) % _WRAP_US
            if step_us >= _WRAP_US // 2:           # backwards: the device restarted
                self.resets += 1
                self.reset()
            else:
                self._device_ns += step_us * 1000
                self._raw_us = device_time_us
        if self._raw_us is None:
            self._raw_us, self._device_ns = device_time_us, 0
            self._offset_ns, self._envelope_at_ns = float(arrival_ns), 0
        delay = arrival_ns - self._device_ns
        risen = self._offset_ns + self.drift * (self._device_ns - self._envelope_at_ns)
        self._envelope_at_ns = self._device_ns
        if delay <= risen:
            self._offset_ns, self._late_since_ns = float(delay), None
        else:
            self._offset_ns = risen
            if delay - risen <= self.resync_ns:
                self._late_since_ns = None
            elif self._late_since_ns is None:
                self._late_since_ns = self._device_ns
            elif self._device_ns - self._late_since_ns >= self.resync_span_ns:
                self.resets += 1
                self._offset_ns, self._late_since_ns = float(delay), None
        stamp = int(round(self._device_ns + self._offset_ns))
        if self._last_stamp_ns is not None and stamp <= self._last_stamp_ns:
            stamp = self._last_stamp_ns + 1
        self._last_stamp_ns = stamp
        return stamp
