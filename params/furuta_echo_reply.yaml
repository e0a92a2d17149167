# Defaults of the furuta_echo_reply node, generated from its parameter table by
# `furuta params --write params`; do not edit, override in another file.
# realtime_priority: SCHED_FIFO priority every thread of the node's process takes at start, so that other programs cannot delay the loop (0: the normal scheduler). Needs CAP_SYS_NICE (root, or an rtprio limit); refused: a warning and the normal scheduler. Real time only: lockstep runs ignore it range [0, 98] (read-only: set at start-up)
furuta_echo_reply:
  ros__parameters:
    realtime_priority: 40
