# Defaults of the furuta_sim node, generated from its parameter table by
# `furuta params --write params`; do not edit, override in another file.
# clock_mode: realtime: a wall timer at h; lockstep: advance once the command for the sample arrived, publish /clock one of realtime|lockstep (read-only: set at start-up)
# sample_period_s: Sample period h of the plant [s] range [0.0005, 0.1]
# substeps: Runge-Kutta steps per sample period range [1, 1000]
# lockstep_timeout_s: Lockstep: wall time to wait for a command before advancing with the last one held [s] range [0.001, 60]
# command_max_state_age_s: Real time: a command answering a state older than this when it arrives is dropped (a stalled controller's backlog) [s] range [0.0005, 10]
# command_timeout_s: Real time: the command in force gives way to u = 0 this long after it arrived (a dead or stalled controller) [s] range [0.001, 10]
# start_held: Start paused at t = 0 (real time: silent) until a hold release arrives on /furuta/sim/hold_until (read-only: set at start-up)
# seed: Seed of the sensor noise generator range [0, 2147483647] (read-only: set at start-up)
# realtime_priority: SCHED_FIFO priority every thread of the node's process takes at start, so that other programs cannot delay the loop (0: the normal scheduler). Needs CAP_SYS_NICE (root, or an rtprio limit); refused: a warning and the normal scheduler. Real time only: lockstep runs ignore it range [0, 98] (read-only: set at start-up)
# timing_log: An .npz file the node writes when it stops, with each sample's tick, step and publish times and each command's arrival (real time only) (furuta_common.loop_timing; furuta bench reads it); empty: nothing kept (read-only: set at start-up)
# initial_state: Initial (theta, theta_dot, phi, phi_dot), used at start and by the reset service [rad, rad/s] range [-100, 100]
# model.l: Pendulum length [m] range [0.001, 10] (read-only: set at start-up)
# model.r: Arm length [m] range [0.001, 10] (read-only: set at start-up)
# model.M: Mass of the pendulum's end weight [kg] range [1e-06, 100] (read-only: set at start-up)
# model.J: Arm moment of inertia [kg m^2] range [1e-08, 100] (read-only: set at start-up)
# model.Jp: Pendulum moment of inertia [kg m^2] range [1e-08, 100] (read-only: set at start-up)
# model.m: Pendulum rod mass [kg] range [1e-06, 100] (read-only: set at start-up)
# model.g: Gravity [m/s^2] range [0.1, 100] (read-only: set at start-up)
# arm_friction.coulomb: Coulomb friction level of the arm [u] range [0, 1]
# arm_friction.viscous: Viscous friction of the arm [u/(rad/s)] range [0, 1]
# arm_friction.offset: Direction-dependent friction offset of the arm [u] range [-1, 1]
# arm_friction.stiction: Breakaway (static) friction of the arm; acts when above the Coulomb level [u] range [0, 1]
# arm_friction.stribeck_velocity: Stribeck velocity of the arm [rad/s] range [1e-05, 10]
# pendulum_friction.coulomb: Coulomb friction level of the pendulum joint [u] range [0, 1]
# pendulum_friction.viscous: Viscous friction of the pendulum joint [u/(rad/s)] range [0, 1]
# pendulum_friction.offset: Direction-dependent friction offset of the pendulum joint [u] range [-1, 1]
# pendulum_friction.stiction: Breakaway (static) friction of the pendulum joint; acts when above the Coulomb level [u] range [0, 1]
# pendulum_friction.stribeck_velocity: Stribeck velocity of the pendulum joint [rad/s] range [1e-05, 10]
# spring.stiffness: Position-dependent arm torque -k (phi - phi0) (an encoder cable) [u/rad] range [-1, 1]
# spring.neutral: Arm angle phi0 where the spring is relaxed [rad] range [-100, 100]
# end_stop.lower: Arm angle of the lower end stop; below it the stop pushes the arm back [rad] range [-100, 100]
# end_stop.upper: Arm angle of the upper end stop; above it the stop pushes the arm back [rad] range [-100, 100]
# end_stop.stiffness: Stiffness k of the end stops, pushing with k times the depth beyond a stop (0: no stops) [u/rad] range [0, 10000]
# end_stop.damping: Damping c of the end stops, acting beyond a stop (a stop only pushes, never pulls) [u/(rad/s)] range [0, 100]
# cogging.amplitude: Amplitude A of the cogging torque A sin(N phi + phase) on the arm (0: none) [u] range [0, 1]
# cogging.periods: Cogging periods N per turn of the arm range [1, 1000]
# cogging.phase: Phase of the cogging torque at phi = 0 [rad] range [-100, 100]
# actuator.gain: Gain between command and applied input range [0.1, 10]
# actuator.deadzone: Half-width of the input dead zone [u] range [0, 1]
# actuator.limit: Saturation of the applied input [u] range [0.001, 100]
# actuator.delay_samples: Input delay in whole samples range [0, 100]
# actuator.lag_s: Time constant of a first-order lag of the applied input, after delay, gain, dead zone and saturation (0: none) [s] range [0, 1]
# noise.theta: Std of theta noise [rad] range [0, 1]
# noise.theta_dot: Std of theta_dot noise [rad/s] range [0, 10]
# noise.phi: Std of phi noise [rad] range [0, 1]
# noise.phi_dot: Std of phi_dot noise [rad/s] range [0, 10]
# sensor.offset_theta: Constant error of measured theta [rad] range [-1, 1]
# sensor.offset_phi: Constant error of measured phi [rad] range [-1, 1]
# sensor.counts_theta: Encoder counts per revolution of theta (0: analog, no quantisation) range [0, 16777216]
# sensor.counts_phi: Encoder counts per revolution of phi (0: analog, no quantisation) range [0, 16777216]
furuta_sim:
  ros__parameters:
    clock_mode: realtime
    sample_period_s: 0.01
    substeps: 10
    lockstep_timeout_s: 1.0
    command_max_state_age_s: 0.02
    command_timeout_s: 0.025
    start_held: false
    seed: 0
    realtime_priority: 40
    timing_log: ''
    initial_state: [3.141592653589793, 0.0, 0.0, 0.0]
    model:
      l: 0.413
      r: 0.235
      M: 0.01
      J: 0.05
      Jp: 0.0009
      m: 0.02
      g: 9.81
    arm_friction:
      coulomb: 0.0
      viscous: 0.0
      offset: 0.0
      stiction: 0.0
      stribeck_velocity: 0.01
    pendulum_friction:
      coulomb: 0.0
      viscous: 0.0
      offset: 0.0
      stiction: 0.0
      stribeck_velocity: 0.01
    spring:
      stiffness: 0.0
      neutral: 0.0
    end_stop:
      lower: -100.0
      upper: 100.0
      stiffness: 0.0
      damping: 0.0
    cogging:
      amplitude: 0.0
      periods: 12
      phase: 0.0
    actuator:
      gain: 1.0
      deadzone: 0.0
      limit: 1.0
      delay_samples: 0
      lag_s: 0.0
    noise:
      theta: 0.000209
      theta_dot: 0.003847
      phi: 0.002282
      phi_dot: 0.001585
    sensor:
      offset_theta: 0.0
      offset_phi: 0.0
      counts_theta: 0
      counts_phi: 0
