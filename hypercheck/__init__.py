"""hypercheck: model checking and planning for HyperSTL over discrete-time dynamical systems.

The Python API is :mod:`hypercheck.api` (docs/api.md)::

    from hypercheck import api
    spec = api.load("spec.hstl")                  # or api.loads(text)
    out = api.synth(spec)                         # api.verify(spec), api.monitor(spec, traces)
    out.report(); out.plot("out.png"); out.to_dict()

``load``, ``loads``, ``synth`` and ``verify`` are also importable from the package
itself (``monitor`` and ``simulate`` are not: those names are submodules).
"""

__version__ = "0.1.0"

from .api import load, loads, synth, verify  # noqa: E402

__all__ = ["load", "loads", "synth", "verify", "__version__"]
