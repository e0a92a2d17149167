# Defaults of the furuta_recorder node, generated from its parameter table by
# `furuta params --write params`; do not edit, override in another file.
# bag_path: Directory of the bag to write (must not exist) (read-only: set at start-up)
# topics: Comma-separated topics to record (read-only: set at start-up)
# segment_s: Longest span of one closed bag segment (what a SIGKILL can lose) [s] range [0.05, 60]
# metadata_file: YAML mapping of strings stored in the bag's custom_data (what made the run) (read-only: set at start-up)
furuta_recorder:
  ros__parameters:
    bag_path: ''
    topics: /furuta/joint_states,/furuta/command,/furuta/controller/status,/furuta/friction/estimate,/furuta/sim/true_state,/furuta/sim/status,/furuta/reference,/furuta/driver/output
    segment_s: 1.0
    metadata_file: ''
