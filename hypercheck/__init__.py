"""hypercheck: model checking and planning for HyperSTL over discrete-time dynamical systems.

The Python API is :mod:`hypercheck.api`.
"""

__version__ = "0.1.0"
