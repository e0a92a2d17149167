# Defaults of the furuta_dashboard node, generated from its parameter table by
# `furuta params --write params`; do not edit, override in another file.
# host: Address the page is served on; anything but this host (127.0.0.1) lets other machines drive the rig (read-only: set at start-up)
# port: TCP port of the page (0: any free one, logged) range [0, 65535] (read-only: set at start-up)
# push_rate_hz: Updates pushed to the page per second [Hz] range [1, 60]
# max_rate_hz: Most samples per second of each signal sent to the page (the graph's rate above it is decimated) [Hz] range [1, 1000]
# window_s: Time span of the plots [s] range [1, 300]
# stale_s: No state for this long: the page says the graph is lost [s] range [0.05, 60]
# nice: Scheduling niceness the node gives itself at start: the control loop's nodes, at 0, go first when the machine is busy range [0, 19] (read-only: set at start-up)
# runs_dir: Folder of the bags it records and the runs it lists (read-only: set at start-up)
# nodes: Comma-separated nodes whose parameters the page shows (read-only: set at start-up)
furuta_dashboard:
  ros__parameters:
    host: 127.0.0.1
    port: 8765
    push_rate_hz: 20.0
    max_rate_hz: 100.0
    window_s: 20.0
    stale_s: 1.0
    nice: 10
    runs_dir: runs
    nodes: furuta_sim,furuta_controller,furuta_friction
