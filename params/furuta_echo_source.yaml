# Defaults of the furuta_echo_source node, generated from its parameter table by
# `furuta params --write params`; do not edit, override in another file.
# sample_period_s: Period of the states sent (the loop's h) [s] range [0.0005, 0.1] (read-only: set at start-up)
# realtime_priority: SCHED_FIFO priority every thread of the node's process takes at start, so that other programs cannot delay the loop (0: the normal scheduler). Needs CAP_SYS_NICE (root, or an rtprio limit); refused: a warning and the normal scheduler. Real time only: lockstep runs ignore it range [0, 98] (read-only: set at start-up)
# timing_log: An .npz file the node writes when it stops, with each state's and each answer's times (furuta_common.loop_timing; furuta bench reads it); empty: nothing kept (read-only: set at start-up)
furuta_echo_source:
  ros__parameters:
    sample_period_s: 0.01
    realtime_priority: 40
    timing_log: ''
