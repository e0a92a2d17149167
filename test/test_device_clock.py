"""DeviceClock: device sample times onto the host clock, without the transport's jitter."""
import numpy as np
import pytest

from furuta_driver.device_clock import DeviceClock

H_US = 10_000                      # 10 ms samples
OFFSET_NS = 1_700_000_000_000_000_000


def _stream(n, *, drift_ppm=0.0, start_us=0, seed=0, burst_every=0):
    """Device times (us, wrapping) and arrivals (ns): exponential delays from 0.2 ms
    up, and every ``burst_every`` samples a 30 ms stall that delivers several frames
    in one read (the same arrival)."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    device_us = (start_us + k * H_US) % (1 << 32)
    true_ns = OFFSET_NS + (k * H_US * 1000) * (1.0 + drift_ppm * 1e-6)
    arrival = true_ns + 200_000 + rng.exponential(600_000, n)
    if burst_every:
        for b in range(burst_every, n - 4, burst_every):
            arrival[b:b + 4] = arrival[b + 3] + 30_000_000   # read together, late
    return device_us.astype(np.int64), true_ns, np.round(arrival).astype(np.int64)


def _stamps(clock, device_us, arrival):
    return np.array([clock.stamp(int(d), int(a)) for d, a in zip(device_us, arrival)])


@pytest.mark.parametrize("drift_ppm", [0.0, 80.0, -80.0])
def test_stamps_follow_the_device_and_not_the_transport_jitter(drift_ppm):
    device_us, true_ns, arrival = _stream(6000, drift_ppm=drift_ppm, burst_every=500)
    stamps = _stamps(DeviceClock(drift_ppm=200.0), device_us, arrival)
    error = stamps - true_ns
    settled = slice(200, None)
    jitter_arrival = np.std(np.diff(arrival)) / 1e6
    jitter_stamps = np.std(np.diff(stamps[settled])) / 1e6
    print(f"\ndrift {drift_ppm} ppm: interval std arrival {jitter_arrival:.3f} ms, "
          f"stamps {jitter_stamps:.4f} ms; stamp - true {error[settled].min() / 1e6:.3f} .. "
          f"{error[settled].max() / 1e6:.3f} ms")
    assert np.all(np.diff(stamps) > 0)
    # The least delay is 0.2 ms: stamps sit just above the truth, never below it,
    # and the stalls (30 ms late, 4 frames in one read) leave no mark.
    assert error[settled].min() >= 199_000
    assert error[settled].max() < 200_000 + 1_500_000
    assert jitter_stamps < jitter_arrival / 20


def test_the_32_bit_counter_wraps_without_a_step():
    start = (1 << 32) - 50 * H_US
    device_us, true_ns, arrival = _stream(200, start_us=start, seed=1)
    assert device_us[60] < device_us[40]                   # it did wrap
    clock = DeviceClock()
    stamps = _stamps(clock, device_us, arrival)
    assert clock.resets == 0
    steps = np.diff(stamps[20:])
    assert steps.min() > 9_000_000 and steps.max() < 11_000_000


def test_a_restarted_device_starts_the_offset_again_and_stamps_stay_monotonic():
    clock = DeviceClock()
    device_us, true_ns, arrival = _stream(300, start_us=5_000_000, seed=2)
    first = _stamps(clock, device_us, arrival)
    # The device restarts from 0 one period after its last sample.
    later_us, later_true, later_arrival = _stream(300, seed=3)
    shift = true_ns[-1] + H_US * 1000 - OFFSET_NS
    second = _stamps(clock, later_us, later_arrival + shift)
    assert clock.resets == 1
    assert second[0] > first[-1]
    error = second[50:] - (later_true[50:] + shift)
    assert 199_000 <= error.min() and error.max() < 1_500_000


def test_a_host_clock_step_forward_is_followed_after_the_resync_span():
    clock = DeviceClock(resync_s=0.5, resync_span_s=2.0)
    device_us, true_ns, arrival = _stream(1000, seed=4)
    arrival[400:] += 3_000_000_000                           # the host clock set 3 s ahead
    stamps = _stamps(clock, device_us, arrival)
    assert clock.resets == 1
    error_after = stamps[700:] - (true_ns[700:] + 3_000_000_000)
    assert error_after.min() >= 199_000 and error_after.max() < 1_500_000
    # Until then the stamps keep to the device's spacing (a stall is not a clock step).
    assert np.all(np.abs(np.diff(stamps[300:600]) - H_US * 1000) < 1_000_000)


def test_bad_settings_are_refused_with_their_values():
    with pytest.raises(ValueError, match="drift_ppm -1"):
        DeviceClock(drift_ppm=-1)
