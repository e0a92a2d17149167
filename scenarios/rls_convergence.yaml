name: rls_convergence
description: >-
  The seed's fig. 10-11: RLS estimation while balancing without excitation
  (only the friction limit cycle moves the arm), then a reset of the
  estimate and estimation with excitation by arm reference changes.
duration_s: 70
params: [seed_like_plant.yaml]
phases:
  - {name: no_excitation, start_s: 5, end_s: 35}
  - {name: excitation, start_s: 35, end_s: 70}
events:
  - at_s: 0
    set:
      furuta_controller: {compensation.enabled: false}
      furuta_friction: {enabled: true, friction_model: coulomb_viscous_offset}
  - {at_s: 35, call: [/furuta_friction/reset]}
  - {at_s: 35, set: {furuta_controller: {reference.phi: 0.3}}}
  - {at_s: 37, set: {furuta_controller: {reference.phi: -0.3}}}
  - {at_s: 39, set: {furuta_controller: {reference.phi: 0.3}}}
  - {at_s: 41, set: {furuta_controller: {reference.phi: -0.3}}}
  - {at_s: 43, set: {furuta_controller: {reference.phi: 0.3}}}
  - {at_s: 45, set: {furuta_controller: {reference.phi: -0.3}}}
  - {at_s: 47, set: {furuta_controller: {reference.phi: 0.3}}}
  - {at_s: 49, set: {furuta_controller: {reference.phi: -0.3}}}
  - {at_s: 51, set: {furuta_controller: {reference.phi: 0.0}}}
excitation_s: 35
