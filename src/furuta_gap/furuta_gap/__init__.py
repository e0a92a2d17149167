"""Sim-to-real gap diagnosis (no rclpy): where the nominal model misses, which effect, how far it shrinks."""
