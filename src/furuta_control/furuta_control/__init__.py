"""Energy swing-up and LQR balance controller for the Furuta pendulum."""
