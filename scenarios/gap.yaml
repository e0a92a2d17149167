name: gap
description: >-
  Excitation for the sim-to-real gap diagnosis (furuta gap validate): a
  swing-up from hanging at rest (large pendulum motion, for the pendulum
  joint's friction and its sensor offset), then balancing with arm reference
  steps of +-1 rad every 3 s (arm speeds up to about 2 rad/s in both
  directions and a 2 rad range of arm angle, for the arm's friction, a
  spring and the input effects). Runs on the plant's defaults unless a
  parameter file is given.
duration_s: 20
phases:
  - {name: swing_up, start_s: 0, end_s: 4}
  - {name: balance, start_s: 4, end_s: 6}
  - {name: steps, start_s: 6, end_s: 20}
events:
  - {at_s: 6, set: {furuta_controller: {reference.phi: 1.0}}}
  - {at_s: 9, set: {furuta_controller: {reference.phi: -1.0}}}
  - {at_s: 12, set: {furuta_controller: {reference.phi: 1.0}}}
  - {at_s: 15, set: {furuta_controller: {reference.phi: -1.0}}}
  - {at_s: 18, set: {furuta_controller: {reference.phi: 0.0}}}
