"""hypercheck: model checking and planning for HyperSTL over discrete-time dynamical systems.

The Python API is :mod:`hypercheck.api` (docs/api.md)::

    import hypercheck
    spec = hypercheck.load("spec.hstl")           # or hypercheck.loads(text)
    out = hypercheck.synth(spec)                  # verify(spec), falsify(spec), monitor(spec, traces), simulate(spec, inputs)
    print(hypercheck.report(out)); hypercheck.plot(out, "out.png"); hypercheck.to_dict(out)
"""

__version__ = "0.1.0"

__all__ = ["load", "loads", "synth", "verify", "falsify", "monitor", "simulate", "report", "plot", "to_dict", "__version__"]


def __getattr__(name: str):
    # The facade is imported on first use, not with the package: `hypercheck --help` and the
    # subpackages (hypercheck.core, hypercheck.cli) must not pay for numpy, lark and the rest.
    if name in __all__:
        from . import api

        value = getattr(api, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
