"""Solver backends: the only code that imports ``scipy.optimize``."""
