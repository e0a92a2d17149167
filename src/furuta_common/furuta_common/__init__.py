"""Shared pieces of the Furuta stack: parameter tables, message helpers, QoS, node main, process supervision."""
