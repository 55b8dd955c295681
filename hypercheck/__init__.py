"""hypercheck: model checking and planning for HyperSTL over discrete-time dynamical systems.

The Python API is :mod:`hypercheck.api` (docs/api.md)::

    import hypercheck
    spec = hypercheck.load("spec.hstl")           # or hypercheck.loads(text)
    out = hypercheck.synth(spec)                  # verify(spec), monitor(spec, traces), simulate(spec, inputs)
    print(hypercheck.report(out)); hypercheck.plot(out, "out.png"); hypercheck.to_dict(out)
"""

__version__ = "0.1.0"

from .api import load, loads, monitor, plot, report, simulate, synth, to_dict, verify  # noqa: E402

__all__ = ["load", "loads", "synth", "verify", "monitor", "simulate", "report", "plot", "to_dict", "__version__"]
