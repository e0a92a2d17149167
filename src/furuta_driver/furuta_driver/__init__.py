"""Hardware driver node for a real Furuta pendulum rig."""
