"""Vectorised multicopter swarm simulator: vehicle dynamics, pilot remote, radio medium, collisions and the
batch engine."""

__version__ = "0.1.0"
