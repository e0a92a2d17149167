"""Topic names (the first two fixed by CONTRACT.md) and message layouts (no rclpy)."""

#: sensor_msgs/JointState: name ['arm', 'pendulum'], position [phi, theta]
#: (theta 0 upright, wrapped to (-pi, pi]), velocity [phi_dot, theta_dot].
JOINT_STATES = "/furuta/joint_states"
#: std_msgs/Float64MultiArray: data[0] = u (seed units, compensation
#: included); data[1] = header stamp (s) of the state sample it answers, NaN
#: for a command that answers no sample (the controller's watchdog zero).
COMMAND = "/furuta/command"
#: std_msgs/Float64 (sim seconds): a lockstep plant does not publish a sample
#: at or after this time until the value is raised (scenario timing).
SIM_HOLD_UNTIL = "/furuta/sim/hold_until"
#: sensor_msgs/JointState: the simulated plant's true (noise-free) state.
SIM_TRUE_STATE = "/furuta/sim/true_state"
#: std_msgs/Float64MultiArray: the simulated plant's status, SIM_STATUS_LAYOUT.
SIM_STATUS = "/furuta/sim/status"

JOINT_NAMES = ("arm", "pendulum")


def joint_values(names, position, velocity):
    """(theta, theta_dot, phi, phi_dot) of a JointState's fields, joints found by name.

    The one reading of the contract's layout, for rclpy messages and for
    messages read from bags alike. None if a joint or a velocity is missing;
    values are not checked.
    """
    names = list(names)
    try:
        arm, pend = names.index("arm"), names.index("pendulum")
        return (float(position[pend]), float(velocity[pend]),
                float(position[arm]), float(velocity[arm]))
    except (ValueError, IndexError):
        return None

#: data layout of SIM_STATUS.
SIM_STATUS_LAYOUT = ("applied_input", "command", "arm_stuck", "pendulum_stuck",
                     "refused_commands", "lockstep_timeouts", "stale_commands",
                     "command_timeouts")

#: std_msgs/Float64: the arm reference, rad, relative to the catch position.
REFERENCE = "/furuta/reference"
#: std_msgs/Float64MultiArray: the controller's status, CONTROLLER_STATUS_LAYOUT.
CONTROLLER_STATUS = "/furuta/controller/status"
#: data layout of CONTROLLER_STATUS: mode (0 swing-up, 1 balance, 2 fault),
#: u and its parts (u units), integral state (rad), l_r, L (4 gains), the
#: rate-limited reference tracked (rad; 0 outside balance), the phi offset set at the catch (rad), the swing-up
#: energy E/d, the stamp of the state answered (s; NaN for watchdog output).
CONTROLLER_STATUS_LAYOUT = ("mode", "u", "u_lqr", "u_ff", "u_int", "u_comp", "u_swing",
                            "integral", "l_r", "L_theta", "L_theta_dot", "L_phi",
                            "L_phi_dot", "reference", "phi_offset", "energy",
                            "sample_stamp_s")

#: std_msgs/Float64MultiArray: the friction estimate, FRICTION_ESTIMATE_LAYOUT.
FRICTION_ESTIMATE = "/furuta/friction/estimate"
#: data layout of FRICTION_ESTIMATE: the model's index in
#: furuta_friction.models.FRICTION_MODELS (0 coulomb, 1 coulomb_viscous,
#: 2 coulomb_offset, 3 coulomb_viscous_offset); the coefficients (u, u/(rad/s),
#: u; NaN where the model has none) and their covariance diagonal; the
#: friction predicted at the newest arm velocity (u) and that velocity
#: (rad/s); the number of updates so far; the newest measurement of f (u,
#: NaN when the sample was not used); the stamp (s) of the newest state.
FRICTION_ESTIMATE_LAYOUT = ("model", "coulomb", "viscous", "offset", "var_coulomb",
                            "var_viscous", "var_offset", "friction_now", "velocity",
                            "updates", "measurement", "stamp_s")

#: std_msgs/Float64MultiArray: the recorder's progress, RECORDER_STATUS_LAYOUT.
RECORDER_STATUS = "/furuta/recorder/status"
#: messages written in all, of the joint states, and how many topics have had one.
RECORDER_STATUS_LAYOUT = ("messages", "joint_states", "topics_seen")

#: std_msgs/Float64MultiArray from the hardware driver, one per output it
#: sends: per device sample (device_applied: what the device reports it
#: drives), per command sent on arrival and per zero sent on deactivate, stop
#: or silence (device_applied NaN: not known yet). DRIVER_OUTPUT_LAYOUT.
DRIVER_OUTPUT = "/furuta/driver/output"
#: u_sent: the command sent to the device for this sample, u (raw_sent /
#: output.scale); device_applied: what the device reports it drives, u;
#: reason: 0 the controller's command, 1 inactive, 2 command watchdog, 3
#: latched (arm limit or emergency stop), 4 a non-finite command; limited: 1
#: if a limit clipped it (command_limit, or the raw limit); raw_sent: what
#: went on the wire, raw; device_applied_raw: the device's report, raw (NaN:
#: not known yet); raw_limit: the raw bound in force, min(hardware_max_command
#: * |output.scale|, the device's limit from its handshake); answered_stamp_s:
#: the stamp (s) of the state the command sent answers, and state_age_s: its
#: age when the command arrived (both NaN for a zero or a command naming no
#: state). New fields go at the end: readers index by name.
DRIVER_OUTPUT_LAYOUT = ("u_sent", "device_applied", "reason", "limited", "raw_sent",
                        "device_applied_raw", "raw_limit", "answered_stamp_s", "state_age_s")
