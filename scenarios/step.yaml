name: step
description: >-
  The seed's fig. 5: after the swing-up, a pi rad step of the arm reference
  with compensation (fixed coefficients) and integral action.
duration_s: 22
params: [seed_like_plant.yaml]
step: {at_s: 10, from: 0.0, to: 3.141592653589793}
phases:
  - {name: before_step, start_s: 6, end_s: 10}
  - {name: step, start_s: 10, end_s: 22}
events:
  - at_s: 0
    set:
      furuta_controller:
        compensation.enabled: true
        compensation.coulomb: 0.03
        compensation.viscous: 0.002
        compensation.offset: 0.003
        integral.enabled: true
  - {at_s: 10, set: {furuta_controller: {reference.phi: 3.141592653589793}}}
