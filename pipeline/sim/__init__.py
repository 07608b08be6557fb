"""Simulation: paired rollouts and closed loops, the Monte Carlo, and its statistics.

Typed inputs only (systems, noise models, controllers): nothing here reads a run config.
"""
