name: friction_sweep
description: >-
  The seed's fig. 2: with the pendulum hanging, a PI loop holds the arm at a
  series of constant velocities; the mean command at each is the measured
  friction against velocity (analysed from the velocity plateaus).
duration_s: 43.0
params: [seed_like_plant.yaml]
phases: []
events:
  - at_s: 0
    set: {furuta_controller: {mode: velocity, velocity.target: 0.1}}
  - {at_s: 3.0, set: {furuta_controller: {velocity.target: -0.1}}}
  - {at_s: 6.0, set: {furuta_controller: {velocity.target: 0.2}}}
  - {at_s: 9.0, set: {furuta_controller: {velocity.target: -0.2}}}
  - {at_s: 12.0, set: {furuta_controller: {velocity.target: 0.5}}}
  - {at_s: 15.0, set: {furuta_controller: {velocity.target: -0.5}}}
  - {at_s: 18.0, set: {furuta_controller: {velocity.target: 1.0}}}
  - {at_s: 21.0, set: {furuta_controller: {velocity.target: -1.0}}}
  - {at_s: 24.0, set: {furuta_controller: {velocity.target: 2.0}}}
  - {at_s: 27.0, set: {furuta_controller: {velocity.target: -2.0}}}
  - {at_s: 30.0, set: {furuta_controller: {velocity.target: 3.0}}}
  - {at_s: 33.0, set: {furuta_controller: {velocity.target: -3.0}}}
  - {at_s: 36.0, set: {furuta_controller: {velocity.target: 4.0}}}
  - {at_s: 39.0, set: {furuta_controller: {velocity.target: -4.0}}}
  - {at_s: 42.0, set: {furuta_controller: {velocity.target: 0.0}}}
