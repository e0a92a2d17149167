"""The hardware driver node: the rig on the graph, safely (a lifecycle node).

Lifecycle: *configure* opens the device and handshakes; *activate* starts
publishing the state and driving the motor; *deactivate* sends zero at
once and keeps it there; *cleanup* closes the device. The motor is driven
only while active.

A reader thread takes the device's samples as they come (the device sets the
rate), publishes each as ``/furuta/joint_states`` (stamped with the device's
sample time mapped onto the host clock, :mod:`furuta_driver.device_clock`,
or on arrival: ``stamp_source``) and
answers it with the output: the newest ``/furuta/command`` if the node is
active, nothing is latched and the command is fresh (the watchdog,
``command_timeout_s``), clipped to ``command_limit`` (which parameters can
lower but never raise above the read-only ``hardware_max_command``); zero
otherwise. The raw output is clipped again to ``hardware_max_command *
|output.scale|`` and to the output limit the device reported at the
handshake. A command is also sent the moment it arrives, so the loop adds no
sample of delay. A non-finite command gives zero and never reaches the wire.
Commands pass a :class:`~furuta_common.commands.CommandGate`: one answering
a state older than ``command_max_state_age_s`` when it arrives (a stalled
controller's backlog) is dropped and counted (``stale_commands``).

What maps the command to the motor and the sensors to the state
(``output.scale``, the calibration, the sources, ``top_range_rad``,
``velocity_cutoff_hz``) is fixed while active: changed while configured or
inactive, refused with the reason while active, except the driver's own
``~/calibrate_upright`` result.

Latches (zero output until ``~/reset``): the arm beyond ``arm_angle_limit``
and ``~/emergency_stop``. ``~/calibrate`` (inactive only) averages
``calibration_s`` of samples of the pendulum hanging still and sets the
offsets; ``~/calibrate_upright`` (active, balancing) gathers ``calibration_s``
of samples without holding up the commands and then sets the top sensor's
offset to its mean reading. A device that sends nothing for
``device_timeout_s`` is reported on ``/diagnostics``, gets zero output, and
is reconnected every ``reconnect_period_s``; corrupt frames are counted and
dropped.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from furuta_common import msgs, topics
from furuta_common.commands import CommandGate
from furuta_common.node_main import loop_priority, run_node
from furuta_common.qos import CONTROL_QOS, NEWEST_QOS, STATUS_QOS
from furuta_common.ros_params import NodeParameters

from .calibration import CalibrationError, StateEstimator, hanging_offsets, upright_offset
from .device_clock import DeviceClock
from .driver_params import DRIVER_TABLE, ESTIMATOR_INPUTS, calibration_from_values
from .link import DeviceInfo, DeviceLink, Sample
from .transport import TRANSPORTS, TransportError

REASON_COMMAND, REASON_INACTIVE, REASON_WATCHDOG, REASON_LATCHED, REASON_NAN = range(5)


class DriverNode(LifecycleNode):
    """The rig's driver (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("furuta_driver")
        self._lock = threading.Lock()
        self._active = False
        # The mapping rows refuse changes while active (ESTIMATOR_INPUTS).
        self.params = NodeParameters(self, DRIVER_TABLE, prepare=self._prepare,
                                     apply=self._apply, active=lambda: self._active)
        self.estimator: StateEstimator = self.params.derived
        self._link: Optional[DeviceLink] = None
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._latched: Optional[str] = None
        # The command in force (u, monotonic receipt) and its expiry; the state it
        # answered (stamp, its age when the command arrived; NaN: none named).
        self._gate = CommandGate(self.params["command_max_state_age_s"],
                                 self.params["command_timeout_s"])
        self._answered: tuple[float, float] = (math.nan, math.nan)
        self._state_age_max = math.nan       # the oldest answered state since the last report
        self._last_sample = -math.inf
        self._silent = False
        self._status = "unconfigured"
        self._stats = {"watchdog_zeros": 0, "nan_commands": 0, "reconnects": 0,
                       "limited": 0, "device_limited": 0}
        self._calibration: Optional[list] = None
        # ~/calibrate_upright: raw samples gathered by the device thread while
        # balancing, the outcome for the executor to apply, and what it says.
        self._upright: Optional[list] = None
        self._upright_outcome: Optional[tuple] = None
        self._upright_status = "not run"
        # The device thread wakes the executor with this once the outcome is in
        # (a fast polling timer was seen to delay the command callbacks).
        self._upright_done = self.create_guard_condition(self._finish_upright)
        self._device_clock = DeviceClock(drift_ppm=self.params["clock_drift_ppm"])
        self._state_pub = None
        # Output and diagnostics are plain publishers: they report in every state.
        self._output_pub = self.create_publisher(Float64MultiArray, topics.DRIVER_OUTPUT,
                                                 STATUS_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # One single-threaded executor on purpose: rclpy's MultiThreadedExecutor
        # (commands in their own callback group) delayed commands so much that
        # the watchdog cut in and the balance failed (echo p99 70 ms against 40 ms).
        self.create_subscription(Float64MultiArray, topics.COMMAND, self._on_command,
                                 NEWEST_QOS)
        self.create_service(Trigger, "~/emergency_stop", self._on_estop)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(Trigger, "~/calibrate", self._on_calibrate)
        self.create_service(Trigger, "~/calibrate_upright", self._on_calibrate_upright)
        self._diag_timer = self.create_timer(self.params["diagnostics_period_s"],
                                             self._publish_diagnostics)

    # ------------------------------------------------------------ parameters
    def _prepare(self, values: dict) -> StateEstimator:
        return StateEstimator(calibration_from_values(values), values["velocity_cutoff_hz"])

    def _apply(self, estimator: StateEstimator, changed: set) -> None:
        with self._lock:
            # A change elsewhere keeps the estimator in force: new filters would
            # restart the differentiated velocities from 0.
            if changed & ESTIMATOR_INPUTS:
                self.estimator = estimator
            self._gate.max_state_age_s = self.params["command_max_state_age_s"]
            self._gate.timeout_s = self.params["command_timeout_s"]
            link = self._link
        if "clock_drift_ppm" in changed:
            self._device_clock.drift = self.params["clock_drift_ppm"] * 1e-6
        if "output.scale" in changed and link is not None and link.info is not None:
            self._log_output_limit(link.info)

    def _log_output_limit(self, info: DeviceInfo) -> None:
        """Say which raw output limit is in force: the hardware maximum's or the device's."""
        calib, hw = self.estimator.calibration, self.params["hardware_max_command"]
        ours = calib.output_limit_raw(hw)
        if info.output_limit_raw < ours:
            self.get_logger().warning(
                f"the device's output limit {info.output_limit_raw:g} raw is below "
                f"hardware_max_command * |output.scale| = {ours:g} raw: the output is clipped "
                f"to +-{info.output_limit_raw:g} raw "
                f"(+-{info.output_limit_raw / abs(calib.output_scale):g} u)")
        else:
            self.get_logger().info(f"output limit +-{ours:g} raw (hardware_max_command {hw:g} "
                                   f"u); the device's is {info.output_limit_raw:g} raw")

    # ------------------------------------------------------------- lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        p = self.params
        if not p["device"]:
            self.get_logger().error("configure: no device (parameter 'device')")
            return TransitionCallbackReturn.FAILURE
        self._link = DeviceLink(TRANSPORTS[p["transport"]](p["device"], p["baud"]),
                                p["sample_period_s"])
        try:
            info = self._link.connect(p["handshake_timeout_s"])
            self._device_clock.reset()
        except TransportError as exc:
            self.get_logger().error(f"configure: {exc}")
            self._link = None
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info(f"device {p['device']}: id 0x{info.device_id:04x}, protocol "
                               f"{info.version}, {info.period_s * 1e3:.1f} ms, output limit "
                               f"{info.output_limit_raw:g} raw")
        self._log_output_limit(info)
        # Reliable with a short history, as the simulated plant's control input:
        # the controller takes the newest only, the estimator and recorder all.
        self._state_pub = self.create_lifecycle_publisher(JointState, topics.JOINT_STATES,
                                                          CONTROL_QOS)
        self._stop.clear()
        self._last_sample = time.monotonic()
        self._thread = threading.Thread(target=self._read_loop, name="device", daemon=True)
        self._thread.start()
        # after the device thread exists: it is the loop's path, and takes it too
        loop_priority(self, p["realtime_priority"])
        self._status = "configured"
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self._active = True
            self._gate.clear()                   # no stale command from before
            self._answered = (math.nan, math.nan)
        self.estimator.reset()
        self._status = "active"
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self._active = False
        self._send_zero()
        self._status = "inactive"
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._shutdown_device()
        if self._state_pub is not None:
            self.destroy_lifecycle_publisher(self._state_pub)
            self._state_pub = None
        self._status = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self._active = False
        self._shutdown_device()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        with self._lock:
            self._active = False
        self._shutdown_device()
        super().destroy_node()

    def _shutdown_device(self) -> None:
        self._send_zero()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._link is not None:
            self._link.close()
            self._link = None

    # --------------------------------------------------------------- output
    def _output(self, now: float) -> tuple[float, int, bool]:
        """(u to send, reason, limited) for now; call with the lock held."""
        if not self._active:
            return 0.0, REASON_INACTIVE, False
        if self._latched:
            return 0.0, REASON_LATCHED, False
        if not self._gate.fresh(now):
            return 0.0, REASON_WATCHDOG, False
        u = self._gate.u
        if not math.isfinite(u):
            return 0.0, REASON_NAN, False
        limit = min(self.params["command_limit"], self.params["hardware_max_command"])
        clipped = min(max(u, -limit), limit)
        return clipped, REASON_COMMAND, clipped != u

    def _raw_limit(self, link: DeviceLink, calib) -> float:
        """The raw output's bound: hardware_max_command * |output.scale|, or the device's."""
        device = link.info.output_limit_raw if link.info is not None else math.inf
        return calib.output_limit_raw(self.params["hardware_max_command"], device)

    def _send(self, now: float, applied_raw: float = math.nan) -> None:
        # Decided and written under one lock: a deactivate or an emergency stop
        # cannot be overtaken by an output decided before it.
        with self._lock:
            u, reason, limited = self._output(now)
            link, calib = self._link, self.estimator.calibration
            if link is None:
                return
            raw_limit = self._raw_limit(link, calib)
            raw = calib.output_raw(u)
            raw_sent = min(max(raw, -raw_limit), raw_limit)
            device_limited = raw_sent != raw
            if device_limited:
                u, limited = calib.output_u(raw_sent), True
            answered = self._answered if reason == REASON_COMMAND else (math.nan, math.nan)
            try:
                link.send_output(raw_sent, enable=reason == REASON_COMMAND)
            except TransportError as exc:
                self.get_logger().warning(f"sending the output: {exc}",
                                          throttle_duration_sec=1.0)
                return
        if reason == REASON_WATCHDOG:
            self._stats["watchdog_zeros"] += 1
        self._stats["limited"] += int(limited)
        self._stats["device_limited"] += int(device_limited)
        applied = calib.output_u(applied_raw) if math.isfinite(applied_raw) else math.nan
        self._publish(self._output_pub, msgs.float_array(
            [u, applied, float(reason), float(limited), raw_sent, applied_raw, raw_limit,
             *answered]))

    def _send_zero(self, reason: int = REASON_INACTIVE) -> None:
        with self._lock:
            link = self._link
            if link is None or not link.transport.is_open:
                return
            try:
                link.send_output(0.0, enable=False)
            except TransportError:
                return
            raw_limit = self._raw_limit(link, self.estimator.calibration)
        self._publish(self._output_pub, msgs.float_array(
            [0.0, math.nan, float(reason), 0.0, 0.0, math.nan, raw_limit, math.nan, math.nan]))

    def _publish(self, publisher, msg) -> None:
        """Publish unless the context is going down (SIGINT/SIGTERM races the device thread)."""
        if not self.context.ok():
            return
        try:
            publisher.publish(msg)
        except Exception:
            if self.context.ok():
                raise

    def _on_command(self, msg: Float64MultiArray) -> None:
        u, stamp = msgs.read_command(msg) if len(msg.data) else (math.nan, None)
        now = time.monotonic()
        now_s = self.get_clock().now().nanoseconds * 1e-9      # the clock states are stamped on
        age = CommandGate.age(stamp, now_s)
        if not math.isfinite(u):
            # A non-finite command is taken whatever it answers: it can only give zero.
            self._stats["nan_commands"] += 1
            stamp = None
        if math.isfinite(age) and not self._state_age_max >= age:    # NaN: none yet
            self._state_age_max = age
        with self._lock:
            # A NaN stamp (the controller's watchdog zero) answers no state: taken.
            taken = self._gate.offer(u, stamp, now_s, now)
            if taken:
                self._answered = (stamp if stamp is not None else math.nan, age)
        if not taken:
            self.get_logger().warning(
                f"command u={u:.4g} dropped: it answers a state {age * 1e3:.1f} ms old "
                f"(command_max_state_age_s {self._gate.max_state_age_s:g}); "
                f"{self._gate.stale} so far", throttle_duration_sec=1.0)
            return
        if self._active and self._link is not None and not self._silent:
            self._send(now)

    # ---------------------------------------------------------------- device
    def _read_loop(self) -> None:
        p = self.params
        while not self._stop.is_set() and self.context.ok():
            link = self._link
            if link is None:
                return
            if not link.transport.is_open:
                if self._stop.wait(p["reconnect_period_s"]):
                    return
                try:
                    link.connect(p["handshake_timeout_s"])
                    # Connected is not recovered: _silent clears with the first sample.
                    self._stats["reconnects"] += 1
                    self._device_clock.reset()      # a restarted device counts from 0 again
                    self._last_sample = time.monotonic()
                    self.estimator.reset()
                    self.get_logger().info("device answered the handshake again")
                    self._log_output_limit(link.info)      # a new device may have another
                except TransportError as exc:
                    self.get_logger().warning(f"reconnecting: {exc}", throttle_duration_sec=5.0)
                continue
            try:
                for sample in link.samples(0.005):
                    self._on_sample(sample)
            except TransportError as exc:
                self.get_logger().error(f"device: {exc}")
                link.close()
                continue
            except Exception as exc:      # never let the device thread die silently
                if not self.context.ok():
                    return
                self.get_logger().error(f"device thread: {type(exc).__name__}: {exc}; "
                                        "reconnecting")
                self._send_zero(REASON_LATCHED)
                link.close()
                continue
            if time.monotonic() - self._last_sample > p["device_timeout_s"]:
                if not self._silent:
                    self.get_logger().error(f"device silent for {p['device_timeout_s']} s: "
                                            "output zero, reconnecting")
                self._silent = True
                self._send_zero(REASON_WATCHDOG)
                link.close()

    def _on_sample(self, sample: Sample) -> None:
        self._last_sample = sample.received
        self._silent = False
        if self._calibration is not None:
            self._calibration.append(sample.raw)
        if self._upright is not None:
            self._gather_upright(sample.raw)
        # Arrival on the ROS clock: several frames of one read share their receipt.
        arrival = self.get_clock().now().nanoseconds - int(
            (time.monotonic() - sample.received) * 1e9)
        stamp = (self._device_clock.stamp(sample.device_time_us, arrival)
                 if self.params["stamp_source"] == "device" else arrival)
        with self._lock:
            estimator = self.estimator
        x = estimator.state(stamp * 1e-9, sample.raw)
        if not all(math.isfinite(v) for v in x):
            self._link.counts.invalid_samples += 1
            return
        if abs(x[2]) > self.params["arm_angle_limit"] and not self._latched:
            self._latched = f"arm angle {x[2]:.2f} rad beyond {self.params['arm_angle_limit']}"
            self.get_logger().error(f"latched: {self._latched}")
        if self._active and self._state_pub is not None:
            self._publish(self._state_pub, msgs.joint_state(stamp, x))
        self._send(sample.received, sample.applied_raw)

    # -------------------------------------------------------------- services
    def _on_estop(self, request, response):
        self._latched = "emergency stop"
        self._send_zero(REASON_LATCHED)
        self.get_logger().error("emergency stop: output latched to zero")
        response.success, response.message = True, "output latched to zero until ~/reset"
        return response

    def _on_reset(self, request, response):
        was, self._latched = self._latched, None
        with self._lock:
            self._gate.clear()
            self._answered = (math.nan, math.nan)
        response.success = True
        response.message = f"cleared: {was}" if was else "nothing was latched"
        return response

    def _on_calibrate(self, request, response):
        if self._active or self._link is None:
            response.success = False
            response.message = "calibrate only when configured and inactive (motor off)"
            return response
        self._calibration = []
        time.sleep(self.params["calibration_s"])
        raw, self._calibration = np.array(self._calibration), None
        try:
            offsets = hanging_offsets(self.estimator.calibration, raw)
        except CalibrationError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, reason = self._set_offsets(offsets)
        response.message = (f"offsets {', '.join(f'{v:.6g}' for v in offsets)} from "
                            f"{len(raw)} samples" if response.success else reason)
        return response

    def _set_offsets(self, offsets) -> tuple[bool, str]:
        """Set ``calibration.offset`` through the parameter table's checks: (ok, reason).

        The driver's own result: it passes the fixed-while-active rule (the
        upright calibration sets it while balancing; ``~/calibrate`` runs inactive).
        """
        with self.params.internal():
            result = self.set_parameters([Parameter("calibration.offset",
                                                    Parameter.Type.DOUBLE_ARRAY,
                                                    [float(v) for v in offsets])])[0]
        return result.successful, result.reason

    def _on_calibrate_upright(self, request, response):
        # Gathering must not block this executor: it is the one that takes the
        # controller's commands while the pendulum is balanced.
        if not self._active or self._latched or self._upright is not None:
            response.success = False
            response.message = ("calibrate_upright only while active and balancing, not "
                                "latched, one at a time")
            return response
        if self.params["theta_source"] == "360":
            response.success = False
            response.message = "theta_source is 360: the top sensor does not feed theta"
            return response
        self._upright_outcome = None
        self._upright = []
        self._upright_status = "gathering"
        response.success = True
        response.message = (f"gathering {self.params['calibration_s']} s while balancing; "
                            "calibration.offset[0] is set when done (log, /diagnostics "
                            "'upright_calibration')")
        return response

    def _gather_upright(self, raw: tuple) -> None:
        """Device thread: one more sample; the outcome once the window is full or spoilt."""
        self._upright.append(raw)
        needed = max(10, round(self.params["calibration_s"] / self.params["sample_period_s"]))
        if not self._active or self._latched:
            outcome = CalibrationError("the driver left active balancing while gathering")
        elif len(self._upright) >= needed:
            try:
                outcome = upright_offset(self.estimator.calibration, np.array(self._upright))
            except CalibrationError as exc:
                outcome = exc
        else:
            return
        self._upright, self._upright_outcome = None, outcome
        self._upright_done.trigger()

    def _finish_upright(self) -> None:
        outcome = self._upright_outcome
        if outcome is None:
            return
        self._upright_outcome = None
        if isinstance(outcome, CalibrationError):
            self._upright_status = f"refused: {outcome}"
            self.get_logger().error(f"calibrate_upright: {outcome}")
            return
        offset, sd = outcome
        offsets = list(self.params["calibration.offset"])
        old, offsets[0] = offsets[0], offset
        ok, reason = self._set_offsets(offsets)
        if ok:
            self._upright_status = (f"theta_top offset {offset:.6g} raw (sd {sd:.2g}; was "
                                    f"{old:.6g})")
            self.get_logger().info(f"calibrate_upright: {self._upright_status}")
        else:
            self._upright_status = f"refused: {reason}"
            self.get_logger().error(f"calibrate_upright: {reason}")

    # ----------------------------------------------------------- diagnostics
    def _publish_diagnostics(self) -> None:
        link = self._link
        now = time.monotonic()
        status = DiagnosticStatus(name="furuta_driver: device",
                                  hardware_id=self.params["device"] or "none")
        if link is None:
            status.level, status.message = DiagnosticStatus.WARN, "not configured"
        elif self._silent or not link.transport.is_open:
            status.level, status.message = DiagnosticStatus.ERROR, "device silent or unplugged"
        elif self._latched:
            status.level, status.message = DiagnosticStatus.WARN, f"latched: {self._latched}"
        else:
            status.level, status.message = DiagnosticStatus.OK, self._status
        values = dict(self._stats)
        values["state"] = self._status
        values["latched"] = self._latched or ""
        values["last_sample_age_s"] = f"{now - self._last_sample:.3f}"
        values["command_age_s"] = f"{now - self._gate.received:.3f}"
        values["stale_commands"] = self._gate.stale
        values["state_age_max_s"] = f"{self._state_age_max:.4f}"   # since the last report
        self._state_age_max = math.nan
        if link is not None:
            values["raw_output_limit"] = f"{self._raw_limit(link, self.estimator.calibration):g}"
        values["stamp_source"] = self.params["stamp_source"]
        values["clock_resyncs"] = self._device_clock.resets
        values["upright_calibration"] = self._upright_status
        if link is not None:
            values.update(vars(link.decoder.counts))
            values.update(vars(link.counts))
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._publish(self._diag_pub, array)


def main(args=None) -> int:
    return run_node(DriverNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
