"""Furuta pendulum plant model, effects and the simulated plant node."""
