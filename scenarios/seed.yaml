name: seed
description: >-
  The seed's experiment (fig. 6-7): swing-up from hanging at rest, RLS
  estimation excited by arm reference changes, then the limit cycle without
  compensation (still estimating), with adaptive friction compensation, and
  with compensation and integral action.
duration_s: 76
params: [seed_like_plant.yaml]
phases:
  - {name: swing_up, start_s: 0, end_s: 8}
  - {name: excitation, start_s: 8, end_s: 16}
  - {name: balance_no_comp, start_s: 20, end_s: 36}
  - {name: balance_comp, start_s: 40, end_s: 56}
  - {name: balance_comp_integral, start_s: 60, end_s: 76}
events:
  - at_s: 0
    set:
      furuta_controller:
        compensation.enabled: false
        compensation.source: estimator
        integral.enabled: false
      furuta_friction:
        enabled: true
        friction_model: coulomb_viscous_offset
        forgetting: 0.9999
  - {at_s: 8, set: {furuta_controller: {reference.phi: 0.3}}}
  - {at_s: 10, set: {furuta_controller: {reference.phi: -0.3}}}
  - {at_s: 12, set: {furuta_controller: {reference.phi: 0.3}}}
  - {at_s: 14, set: {furuta_controller: {reference.phi: -0.3}}}
  - {at_s: 16, set: {furuta_controller: {reference.phi: 0.0}}}
  - {at_s: 36, set: {furuta_controller: {compensation.enabled: true}}}
  - {at_s: 56, set: {furuta_controller: {integral.enabled: true}}}
