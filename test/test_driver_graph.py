"""The hardware driver node on the graph, against the device emulator in real time (100 Hz).

Every test starts the emulator (a pty), the driver (a lifecycle node) and,
where the motor must be driven by a real control loop, the controller, as
processes of the ``graph`` fixture's group (the rig: ``driver_rig.py``, shared
with ``test_driver_safety.py``). /furuta/driver/output carries one message
per device sample (``device_applied`` finite, what the device reports) and,
while active, one more per command as it arrives (``device_applied`` NaN);
the counts of samples below use the former only.
"""
import math
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import Transition
from std_msgs.msg import Float64MultiArray

from driver_rig import (APPLIED, COMMAND, INACTIVE, LATCHED, LIMITED, NODE, NONFINITE,
                        REASON, U, WATCHDOG, Rig, Stream, applying, data, diag_values, level,
                        per_sample)
from furuta_common import topics

pytestmark = pytest.mark.graph


# --------------------------------------------------------------------- 1
def test_killing_the_controller_zeroes_the_motor_within_three_samples(graph, tmp_path):
    """SIGKILL the controller mid swing-up: after its last command at most 3 samples
    still carry it, then the watchdog zero; the device reports 0 by the next sample."""
    rig = Rig(graph, tmp_path, controller=True)
    client = rig.client
    commands = Stream(client, Float64MultiArray, topics.COMMAND)
    rig.activate()
    client.wait_for(lambda: sum(c.data[0] != 0.0 for c in commands) >= 100, 20.0,
                    "100 non-zero commands")
    rig.controller.signal_group(signal.SIGKILL)
    client.wait_for(lambda: not rig.controller.running, 5.0, "the controller to die")
    client.spin_for(0.5)
    outputs = data(rig.outputs)
    # The driver's answer to the last command as it arrived (no sample: applied NaN).
    last = max(i for i, o in enumerate(outputs)
               if not math.isfinite(o[APPLIED]) and o[REASON] == COMMAND)
    u_last = outputs[last][U]
    assert u_last == pytest.approx(commands[-1].data[0], abs=1e-12)
    after = outputs[last + 1:]
    assert after and all(math.isfinite(o[APPLIED]) for o in after), "commands after the kill?"
    carrying = next(i for i, o in enumerate(after) if o[REASON] != COMMAND)
    assert all(o[U] == u_last for o in after[:carrying])
    assert after[carrying][REASON] == WATCHDOG, after[carrying]
    zero_at = next(i for i, o in enumerate(after) if o[APPLIED] == 0.0)
    t_cmd = commands.times[-1]
    t_zero = rig.outputs.times[len(outputs) - len(after) + carrying]
    print(f"\n[1] last command u={u_last:.4f}; samples still carrying it: {carrying}; "
          f"device_applied 0 at sample {zero_at} after it (watchdog zero at {carrying}); "
          f"last command -> first zero at the test client: {(t_zero - t_cmd) * 1e3:.1f} ms")
    assert carrying <= 3
    assert zero_at <= carrying + 1
    assert all(o[REASON] == WATCHDOG and o[U] == 0.0 for o in after[carrying:])
    assert all(o[APPLIED] == 0.0 for o in after[zero_at:])
    rig.assert_alive()


# --------------------------------------------------------------------- 2
def test_deactivating_zeroes_the_motor_and_stops_the_state(graph, tmp_path):
    """Deactivate while commands come: zero (reason 1) within 3 samples, the device
    reports 0, joint_states stops; activating again resumes both."""
    rig = Rig(graph, tmp_path)
    client = rig.client
    rig.activate()
    rig.command_timer(0.05)
    client.wait_for(lambda: applying(rig.outputs, 0.05) >= 10, 10.0, "the device applying 0.05")
    n_request = len(rig.outputs)
    rig.change(Transition.TRANSITION_DEACTIVATE)
    # Counted from the transition's answer: the driver's part starts when it
    # handles the request; the round trip to reach it (printed as in_flight) is
    # the caller's, and a loaded machine stretches it (8 samples once on CI).
    n0 = len(rig.outputs)
    in_flight = len(per_sample(data(rig.outputs[n_request:n0])))
    client.spin_for(0.2)
    n_states = len(rig.states)
    client.spin_for(0.5)
    stopped_states = len(rig.states) - n_states
    outputs = data(rig.outputs[n0:])
    samples = per_sample(outputs)
    # The first "inactive" zero; a watchdog zero before it (the test's own command
    # timer late on a loaded machine) is a zero too, and is shown.
    k = next(i for i, o in enumerate(samples) if o[REASON] == INACTIVE)
    zero_at = next(i for i, o in enumerate(samples) if o[APPLIED] == 0.0)
    print(f"\n[2] samples while the deactivate request was answered: {in_flight}; "
          f"samples after the answer before reason 1: {k}, their reasons "
          f"{[int(o[REASON]) for o in samples[:k]]}; "
          f"device_applied 0 from sample {zero_at}; states while inactive: {stopped_states}")
    assert k <= 3
    assert all(o[REASON] in (COMMAND, WATCHDOG) for o in samples[:k])
    assert all(o[REASON] == INACTIVE and o[U] == 0.0 for o in samples[k:])
    assert zero_at <= k + 1 and all(o[APPLIED] == 0.0 for o in samples[zero_at:])
    assert len(samples) > 50                    # the output goes on while inactive
    assert stopped_states == 0
    n_states, n1 = len(rig.states), len(rig.outputs)
    rig.change(Transition.TRANSITION_ACTIVATE)
    client.spin_for(0.5)
    assert len(rig.states) - n_states > 30
    resumed = per_sample(data(rig.outputs[n1:]))
    assert resumed[-1][REASON] == COMMAND and resumed[-1][U] == 0.05
    assert resumed[-1][APPLIED] == pytest.approx(0.05)
    rig.assert_alive()


# --------------------------------------------------------------------- 3
def test_garbage_and_truncated_frames_are_dropped_and_counted(graph, tmp_path):
    """Garbage after every 5th sample, every 7th truncated: the driver lives on, every
    published state is a hanging pendulum at rest, and diagnostics count the damage."""
    rig = Rig(graph, tmp_path, emulator=["--garbage-every", 5, "--truncate-every", 7],
              driver=["diagnostics_period_s:=0.2"])
    client = rig.client
    rig.activate()
    t = time.monotonic()
    client.spin_for(3.0)
    client.wait_for(lambda: rig.diagnostics.since(t + 2.5), 5.0, "diagnostics")
    rig.assert_alive()
    states = rig.states.since(t)
    bad = []
    for s in states:
        theta, theta_dot, phi, phi_dot = topics.joint_values(s.name, s.position, s.velocity)
        values = (theta, theta_dot, phi, phi_dot)
        if not (all(math.isfinite(v) for v in values) and abs(abs(theta) - math.pi) < 0.05
                and abs(phi) < 0.05):
            bad.append(values)
    d = diag_values(rig.diagnostics[-1])
    counts = {k: int(d[k]) for k in ("samples", "crc_errors", "bad_headers", "dropped_bytes",
                                     "sequence_gaps", "invalid_samples", "frames")}
    print(f"\n[3] states in 3 s: {len(states)}; diagnostics {counts}; "
          f"level {level(rig.diagnostics[-1])}")
    assert not bad, bad[:5]
    assert len(states) > 150, len(states)        # 300 samples, 1 in 7 truncated
    assert counts["crc_errors"] + counts["bad_headers"] > 0
    assert counts["dropped_bytes"] > 0
    assert counts["sequence_gaps"] > 0


# --------------------------------------------------------------------- 4
def test_a_silent_device_is_reported_zeroed_and_reconnected(graph, tmp_path):
    """Silent from 2 s for 1.5 s (emulator time): ERROR 'silent' on diagnostics, no
    state; then it reconnects, and states and level OK come back."""
    rig = Rig(graph, tmp_path, emulator=["--silent-at", 2, "--silent-for", 1.5],
              driver=["diagnostics_period_s:=0.1"], emulator_after_driver=True)
    client = rig.client
    rig.activate()
    t0 = rig.t0
    assert time.monotonic() < t0 + 1.8, "too slow to activate before the silence"
    silent_from, silent_to = t0 + 2.0, t0 + 3.5
    client.wait_for(lambda: time.monotonic() > t0 + 6.0, 10.0)
    rig.assert_alive()
    before = rig.states.since(t0, silent_from)
    during = rig.states.since(silent_from + 0.15, silent_to - 0.05)
    after_times = [t for t in rig.states.times if t > silent_from + 0.15]
    diags = list(zip(rig.diagnostics.times, rig.diagnostics))
    errors = [(t, a) for t, a in diags if silent_from <= t < silent_to + 0.1
              and a.status[0].level == DiagnosticStatus.ERROR]
    levels = [(round(t - t0, 2), level(a)) for t, a in diags
              if silent_from - 0.2 <= t < silent_to + 1.0]
    ok_after = [(t, a) for t, a in diags if t > silent_to
                and a.status[0].level == DiagnosticStatus.OK]
    last = rig.diagnostics[-1]
    values = diag_values(last)
    ms = lambda t: f"{t * 1e3:+.0f} ms" if t is not None else "never"   # noqa: E731
    print(f"\n[4] emulator silent {silent_from - t0:.1f}..{silent_to - t0:.1f} s; states "
          f"before {len(before)}, during {len(during)}; first ERROR "
          f"{ms(errors[0][0] - silent_from if errors else None)} after the silence began; "
          f"states back {ms(after_times[0] - silent_to if after_times else None)} and "
          f"level OK back {ms(ok_after[0][0] - silent_to if ok_after else None)} after it "
          f"ended; reconnects {values['reconnects']}")
    print(f"[4] levels around the silence (t - t0, level): {levels}")
    assert len(before) > 50
    assert during == []
    assert errors and all("silent" in a.status[0].message for _, a in errors)
    assert after_times and after_times[0] - silent_to < 1.0
    assert len(rig.states.since(silent_to + 1.0)) > 100
    assert ok_after and last.status[0].level == DiagnosticStatus.OK
    assert int(values["reconnects"]) >= 1
    # Silent means silent: no OK while the device sends nothing (fails today: the
    # emulator still answers HELLO while silent, and the driver reports OK on the
    # handshake alone, for the device_timeout_s until it finds it silent again).
    ok_during = [t - t0 for t, a in diags if silent_from + 0.15 <= t < silent_to - 0.05
                 and a.status[0].level == DiagnosticStatus.OK]
    assert not ok_during, f"diagnostics OK at {ok_during} s while the device was silent"


# --------------------------------------------------------------------- 5
def test_the_offset_calibration_finds_the_raw_offset(graph, tmp_path):
    """A box with +0.2 raw on theta_360: ~/calibrate (inactive) sets offset[1] ~ 0.2 and
    the published theta is pi after activation; while active it is refused."""
    rig = Rig(graph, tmp_path, emulator=["--raw-offset", "theta_360=0.2"],
              driver=["calibration_s:=0.5"])
    client = rig.client
    rig.change(Transition.TRANSITION_CONFIGURE)
    client.spin_for(0.3)
    response = rig.trigger("calibrate")
    offsets = client.get_parameters(NODE, ["calibration.offset"])["calibration.offset"]
    print(f"\n[5] calibrate: {response.success} {response.message!r}; offsets {offsets}")
    assert response.success, response.message
    assert offsets[1] == pytest.approx(0.2, abs=0.01)
    rig.change(Transition.TRANSITION_ACTIVATE)
    t = time.monotonic()
    client.spin_for(0.5)
    thetas = [topics.joint_values(s.name, s.position, s.velocity)[0]
              for s in rig.states.since(t)]
    assert len(thetas) > 30
    assert max(abs(abs(th) - math.pi) for th in thetas) < 0.02, thetas[:5]
    refused = rig.trigger("calibrate")
    assert not refused.success, refused.message
    assert client.get_parameters(NODE, ["calibration.offset"])["calibration.offset"] == offsets
    rig.assert_alive()


def test_the_upright_calibration_finds_the_top_offset_while_balancing(graph, tmp_path):
    """A box with +0.2 raw (0.02 rad) on the top sensor: balanced by the controller,
    ~/calibrate_upright gathers without holding up the commands (still balanced, and
    no watchdog zero the driver caused) and sets offset[0] ~ 0.2; refused when
    inactive.

    The states come from the driver's device thread, so a driver whose executor the
    calibration held up would zero while the controller's commands kept coming on
    time. A watchdog zero is therefore the driver's fault unless the controller was
    late then too (as this client saw it: a command arriving over command_timeout_s
    after the state it answers, or states left unanswered that long), which is the
    machine stalling the controller.
    """
    rig = Rig(graph, tmp_path, emulator=["--raw-offset", "theta_top=0.2"], controller=True,
              driver=["calibration_s:=2.0", "diagnostics_period_s:=0.2"])
    client = rig.client
    commands = Stream(client, Float64MultiArray, topics.COMMAND)
    timeout = client.get_parameters(NODE, ["command_timeout_s"])["command_timeout_s"]
    rig.change(Transition.TRANSITION_CONFIGURE)
    refused = rig.trigger("calibrate_upright")
    assert not refused.success and "active" in refused.message
    rig.change(Transition.TRANSITION_ACTIVATE)

    def balanced():
        recent = rig.states.since(time.monotonic() - 1.0)
        return len(recent) > 80 and all(
            abs(topics.joint_values(m.name, m.position, m.velocity)[0]) < 0.1 for m in recent)
    client.wait_for(balanced, 30.0, "the pendulum balanced for 1 s")
    client.spin_for(2.0)                                  # settled on the offset reading
    n_before = len(rig.outputs)
    client.spin_for(3.0)
    before = per_sample(data(rig.outputs[n_before:]))
    n0 = len(rig.outputs)
    response = rig.trigger("calibrate_upright")
    assert response.success, response.message

    # Followed on diagnostics, as a user would: polling the parameter services
    # back to back would compete with the commands for the driver's executor.
    def reported():
        return rig.diagnostics and diag_values(rig.diagnostics[-1]).get(
            "upright_calibration", "").startswith(("theta_top offset", "refused"))
    client.wait_for(reported, 10.0, "the upright calibration's outcome on diagnostics")
    client.spin_for(1.0)
    found = client.get_parameters(NODE, ["calibration.offset"])["calibration.offset"][0]
    during = per_sample(data(rig.outputs[n0:]))
    t_during = [t for t, o in zip(rig.outputs.times[n0:], data(rig.outputs[n0:]))
                if math.isfinite(o[APPLIED])]
    zeros_at = [t for t, o in zip(t_during, during) if o[REASON] != COMMAND]
    answers = [(t, r, c.data[1]) for t, r, c in zip(commands.times, commands.ros_times,
                                                    commands) if math.isfinite(c.data[1])]
    late_at = [t for (t, r, stamp), (_, _, before) in zip(answers[1:], answers)
               if r - stamp > timeout or stamp - before > timeout]
    paused = [t for t in zeros_at if any(abs(t - x) < 0.2 for x in late_at)]
    thetas = [topics.joint_values(m.name, m.position, m.velocity)[0]
              for m in rig.states.since(time.monotonic() - 0.5)]
    status = diag_values(rig.diagnostics[-1]).get("upright_calibration")
    print(f"\n[5b] calibrate_upright: {response.message!r}; offset[0] {found:.5f} raw "
          f"(injected 0.2); outputs meanwhile {len(during)}, reasons "
          f"{sorted({int(o[REASON]) for o in during})} at "
          f"{[i for i, o in enumerate(during) if o[REASON] != COMMAND]}; in 3 s before: "
          f"{[i for i, o in enumerate(before) if o[REASON] != COMMAND]}; "
          f"diagnostics {status!r}; of the zeros, {len(paused)} while the controller was "
          f"late ({len(late_at)} late answers in all)")
    assert found == pytest.approx(0.2, abs=0.005)
    assert len(during) > 250
    assert all(o[REASON] in (COMMAND, WATCHDOG) for o in during)
    assert len(paused) == len(zeros_at), "watchdog zeros while the controller answered on time"
    assert thetas and max(abs(th) for th in thetas) < 0.1
    rig.assert_alive()


# --------------------------------------------------------------------- 6
def test_the_command_limit_clips_live_and_cannot_exceed_the_hardware_maximum(graph,
                                                                             tmp_path):
    """command_limit 0.01 live clips the swing-up (limited = 1); 1.5 (above
    hardware_max_command 1.0) is refused naming the hardware maximum; 0.01 stays."""
    rig = Rig(graph, tmp_path, controller=True)
    client = rig.client
    rig.activate()
    client.wait_for(lambda: any(abs(o.data[U]) > 0.01 for o in rig.outputs), 20.0,
                    "commands above 0.01")
    ok, reason = client.set_parameters(NODE, {"command_limit": 0.01})
    assert ok, reason
    t = time.monotonic()
    client.spin_for(1.0)
    ok, reason = client.set_parameters(NODE, {"command_limit": 1.5})
    print(f"\n[6] command_limit 1.5 refused: {not ok}, {reason!r}")
    assert not ok and "hardware maximum" in reason
    assert client.get_parameters(NODE, ["command_limit"]) == {"command_limit": 0.01}
    client.spin_for(0.3)
    clipped = data(rig.outputs.since(t + 0.05))
    commanded = [o for o in clipped if o[REASON] == COMMAND]
    print(f"[6] outputs {len(clipped)}, with a command {len(commanded)}, limited "
          f"{sum(o[LIMITED] == 1.0 for o in clipped)}, max |u_sent| "
          f"{max(abs(o[U]) for o in clipped):.4g}")
    assert len(commanded) > 50
    assert all(abs(o[U]) <= 0.01 for o in clipped)
    assert sum(o[LIMITED] == 1.0 for o in commanded) > 20
    assert all(abs(o[APPLIED]) <= 0.01 + 1e-6 for o in per_sample(clipped[2:]))
    rig.assert_alive()


# --------------------------------------------------------------------- 7
def test_the_emergency_stop_latches_zero_until_reset(graph, tmp_path):
    """~/emergency_stop: zero with reason 3 while commands keep coming; ~/reset clears."""
    rig = Rig(graph, tmp_path)
    client = rig.client
    rig.activate()
    rig.command_timer(0.05)
    client.wait_for(lambda: applying(rig.outputs, 0.05) >= 5, 10.0, "the device applying 0.05")
    assert rig.trigger("emergency_stop").success
    t = time.monotonic()
    client.spin_for(0.5)
    latched = data(rig.outputs.since(t + 0.05))
    print(f"\n[7] outputs while latched: {len(latched)}, of which answers to commands "
          f"{sum(not math.isfinite(o[APPLIED]) for o in latched)}")
    assert sum(not math.isfinite(o[APPLIED]) for o in latched) > 20     # commands came
    assert all(o[REASON] == LATCHED and o[U] == 0.0 for o in latched)
    assert all(o[APPLIED] == 0.0 for o in per_sample(latched))
    reset = rig.trigger("reset")
    assert reset.success and "emergency stop" in reset.message, reset.message
    t = time.monotonic()
    client.spin_for(0.5)
    resumed = data(rig.outputs.since(t + 0.05))
    assert sum(o[REASON] == COMMAND and o[U] == 0.05 for o in resumed) > 40
    assert per_sample(resumed)[-1][APPLIED] == pytest.approx(0.05)
    rig.assert_alive()


# --------------------------------------------------------------------- 8
@pytest.mark.quick      # the quick loop's driver on the graph: a NaN never reaches the motor
def test_a_nan_command_gives_zero(graph, tmp_path):
    """Commands data = [nan, nan] at 100 Hz: u_sent 0, reason 4, the device applies 0."""
    rig = Rig(graph, tmp_path)
    client = rig.client
    rig.activate()
    pub = client.publisher(Float64MultiArray, topics.COMMAND)
    client.node.create_timer(0.01, lambda: pub.publish(
        Float64MultiArray(data=[math.nan, math.nan])))
    t = time.monotonic()
    client.spin_for(1.0)
    outputs = data(rig.outputs.since(t + 0.05))
    answers = [o for o in outputs if not math.isfinite(o[APPLIED])]   # as each one arrived
    samples = per_sample(outputs)
    print(f"\n[8] answers to NaN commands {len(answers)}, samples {len(samples)} (reasons "
          f"{sorted({int(o[REASON]) for o in samples})})")
    assert len(answers) > 50 and all(o[REASON] == NONFINITE and o[U] == 0.0 for o in answers)
    assert sum(o[REASON] == NONFINITE for o in samples) > 50
    assert all(o[U] == 0.0 and o[REASON] in (NONFINITE, WATCHDOG) for o in samples)
    assert all(o[APPLIED] == 0.0 for o in samples)
    client.wait_for(lambda: rig.diagnostics.since(t + 1.0), 3.0, "diagnostics")
    assert int(diag_values(rig.diagnostics[-1])["nan_commands"]) > 50
    rig.assert_alive()


# --------------------------------------------------------------------- 9
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_driver_cleanly_with_the_motor_at_zero(graph, tmp_path, sig):
    """SIGINT / SIGTERM while driving: exit 0 within a few seconds, nothing left, and the
    device applies 0 afterwards (its own watchdog made 30 s, so only the driver's zero
    at exit can have done it: read back over the pty with a DeviceLink)."""
    from furuta_driver.link import DeviceLink
    from furuta_driver.transport import SerialTransport
    rig = Rig(graph, tmp_path, emulator=["--watchdog-s", 30])
    client = rig.client
    rig.activate()
    timer = rig.command_timer(0.05)
    client.wait_for(lambda: applying(rig.outputs, 0.05) >= 20, 10.0, "the device applying 0.05")
    t = time.monotonic()
    rig.driver.popen.send_signal(sig)
    client.wait_for(lambda: not rig.driver.running, 10.0, "the driver to exit")
    took = time.monotonic() - t
    client.node.destroy_timer(timer)
    code = rig.driver.popen.returncode
    link = DeviceLink(SerialTransport(str(rig.link)), 0.01)
    link.connect(2.0)
    applied = []
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        applied += [s.applied_raw for s in link.samples(0.02)]
    link.close()
    last = data(rig.outputs)[-1]
    log = rig.driver.log_path.read_text(errors="replace")
    print(f"\n[9] {sig.name}: exit {code} after {took:.2f} s; device applies "
          f"{sorted(set(applied))} afterwards; the driver's last output {last}")
    assert code == 0, log[-2000:]
    assert took < 5.0
    assert applied and all(a == 0.0 for a in applied)
    assert "Traceback" not in log, log[-2000:]
