# Defaults of the furuta_driver node, generated from its parameter table by
# `furuta params --write params`; do not edit, override in another file.
# transport: How the device is reached one of serial (read-only: set at start-up)
# device: Device path (a serial port, or the emulator's pty) (read-only: set at start-up)
# baud: Serial line speed [bit/s] range [1200, 12000000] (read-only: set at start-up)
# sample_period_s: The rig's sample period; the device must agree at the handshake [s] range [0.0005, 0.1] (read-only: set at start-up)
# realtime_priority: SCHED_FIFO priority every thread of the node's process takes at start, so that other programs cannot delay the loop (0: the normal scheduler). Needs CAP_SYS_NICE (root, or an rtprio limit); refused: a warning and the normal scheduler. Real time only: lockstep runs ignore it range [0, 98] (read-only: set at start-up)
# handshake_timeout_s: Wait for the device's HELLO_ACK [s] range [0.05, 30]
# device_timeout_s: No sample for this long: the device is silent; output zero, report, reconnect [s] range [0.005, 10]
# reconnect_period_s: Wait between reconnection attempts [s] range [0.01, 60]
# command_timeout_s: Watchdog: no command for this long gives zero output [s] range [0.001, 1]
# command_max_state_age_s: A command answering a state older than this when it arrives is dropped (a stalled controller's backlog) [s] range [0.001, 1]
# hardware_max_command: The rig's largest safe command [u] range [0.001, 100] (read-only: set at start-up)
# command_limit: Commands are clipped to +-this; never above hardware_max_command [u] range [0, 100]
# arm_angle_limit: Beyond |phi| the output latches to zero until the reset service [rad] range [0.1, 1000]
# calibration.scale: Per-channel scale of theta_top, theta_360, theta_dot_a, theta_dot_b, phi, phi_dot: physical = scale * (raw - offset) [rad or rad/s per raw unit] range [-1000000, 1000000] (fixed while active: deactivate to change)
# calibration.offset: Per-channel raw offset (same order) [raw unit] range [-1000000, 1000000] (fixed while active: deactivate to change)
# output.scale: Raw motor output per u [raw unit per u] range [-1000000, 1000000] (fixed while active: deactivate to change)
# theta_source: Which sensor gives theta (auto: the top sensor within top_range of upright, else the 360 degree sensor) one of top|360|auto (fixed while active: deactivate to change)
# theta_dot_source: Which signal gives theta_dot (diff: filtered differentiation of theta) one of a|b|mean|diff (fixed while active: deactivate to change)
# phi_dot_source: Which signal gives phi_dot one of sensor|diff (fixed while active: deactivate to change)
# top_range_rad: Half-width of the top sensor's valid range [rad] range [0.01, 3.14] (fixed while active: deactivate to change)
# velocity_cutoff_hz: Cut-off of the differentiation filter [Hz] range [0.1, 1000] (fixed while active: deactivate to change)
# stamp_source: What stamps a state (device: the device's sample time on the host's clock, free of transport jitter; arrival: when it arrived) one of device|arrival
# clock_drift_ppm: Device stamps: the largest drift between the device's clock and the host's [ppm] range [0, 10000]
# calibration_s: Samples averaged by the offset calibration service (pendulum hanging still) [s] range [0.1, 60]
# diagnostics_period_s: Period of the /diagnostics report [s] range [0.05, 60]
furuta_driver:
  ros__parameters:
    transport: serial
    device: ''
    baud: 921600
    sample_period_s: 0.01
    realtime_priority: 40
    handshake_timeout_s: 1.0
    device_timeout_s: 0.1
    reconnect_period_s: 0.5
    command_timeout_s: 0.025
    command_max_state_age_s: 0.02
    hardware_max_command: 1.0
    command_limit: 1.0
    arm_angle_limit: 50.0
    calibration:
      scale: [0.1, 0.6283185307179586, 2.0, 1.0, 10.0, 2.0]
      offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    output:
      scale: 10.0
    theta_source: auto
    theta_dot_source: a
    phi_dot_source: sensor
    top_range_rad: 0.3
    velocity_cutoff_hz: 30.0
    stamp_source: device
    clock_drift_ppm: 200.0
    calibration_s: 2.0
    diagnostics_period_s: 1.0
