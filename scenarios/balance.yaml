name: balance
description: Swing-up from hanging at rest, then balancing with the defaults.
duration_s: 40
params: [seed_like_plant.yaml]
phases:
  - {name: swing_up, start_s: 0, end_s: 5}
  - {name: balance, start_s: 10, end_s: 40}
events: []
