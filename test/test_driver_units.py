"""The driver's pieces without ROS: protocol, calibration, velocity filter, device link.

The link tests talk to the device emulator over a real pseudo-terminal, as
the driver node does.
"""
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from furuta_driver import protocol as P
from furuta_driver.calibration import (Calibration, CalibrationError, StateEstimator,
                                       VelocityFilter, hanging_offsets, upright_offset)
from furuta_driver.driver_params import DRIVER_TABLE, calibration_from_values
from furuta_driver.link import DeviceLink, HandshakeError
from furuta_driver.transport import SerialTransport, TransportError


# ------------------------------------------------------------------ protocol
def test_crc_is_ccitt_false():
    """The checksum is CRC-16/CCITT-FALSE: its published check value."""
    assert P.crc16(b"123456789") == 0x29B1
    assert P.crc16(b"") == 0xFFFF


def test_frames_round_trip_for_every_type():
    """Every message type encodes and decodes to the same fields and sequence number."""
    examples = {P.HELLO: (1, 10000), P.HELLO_ACK: (1, 10000, 42, 10.0),
                P.COMMAND: (0.5, P.ENABLE),
                P.SAMPLE: (123456, 0.1, 3.0, -0.25, 0.5, 1.5, -2.0, 0.75, P.ENABLE)}
    decoder = P.FrameDecoder()
    stream = b"".join(P.encode(kind, seq, *values)
                      for seq, (kind, values) in enumerate(examples.items(), start=65534))
    frames = list(decoder.feed(stream))
    assert [f.type for f in frames] == list(examples)
    assert [f.seq for f in frames] == [65534, 65535, 0, 1]           # wraps at 16 bits
    for f, values in zip(frames, examples.values()):
        assert f.fields() == pytest.approx(values, rel=1e-6)
    assert decoder.counts.frames == 4 and decoder.counts.dropped_bytes == 0


def test_garbage_and_truncated_frames_are_dropped_and_counted():
    """Random bytes, a truncated frame and a flipped bit between good frames: only the
    good frames come out, byte by byte or at once, and the damage is counted."""
    rng = np.random.default_rng(3)
    good = [P.encode(P.SAMPLE, k, k, *([0.1 * k] * 6), 0.0, 0) for k in range(50)]
    stream = bytearray()
    for k, frame in enumerate(good):
        stream += frame
        if k % 7 == 3:
            stream += rng.integers(0, 256, 23, dtype=np.uint8).tobytes()
        if k % 11 == 5:
            stream += good[k][:len(good[k]) // 2]                # truncated copy
        if k % 13 == 7:
            bad = bytearray(good[k])
            bad[10] ^= 0x10                                      # one flipped bit
            stream += bad
    for chunks in (1, 7, len(stream)):
        decoder = P.FrameDecoder()
        out = []
        for i in range(0, len(stream), chunks):
            out += list(decoder.feed(bytes(stream[i:i + chunks])))
        assert [f.seq for f in out] == list(range(50)), chunks
        c = decoder.counts
        assert c.frames == 50
        assert c.crc_errors + c.bad_headers >= 4                 # the flipped bit frames
        assert c.dropped_bytes > 0


def test_an_unknown_payload_layout_is_refused():
    """A frame of a type without a layout, or of the wrong size, cannot be unpacked."""
    with pytest.raises(P.ProtocolError):
        P.encode(0x7F, 0)
    frame = P.Frame(P.SAMPLE, 0, b"\x00" * 3)
    with pytest.raises(P.ProtocolError):
        frame.fields()


# --------------------------------------------------------------- calibration
def _box() -> Calibration:
    return calibration_from_values(DRIVER_TABLE.resolve({
        "calibration.offset": [0.2, -0.1, 0.05, 0.01, 0.3, -0.02]}))


def test_known_raw_values_map_to_the_physical_values():
    """physical = scale * (raw - offset) per channel, and back."""
    box = _box()
    raw = np.array([1.2, 4.9, 0.55, 1.01, 0.8, 0.48])
    expected = np.array([0.1 * 1.0, 0.6283185307179586 * 5.0, 2.0 * 0.5, 1.0 * 1.0,
                         10.0 * 0.5, 2.0 * 0.5])
    np.testing.assert_allclose(box.physical(raw), expected, rtol=1e-12)
    np.testing.assert_allclose(box.raw(expected), raw, rtol=1e-12)
    assert box.output_raw(0.3) == pytest.approx(3.0)
    assert box.output_u(box.output_raw(-0.7)) == pytest.approx(-0.7)


def test_state_sources_follow_the_parameters():
    """theta from the top sensor near upright and the 360 sensor elsewhere (auto);
    velocities from the chosen sensor."""
    base = DRIVER_TABLE.resolve({})
    cal = calibration_from_values(base)
    up = cal.raw([0.05, 0.07, 1.0, 3.0, 2.0, -1.0])      # top and 360 disagree near upright
    down = cal.raw([0.6, 3.0, 1.0, 3.0, 2.0, -1.0])       # top saturated far from upright
    est = StateEstimator(cal, 30.0)
    assert est.state(0.0, up)[0] == pytest.approx(0.05)
    assert est.state(0.01, down)[0] == pytest.approx(3.0)
    for source, expected in (("a", 1.0), ("b", 3.0), ("mean", 2.0)):
        c = calibration_from_values({**base, "theta_dot_source": source, "theta_source": "360"})
        assert StateEstimator(c, 30.0).state(0.0, up)[1] == pytest.approx(expected)
    theta, _, phi, phi_dot = StateEstimator(cal, 30.0).state(0.0, up)
    assert (phi, phi_dot) == pytest.approx((2.0, -1.0))


def test_filtered_differentiation_follows_a_ramp_and_unwraps_theta():
    """A constant rate through the filter converges to the rate; across the +-pi seam too."""
    f = VelocityFilter(cutoff_hz=20.0, wrap=True)
    h, rate = 0.01, 2.5
    value = 0.0
    for k in range(200):
        angle = math.remainder(3.0 + rate * k * h, 2 * math.pi)   # crosses pi
        value = f.update(k * h, angle)
    assert value == pytest.approx(rate, rel=1e-6)
    # First-order response: after one sample the filter holds alpha of the step.
    g = VelocityFilter(cutoff_hz=20.0)
    g.update(0.0, 0.0)
    alpha = 1 - math.exp(-2 * math.pi * 20.0 * h)
    assert g.update(h, rate * h) == pytest.approx(alpha * rate)


def test_the_offset_routine_finds_an_injected_offset():
    """A box whose raw signals carry unknown offsets, the pendulum hanging still with
    sensor noise: the routine's offsets make it read pi, zero velocities and phi 0."""
    rng = np.random.default_rng(11)
    nominal = calibration_from_values(DRIVER_TABLE.resolve({}))
    injected = np.array([0.0, 0.137, -0.04, 0.025, 0.31, 0.06])
    truth = nominal.with_offsets(injected)
    physical = np.array([0.6, math.pi, 0.0, 0.0, 0.0, 0.0])
    raw = truth.raw(physical) + rng.normal(0.0, 1e-3, (300, 6))
    found = hanging_offsets(nominal, raw)
    np.testing.assert_allclose(found[1:], injected[1:], atol=5e-4)
    assert found[0] == nominal.offset[0]                    # the top sensor cannot see it
    fixed = nominal.with_offsets(found)
    reading = fixed.physical(raw).mean(axis=0)
    assert reading[1] == pytest.approx(math.pi, abs=1e-3)
    np.testing.assert_allclose(reading[2:], 0.0, atol=1e-3)
    # Motion during the routine is refused with the reason.
    moving = raw.copy()
    moving[:, 4] += np.linspace(0, 0.1, 300)
    with pytest.raises(CalibrationError, match="phi moved"):
        hanging_offsets(nominal, moving)
    with pytest.raises(CalibrationError, match="at least 10"):
        hanging_offsets(nominal, raw[:5])


def test_the_upright_offset_is_the_mean_top_reading_while_balancing():
    """Balancing around a true upright, the top sensor's mean raw reading is its offset."""
    rng = np.random.default_rng(2)
    cal = calibration_from_values(DRIVER_TABLE.resolve({}))
    true_theta = 0.004 * np.sin(np.linspace(0, 40 * math.pi, 4000))     # whole periods
    top = true_theta / cal.scale[0] + 0.083 + rng.normal(0, 0.002, true_theta.size)
    raw = np.zeros((top.size, 6))
    raw[:, 0] = top
    offset, sd = upright_offset(cal, raw)
    assert offset == pytest.approx(0.083, abs=2e-4)
    # Noise sd 0.002 raw over 4000 samples, plus the oscillation (0.04 raw amplitude).
    assert sd == pytest.approx(math.sqrt(0.002 ** 2 + 0.04 ** 2 / 2) / math.sqrt(4000), rel=0.1)


def test_the_upright_offset_refuses_a_pendulum_that_was_not_balanced():
    cal = calibration_from_values(DRIVER_TABLE.resolve({}))
    raw = np.zeros((100, 6))
    raw[60:, 0] = 0.5 / cal.scale[0]           # 0.5 rad: beyond the top range (0.3)
    with pytest.raises(CalibrationError, match="read 0.500 rad, outside its range"):
        upright_offset(cal, raw)
    with pytest.raises(CalibrationError, match="at least 10"):
        upright_offset(cal, raw[:5])


def test_a_command_limit_above_the_hardware_maximum_is_refused():
    """The limit can be lowered, never raised above the read-only hardware maximum."""
    from furuta_common.params import ParamError
    values = DRIVER_TABLE.resolve({"hardware_max_command": 0.6, "command_limit": 0.4})
    assert DRIVER_TABLE.check(values, {"command_limit": 0.2}, live=True)["command_limit"] == 0.2
    with pytest.raises(ParamError, match="hardware maximum"):
        DRIVER_TABLE.check(values, {"command_limit": 0.7}, live=True)
    with pytest.raises(ParamError):
        DRIVER_TABLE.check(values, {"hardware_max_command": 2.0}, live=True)


# --------------------------------------------------------- link over a pty
@pytest.fixture
def emulator(tmp_path):
    """The device emulator on a pty; yields (link path, extra args) and stops it."""
    procs = []

    def start(*args):
        link = tmp_path / f"dev{len(procs)}"
        proc = subprocess.Popen([sys.executable, "-m", "furuta_driver.emulator",
                                 "--link", str(link), *map(str, args)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(proc)
        line = proc.stdout.readline()
        assert line.startswith("device: "), (line, proc.stderr.read() if proc.poll() else "")
        return str(link)
    try:
        yield start
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            assert proc.returncode in (0, -9), proc.returncode


def _collect(link: DeviceLink, seconds: float, command=None):
    samples = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for s in link.samples(0.01):
            samples.append(s)
            if command is not None:
                link.send_output(*command)
    return samples


def test_the_link_handshakes_and_streams_at_the_devices_period(emulator):
    """HELLO / HELLO_ACK, then samples every 10 ms with the box's raw signals; a
    device with another period or nothing at the path is refused with the reason."""
    path = emulator()
    link = DeviceLink(SerialTransport(path), 0.01)
    info = link.connect(2.0)
    assert info.period_s == pytest.approx(0.01) and info.version == P.PROTOCOL_VERSION
    samples = _collect(link, 1.0)
    link.close()
    assert 80 <= len(samples) <= 110, len(samples)
    dt = np.diff([s.device_time_us for s in samples]) * 1e-6
    assert np.median(dt) == pytest.approx(0.01, abs=1e-6)
    cal = calibration_from_values(DRIVER_TABLE.resolve({}))
    theta_360 = cal.physical(samples[-1].raw)[1]
    assert theta_360 == pytest.approx(math.pi, abs=0.02)       # hanging at rest
    assert link.counts.sequence_gaps == 0
    with pytest.raises(HandshakeError, match="expects"):
        DeviceLink(SerialTransport(path), 0.005).connect(1.0)
    with pytest.raises(TransportError, match="cannot open"):
        DeviceLink(SerialTransport(str(path) + "_nothing"), 0.01).connect(0.5)


def test_commands_drive_the_emulated_arm_and_its_watchdog_zeroes_them(emulator):
    """A command turns the arm; the device reports what it applies, and it goes back to
    zero on its own when the commands stop (the device's watchdog, 0.1 s)."""
    link = DeviceLink(SerialTransport(emulator()), 0.01)
    link.connect(2.0)
    cal = calibration_from_values(DRIVER_TABLE.resolve({}))
    driven = _collect(link, 1.0, command=(cal.output_raw(0.05), True))
    after = _collect(link, 0.5)
    link.close()
    assert cal.output_u(driven[-1].applied_raw) == pytest.approx(0.05, rel=1e-6)
    phi = [cal.physical(s.raw)[4] for s in driven]
    assert phi[-1] - phi[0] > 0.05                                # the arm turned
    assert after[-1].applied_raw == 0.0
    quiet = [s for s in after if s.received - after[0].received > 0.15]
    assert quiet and all(s.applied_raw == 0.0 for s in quiet)


def test_a_nan_output_never_reaches_the_wire(emulator):
    """send_output with NaN sends zero, disabled."""
    link = DeviceLink(SerialTransport(emulator()), 0.01)
    link.connect(2.0)
    cal = calibration_from_values(DRIVER_TABLE.resolve({}))
    _collect(link, 0.3, command=(cal.output_raw(0.05), True))
    samples = _collect(link, 0.3, command=(math.nan, True))
    link.close()
    assert samples[-1].applied_raw == 0.0


def test_garbage_and_truncated_frames_from_the_device_are_counted_not_passed_on(emulator):
    """The emulator injects garbage every 5th and truncates every 7th sample: the link
    yields only whole samples, each a plausible hanging pendulum, and counts the rest."""
    link = DeviceLink(SerialTransport(emulator("--garbage-every", 5, "--truncate-every", 7)),
                      0.01)
    link.connect(2.0)
    samples = _collect(link, 2.0)
    link.close()
    cal = calibration_from_values(DRIVER_TABLE.resolve({}))
    assert len(samples) > 150
    for s in samples:
        p = cal.physical(s.raw)
        assert abs(p[1] - math.pi) < 0.05 and abs(p[4]) < 0.05
    counts = link.decoder.counts
    assert counts.crc_errors + counts.bad_headers > 10
    assert counts.dropped_bytes > 100
    assert link.counts.sequence_gaps >= 20                       # the truncated samples


def test_a_silent_device_yields_nothing_then_resumes(emulator):
    """Silent from 0.5 s for 0.7 s: no samples in that window, then the stream resumes."""
    link = DeviceLink(SerialTransport(emulator("--silent-at", 0.5, "--silent-for", 0.7)),
                      0.01)
    link.connect(2.0)
    start = time.monotonic()
    samples = _collect(link, 2.0)
    link.close()
    times = np.array([s.received - start for s in samples])
    gaps = np.diff(times)
    assert gaps.max() > 0.6
    assert times[-1] > 1.5
