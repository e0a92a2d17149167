# Defaults of the furuta_controller node, generated from its parameter table by
# `furuta params --write params`; do not edit, override in another file.
# mode: auto: swing-up and balance; velocity: a PI loop holds the arm at velocity.target (friction measurement); off: u = 0; identify: the identify experiment's program (identify.*) from the moment the mode is entered, pendulum hanging one of auto|velocity|off|identify
# velocity.target: Arm velocity held in velocity mode [rad/s] range [-20, 20]
# velocity.kp: Velocity loop proportional gain [u/(rad/s)] range [0, 10]
# velocity.ki: Velocity loop integral gain [u/rad] range [0, 100]
# identify.amplitude: Identify: the largest command (the command is clipped to it and to command_limit); the command levels and the chirp are shares of it [u] range [0.001, 10]
# identify.arm_range: Identify: the arm reference's range about the arm's angle at the start [rad] range [0.05, 10]
# identify.arm_margin: Identify: an arm farther than arm_range plus this from its start gives u = 0 (latched: mode fault) [rad] range [0.01, 10]
# identify.max_swing: Identify: a pendulum farther than this from hanging gives u = 0 (latched: mode fault) [rad] range [0.05, 3]
# identify.settle_s: Identify: the arm held at its start first [s] range [0, 60]
# identify.arm_steps: Identify: levels per side of the arm reference staircase (arm_range / arm_steps apart) range [1, 20]
# identify.step_hold_s: Identify: time each arm staircase level is held [s] range [0.1, 60]
# identify.ramp_speeds: Identify: speeds of the arm reference ramps over +-arm_range, each both ways (the fastest also moves the staircase) [rad/s] range [0.01, 10]
# identify.ramp_accel: Identify: acceleration of the arm reference where a ramp or move starts and stops [rad/s^2] range [0.01, 100]
# identify.command_levels: Identify: the feed-forward command staircase's levels, increasing shares of amplitude (up and down, both signs) range [0, 1]
# identify.command_step_s: Identify: time each command level is held [s] range [0.1, 60]
# identify.chirp.f0_hz: Identify: the chirp's start frequency (log sweep) [Hz] range [0.01, 100]
# identify.chirp.f1_hz: Identify: the chirp's end frequency (at most a quarter of the sample rate) [Hz] range [0.01, 500]
# identify.chirp.duration_s: Identify: the chirp's length [s] range [1, 600]
# identify.chirp.share: Identify: the chirp's amplitude as a share of amplitude range [0, 1]
# identify.chirp.taper_s: Identify: the chirp's amplitude rises and falls linearly over this at its ends [s] range [0, 60]
# identify.calm_s: Identify: time the arm spends taking the swing out of the pendulum before the excitation [s] range [0, 60]
# identify.calm_gain: Identify: arm reference per pendulum velocity while calming (positive takes energy out of a hanging pendulum) [rad/(rad/s)] range [0, 10]
# identify.decay.swing: Identify: the pendulum swing the excitation aims at (linear model; below max_swing) [rad] range [0.01, 3]
# identify.decay.cycles: Identify: arm oscillations at the model's sqrt(d/a) that excite the swing range [1, 100]
# identify.decay.duration_s: Identify: time the arm is held while the pendulum decays [s] range [0, 600]
# identify.hold.kp: Identify: the hold loop's arm angle gain (steps, ramps, chirp, calm) [u/rad] range [0, 100]
# identify.hold.kd: Identify: the hold loop's arm velocity gain [u/(rad/s)] range [0, 100]
# identify.weak.kp: Identify: the weak loop's arm angle gain (command steps); amplitude / weak.kp is how far the largest step holds the arm out [u/rad] range [0.001, 100]
# identify.weak.kd: Identify: the weak loop's arm velocity gain [u/(rad/s)] range [0, 100]
# identify.stiff.kp: Identify: the stiff loop's arm angle gain (excitation and decay) [u/rad] range [0, 100]
# identify.stiff.kd: Identify: the stiff loop's arm velocity gain [u/(rad/s)] range [0, 100]
# sample_period_s: Sample period h the gains are designed for (changeable online, as in the seed) [s] range [0.0005, 0.1]
# discretisation: Discretisation of the linear model: exact zero-order hold or the seed's bilinear Phi with Gamma = B h one of zoh|bilinear
# realtime_priority: SCHED_FIFO priority every thread of the node's process takes at start, so that other programs cannot delay the loop (0: the normal scheduler). Needs CAP_SYS_NICE (root, or an rtprio limit); refused: a warning and the normal scheduler. Real time only: lockstep runs ignore it range [0, 98] (read-only: set at start-up)
# timing_log: An .npz file the node writes when it stops, with each state's arrival in the callback, the control step done and the command out (furuta_common.loop_timing; furuta bench reads it); empty: nothing kept (read-only: set at start-up)
# model.l: Pendulum length [m] range [0.001, 10]
# model.r: Arm length [m] range [0.001, 10]
# model.M: Mass of the pendulum's end weight [kg] range [1e-06, 100]
# model.J: Arm moment of inertia [kg m^2] range [1e-08, 100]
# model.Jp: Pendulum moment of inertia [kg m^2] range [1e-08, 100]
# model.m: Pendulum rod mass [kg] range [1e-06, 100]
# model.g: Gravity [m/s^2] range [0.1, 100]
# lqr.Q: State weight Q, 4x4 row-major over (theta, theta_dot, phi, phi_dot); symmetric positive semi-definite range [-1000000, 1000000]
# lqr.R: Input weight R range [1e-09, 1000000000]
# lqr.tolerance: Riccati iteration: stop when the largest change of P is below this times max(1, max|P|) range [1e-15, 0.001]
# lqr.max_iterations: Riccati iteration cap range [10, 10000000]
# lqr.design_timeout_s: A live change that needs a new design is refused if the design takes longer (it runs beside the control loop, which keeps the gains in force meanwhile) [s] range [0.01, 60]
# reference.phi: Arm reference relative to the catch position (also settable on /furuta/reference) [rad] range [-100, 100]
# reference.rate_limit: Largest speed of the tracked arm reference (a step becomes a smooth move; keeps large steps from saturating u) [rad/s] range [0.01, 1000]
# reference.accel_limit: Largest acceleration of the tracked arm reference; at the catch it starts at the arm's velocity and brakes at this [rad/s^2] range [0.01, 1000000]
# integral.enabled: Integral action on the arm error (eq. 11)
# integral.Ti: Integral time T_i [s] range [0.05, 1000]
# integral.limit: Anti-windup clamp of the integral state (a reference correction) [rad] range [0, 10]
# catch.theta: Catch ellipse semi-axis in theta [rad] range [0.01, 1.5]
# catch.theta_dot: Catch ellipse semi-axis in theta_dot [rad/s] range [0.01, 20]
# catch.phi_dot: Catch only with the arm slower than this (the LQR saturates and drops a pendulum caught with the arm fast) [rad/s] range [0.01, 100]
# catch.max_command: Catch only when |L_theta theta + L_theta_dot theta_dot| is within this: the LQR can follow the catch through [u] range [0.01, 100]
# fall.theta: Leave balance (back to swing-up) beyond this |theta| [rad] range [0.02, 3.1]
# reset_phi_at_catch: Re-zero the arm angle when the pendulum is caught (the seed's phi reset)
# swingup.gain: Swing-up command magnitude (eq. 8) [u] range [0, 10]
# swingup.omega: Pendulum natural frequency of eq. 8; 0 takes sqrt(d/a) of the model [rad/s] range [0, 100]
# swingup.energy_target: E/d the swing-up drives to; a small margin passes the top with some speed when omega is off range [-0.5, 0.5]
# swingup.max_arm_speed: Above this arm speed the swing-up withholds commands that would speed the arm up further [rad/s] range [0.1, 1000]
# swingup.kick_speed: Start kick below this |theta_dot| near hanging [rad/s] range [0, 10]
# command_limit: Saturation of every command [u] range [0, 10]
# deadzone.phi: Arm errors below this count as zero (the seed's dead zone; 0 is off) [rad] range [0, 1]
# deadzone.u: Balance commands below this are zeroed (0 is off) [u] range [0, 1]
# compensation.enabled: Add the friction compensation to the balance command
# compensation.source: estimator: the newest estimate on /furuta/friction/estimate; fixed: the coefficients below one of fixed|estimator
# compensation.stick_speed: Below this arm speed the compensation acts in the direction the command asks the arm to move (0: sign of the measured velocity always) [rad/s] range [0, 1]
# compensation.coulomb: Fixed model: Coulomb level [u] range [-1, 1]
# compensation.viscous: Fixed model: viscous coefficient [u/(rad/s)] range [-1, 1]
# compensation.offset: Fixed model: offset [u] range [-1, 1]
# safety.arm_limit: Arm angle (from the catch position) beyond which u = 0, latched until the reset service [rad] range [0.1, 1000]
# safety.state_timeout_periods: No state for this many sample periods of the state stream (as measured from its stamps; wall time) gives u = 0 range [1, 10000]
# safety.max_theta_dot: A state with |theta_dot| beyond this is implausible (a pendulum falling from the top reaches about 11 rad/s): u = 0 for that sample [rad/s] range [0.1, 10000]
# safety.max_phi_dot: A state with |phi_dot| beyond this is implausible: u = 0 for that sample [rad/s] range [0.1, 10000]
furuta_controller:
  ros__parameters:
    mode: auto
    velocity:
      target: 0.0
      kp: 0.05
      ki: 0.5
    identify:
      amplitude: 0.2
      arm_range: 1.0
      arm_margin: 0.5
      max_swing: 1.2
      settle_s: 1.0
      arm_steps: 2
      step_hold_s: 1.5
      ramp_speeds: [0.25, 0.5, 1.0]
      ramp_accel: 1.0
      command_levels: [0.05, 0.15, 0.3, 0.5, 0.75, 1.0]
      command_step_s: 1.0
      chirp:
        f0_hz: 0.5
        f1_hz: 8.0
        duration_s: 20.0
        share: 0.5
        taper_s: 0.5
      calm_s: 4.0
      calm_gain: 0.1
      decay:
        swing: 0.7
        cycles: 3
        duration_s: 15.0
      hold:
        kp: 1.2
        kd: 0.12
      weak:
        kp: 0.33
        kd: 0.04
      stiff:
        kp: 4.7
        kd: 0.25
    sample_period_s: 0.01
    discretisation: zoh
    realtime_priority: 40
    timing_log: ''
    model:
      l: 0.413
      r: 0.235
      M: 0.01
      J: 0.05
      Jp: 0.0009
      m: 0.02
      g: 9.81
    lqr:
      Q: [1.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 15.0, 0.0, 0.0, 0.0, 0.0,
        0.1]
      R: 1.0
      tolerance: 1.0e-10
      max_iterations: 100000
      design_timeout_s: 1.0
    reference:
      phi: 0.0
      rate_limit: 2.0
      accel_limit: 2.0
    integral:
      enabled: false
      Ti: 2.0
      limit: 0.5
    catch:
      theta: 0.3
      theta_dot: 2.0
      phi_dot: 5.0
      max_command: 1.0
    fall:
      theta: 0.6
    reset_phi_at_catch: true
    swingup:
      gain: 0.15
      omega: 0.0
      energy_target: 0.0
      max_arm_speed: 8.0
      kick_speed: 0.05
    command_limit: 1.0
    deadzone:
      phi: 0.0
      u: 0.0
    compensation:
      enabled: false
      source: fixed
      stick_speed: 0.02
      coulomb: 0.0
      viscous: 0.0
      offset: 0.0
    safety:
      arm_limit: 50.0
      state_timeout_periods: 10
      max_theta_dot: 30.0
      max_phi_dot: 40.0
