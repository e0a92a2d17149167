"""The seed-like plant shows a clear friction limit cycle under LQR alone.

The LQR here is scipy's discrete Riccati solution with the seed-like weights
(phi weighted 15x, velocities light); the controller package has its own.
"""
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from conftest import PARAMS
from furuta_common.params import load_yaml_parameters
from furuta_sim.linear import discrete_model
from furuta_sim.plant_params import PLANT_TABLE, pendulum_from_values, plant_from_values


def _values(**overrides):
    files = [PARAMS / "furuta_sim.yaml", PARAMS / "seed_like_plant.yaml"]
    values = load_yaml_parameters(files, "furuta_sim")
    values.update(overrides)
    return PLANT_TABLE.resolve(values)


def _balance(values, seconds=40.0, settle=10.0):
    plant = plant_from_values({**values, "initial_state": [0.05, 0.0, 0.0, 0.0]})
    disc = discrete_model(pendulum_from_values(values), plant.h, "zoh")
    Q, R = np.diag([1.0, 0.1, 15.0, 0.1]), np.array([[1.0]])
    P = solve_discrete_are(disc.Ad, disc.Bd, Q, R)
    L = np.linalg.solve(R + disc.Bd.T @ P @ disc.Bd, disc.Bd.T @ P @ disc.Ad)[0]
    phi = []
    for k in range(int(seconds / plant.h)):
        u = float(np.clip(-L @ np.array(plant.measure()), -1.0, 1.0))
        plant.step(u)
        if plant.time > settle:
            phi.append(plant.state[2])
            assert abs(plant.state[0]) < 0.05, "fell"
    phi = np.array(phi)
    return float(np.sqrt(np.mean((phi - phi.mean()) ** 2))), float(np.ptp(phi))


@pytest.mark.parametrize("seed", [pytest.param(1, marks=pytest.mark.quick), 2, 3])
def test_lqr_alone_shows_a_friction_limit_cycle(seed):
    rms, p2p = _balance(_values(seed=seed))
    frictionless = _values(seed=seed, **{"arm_friction.coulomb": 0.0,
                                         "arm_friction.stiction": 0.0,
                                         "arm_friction.viscous": 0.0,
                                         "arm_friction.offset": 0.0})
    rms0, _ = _balance(frictionless)
    assert rms > 4.0 * rms0                 # documented: about 6.5x
    assert 0.02 < p2p < 0.05                # documented: about 0.03 rad peak to peak
