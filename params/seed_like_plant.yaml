# The seed-like plant: the seed's pendulum (section 4, with g = 9.81 as its
# printed matrices need), its measured sensor noise (section 8.4, the defaults
# of furuta_sim.yaml) and arm friction chosen so that LQR alone shows a clear
# friction limit cycle. Load it after the defaults:
#   furuta run ... --params params/seed_like_plant.yaml
#
# Arm friction, in u units (torque = g * value N m, the command's scale):
#   coulomb 0.03, stiction 0.035 (Stribeck velocity 0.05 rad/s): the level the
#     seed's notes give for its rig (0.03-0.05), at the low end so that a
#     swing-up with |u| <= 0.5 keeps a wide margin. With the seed-like LQR
#     (Q = diag(1, 0.1, 15, 0.1), R = 1, h = 10 ms) it gives an arm limit
#     cycle of about 0.03 rad peak to peak and an arm RMS about 6.5x that of the
#     frictionless plant with the same noise (6.2-6.6x over seeds 1-5,
#     test/test_seed_like_plant.py).
#   viscous 0.002 u/(rad/s): small, as the seed found (fig. 8b).
#   offset 0.003: the seed's direction dependence (fig. 2): 0.033 forwards,
#     0.027 backwards.
# Pendulum joint: viscous 2e-5 u/(rad/s), a damping ratio near 0.7 % hanging
# (a ball-bearing joint that swings for tens of seconds).
furuta_sim:
  ros__parameters:
    arm_friction:
      coulomb: 0.03
      viscous: 0.002
      offset: 0.003
      stiction: 0.035
      stribeck_velocity: 0.05
    pendulum_friction:
      viscous: 2.0e-5
