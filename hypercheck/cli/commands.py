"""The ``hypercheck`` command: the only place that prints and exits.

Exit codes: 0 holds / ok, 1 violated, 2 bad input (spec or data file),
3 unknown or solver limit, 4 internal error.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import time
import traceback
from pathlib import Path

from .. import __version__
from ..errors import (ClusterLost, HypercheckError, InputDataError, SimulatorError, SolverError, SpecErrors,
                      UsageError)
# The option schema imports nothing (not core, not numpy): the parser is built from it at no cost.
from ..options import (FALSIFY_BUDGET, FALSIFY_CONTROL_POINTS, FALSIFY_INTERPOLATION, FALSIFY_OPTIMIZER,
                       INTERPOLATIONS, MAX_SIZE, OPTIMIZERS, OPTIONS, SOLVERS, Option, Place, Reason)

# The rest of the package is imported by the command that needs it, not here: `hypercheck --help`
# then costs the interpreter and argparse, and `check` never loads the monitor, the solver side,
# the plotter or the regression runner (tests/test_startup.py checks which modules each loads).

EXIT_OK, EXIT_VIOLATED, EXIT_BAD_INPUT, EXIT_UNKNOWN, EXIT_INTERNAL = 0, 1, 2, 3, 4


class _Parser(argparse.ArgumentParser):
    json_errors = False  # set by main when --json is on the command line: errors are documents too

    def error(self, message):  # argparse's own usage errors are bad input too
        self.print_usage(sys.stderr)
        print(f"hypercheck: error: {message}", file=sys.stderr)
        if _Parser.json_errors:
            from ..present.results import error_entry

            _print_error_json(None, EXIT_BAD_INPUT, [error_entry("usage", message)])
        raise SystemExit(EXIT_BAD_INPUT)


def _print_error_json(command: str | None, code: int, errors: list[dict]) -> None:
    from ..present.results import error_document

    print(json.dumps(error_document(command, code, errors), indent=2))


def _entries(e: HypercheckError, path: str | None) -> list[dict]:
    from ..present.results import error_entry

    parts = e.errors if isinstance(e, SpecErrors) else [e]
    # An error of a data file or a picture names its own file, as its rendering does.
    return [error_entry(x.kind, x.message, getattr(x, "path", None) or path, x.span, x.hint) for x in parts]


def _plain(text: str) -> str:
    """``text`` if it is written in ASCII without underscores, else a ValueError.

    Python's int() and float() also read '1_0', Arabic-Indic and full-width digits; a number
    on the command line is written as the spec language writes one.
    """
    if not text.isascii() or "_" in text:
        raise ValueError(text)
    return text


def _positive_int(text: str) -> int:
    try:
        n = int(_plain(text))
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"needs a whole number of at least 1, not '{text}'")
    return n


class _Flag:
    """The type of a flag that sets an option: its text read as a number, then judged by the option schema.

    One instance per option, made once, so that every parser built has the same types.
    """

    def __init__(self, option: Option):
        self.option = option
        self.__name__ = option.name  # what argparse calls the type

    def __call__(self, text: str):
        option = self.option
        value: int | float | None
        try:
            value = int(_plain(text)) if option.kind == "int" else float(_plain(text))
        except ValueError:
            value = None
        reason = option.refusal(value) if value is not None else Reason.TYPE  # not a number at all
        if reason is not None:
            raise argparse.ArgumentTypeError(option.message(Place.FLAG, reason, text))
        return value


_FLAG = {name: _Flag(option) for name, option in OPTIONS.items() if option.kind != "word"}


def _probability(text: str) -> float:
    """A probability strictly between 0 and 1 (--chance, --confidence)."""
    try:
        p = float(_plain(text))
    except ValueError:
        p = None
    if p is None or not 0.0 < p < 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability strictly between 0 and 1, not {text!r}")
    return p


def scheduler_option(sp) -> None:
    sp.add_argument("--scheduler", metavar="ADDRESS",
                    help="run on a Dask cluster: the scheduler's address (tcp://host:8786), or 'local' for a"
                         " LocalCluster on this machine (pip install 'hypercheck[cluster]')")


def python_option(sp) -> None:
    """``--allow-python``: the commands that may run a black-box system's simulator (simulate, monitor, falsify)."""
    sp.add_argument("--allow-python", action="store_true",
                    help="import and run the Python simulator the spec names (system NAME from \"module:attribute\");"
                         " importing a module runs its code, so allow only code you trust")
    where = sp.add_mutually_exclusive_group()
    where.add_argument("--isolate", dest="isolate", action="store_const", const=True, default=None,
                       help="with --allow-python (the default there): import and run the simulator in a worker"
                            " process of its own, so that a crash, an exit or a hang in it is a failed simulation,"
                            " not the end of hypercheck")
    where.add_argument("--in-process", dest="isolate", action="store_const", const=False,
                       help="with --allow-python: run the simulator in hypercheck's own process (about 5%% faster on"
                            " the falsification benchmark; a simulator that ends its process then ends hypercheck)")


def _common(sp) -> None:
    sp.add_argument("spec", help="the .hstl spec file")
    sp.add_argument("--json", action="store_true", help="print the result as one JSON document")
    sp.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    sp.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")


def _solver_options(sp) -> None:
    sp.add_argument("--time-limit", type=_FLAG["time_limit"], metavar="S",
                    help="seconds for the whole run; then the answer is unknown, with the best candidate"
                         " (overrides option time_limit)")
    sp.add_argument("--solve-time-limit", type=_FLAG["solve_time_limit"], metavar="S",
                    help="seconds per MILP solve (overrides option solve_time_limit)")
    sp.add_argument("--node-limit", type=_FLAG["node_limit"], metavar="N",
                    help="branch-and-bound nodes per MILP solve: unlike seconds, the same answer under any"
                         " load (overrides option node_limit)")
    sp.add_argument("--max-size", type=_FLAG["max_size"], metavar="N",
                    help="variables plus rows the MILP may have, estimated before it is built; a larger"
                         f" spec is refused (default {MAX_SIZE.default:,}; overrides option max_size)")
    sp.add_argument("--mip-gap", type=_FLAG["mip_gap"], metavar="G", help="relative MIP gap (overrides the spec)")
    sp.add_argument("--iterations", type=_FLAG["lin_iterations"], metavar="K",
                    help="linearisation iterations (overrides option lin_iterations)")
    sp.add_argument("--max-iterations", type=_FLAG["max_iterations"], metavar="K",
                    help="CEGIS iterations (overrides option max_iterations)")
    sp.add_argument("--solver", choices=SOLVERS,
                    help="the MILP backend: HiGHS through highspy or through scipy (overrides option solver)")
    sp.add_argument("--confirm", action="store_const", const="scip", default=None,
                    help="confirm every infeasibility that becomes a proof with SCIP, an independent solver"
                         " (pip install 'hypercheck[confirm]'; option confirm = scip)")
    sp.add_argument("-v", "--verbose", action="store_true", help="show every MILP solve")
    sp.add_argument("--plot", metavar="FILE", help="draw the plan, witnesses and counterexamples"
                                                  " (.png, .svg or .pdf)")


def _check_args(c) -> None:
    _common(c)


def _monitor_args(m) -> None:
    _common(m)
    m.add_argument("--traces", nargs="+", required=True, metavar="FILE",
                   help="CSV, .npz or .json trace files (a .json: a document of synth, verify or simulate)")
    m.add_argument("--plot", metavar="FILE", help="draw the traces and regions (.png, .svg or .pdf)")
    m.add_argument("--signal", metavar="FILE",
                   help="write the robustness signal, the formula's robustness and truth at every t where it is"
                        " defined (.csv: columns t, robustness, holds; .npz; or .json)")
    m.add_argument("--signal-of", metavar="all|NAME",
                   help="with --signal: also the signal of each top-level conjunct of the formula (all), or of"
                        " those that call the definition NAME")
    m.add_argument("-v", "--verbose", action="store_true", help="also print the phase timings")
    m.add_argument("-j", "--jobs", type=_positive_int, default=1, metavar="N",
                   help="with --scheduler local: N worker processes (default: one per CPU)")
    scheduler_option(m)
    python_option(m)


def _synth_args(y) -> None:
    _common(y)
    y.add_argument("--out", metavar="FILE", help="write the plan and all traces (.csv, .npz or .json)")
    y.add_argument("--non-vacuous", action="store_true", default=None,
                   help="ask that every top-level implication's premise hold at least once (option witness)")
    y.add_argument("--min-robustness", type=_FLAG["min_robustness"], metavar="R",
                   help="the least robustness the plan must have (overrides option min_robustness; default 0)")
    y.add_argument("--chance", type=_probability, metavar="P",
                   help="a plan that holds with probability at least P over its random disturbances, certified"
                        " by sampling (never proved)")
    y.add_argument("--confidence", type=_probability, default=0.999, metavar="C",
                   help="with --chance: the confidence of the certificate (default 0.999)")
    _solver_options(y)


def _verify_args(v) -> None:
    _common(v)
    v.add_argument("--out", metavar="FILE",
                   help="write the witness or counterexample traces (.csv, .npz or .json)")
    v.add_argument("--chance", action="store_true", default=None,
                   help="statistical model checking: the probability that the formula holds of sampled traces"
                        " (every input random), estimated with its confidence interval; never a proof")
    v.add_argument("--prob-at-least", type=_probability, metavar="P",
                   help="with --chance: decide 'probability at least P' by a sequential probability ratio test")
    v.add_argument("--indifference", type=_probability, metavar="D",
                   help="with --prob-at-least: the test's indifference half-width around P (default 0.01)")
    v.add_argument("--confidence", type=_probability, metavar="C",
                   help="with --chance: the interval's confidence, or 1 minus each error of the test (default 0.99)")
    v.add_argument("--samples", type=_positive_int, metavar="N",
                   help="with --chance: the estimate's samples (default: enough for --width)")
    v.add_argument("--width", type=_probability, metavar="W",
                   help="with --chance: the estimate's half-width by the Chernoff-Hoeffding bound (default 0.01)")
    _solver_options(v)


def _falsify_args(f) -> None:
    _common(f)
    f.add_argument("--budget", type=_positive_int, default=FALSIFY_BUDGET, metavar="N",
                   help="simulations (one trace rolled out over the horizon is one; re-simulating the"
                        f" counterexample counts too) the search may run; never exceeded (default {FALSIFY_BUDGET})")
    f.add_argument("--time-limit", type=_FLAG["time_limit"], metavar="S",
                   help="seconds for the search; then it ends with what it found (overrides option time_limit)")
    f.add_argument("--seed", type=_FLAG["seed"], metavar="N",
                   help="the search's seed (overrides option seed; default 0)")
    f.add_argument("--optimizer", choices=OPTIMIZERS, default=FALSIFY_OPTIMIZER,
                   help="de (differential evolution, the default), dual_annealing, random (uniform random"
                        " search) or cma (CMA-ES: pip install 'hypercheck[cma]')")
    f.add_argument("--control-points", type=_positive_int, default=FALSIFY_CONTROL_POINTS, metavar="K",
                   help=f"values per input over the horizon that the search chooses (default {FALSIFY_CONTROL_POINTS})")
    f.add_argument("--interpolation", choices=INTERPOLATIONS, default=FALSIFY_INTERPOLATION,
                   help="between control points: held piecewise constant, or linear (the default)")
    f.add_argument("-j", "--jobs", type=_positive_int, default=1, metavar="N",
                   help="evaluate each population in N processes")
    f.add_argument("--out", metavar="FILE", help="write the counterexample (.csv, .npz or .json)")
    f.add_argument("--plot", metavar="FILE", help="draw the counterexample (.png, .svg or .pdf)")
    f.add_argument("-v", "--verbose", action="store_true", help="also print the inputs and the progress")
    python_option(f)


def _simulate_args(s) -> None:
    _common(s)
    s.add_argument("--inputs", required=True, metavar="FILE",
                   help="CSV, .npz or .json input sequences (a .json: a document of synth, verify or simulate)")
    s.add_argument("--x0", metavar="FILE", help="initial states (CSV with trace,t=0 and state columns, or .npz)")
    s.add_argument("-o", "--output", metavar="FILE",
                   help="where to write the traces (.csv or .npz, or .json: the whole document)")
    python_option(s)


def _test_args(t) -> None:
    t.add_argument("paths", nargs="*", default=["specs"], metavar="PATH", help="spec files or folders (default: specs)")
    t.add_argument("-j", "--jobs", type=_positive_int, default=1, metavar="N",
                   help="run N specs in parallel processes (with --scheduler local: N worker processes)")
    scheduler_option(t)
    t.add_argument("--json", action="store_true", help="print the results as one JSON document")
    t.add_argument("-q", "--quiet", action="store_true", help="print only mismatches and the summary")
    t.add_argument("--time-limit", type=_FLAG["time_limit"], metavar="S",
                   help="seconds for each spec's whole run (overrides the specs' option time_limit)")
    t.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")


# The subcommands in the order of --help: their one-line help and the function that adds their arguments.
_SUBCOMMANDS = {
    "check": ("parse and check a spec, print its summary", _check_args),
    "monitor": ("evaluate the formula over recorded traces", _monitor_args),
    "synth": ("find a control plan for an exists-prefixed formula", _synth_args),
    "verify": ("check whether the system satisfies the formula (any prefix)", _verify_args),
    "falsify": ("search for traces that violate a forall-prefixed formula, within a budget of simulations",
                _falsify_args),
    "simulate": ("roll input sequences out on the system", _simulate_args),
    "test": ("run every spec under the paths and compare with its 'expect' clause", _test_args),
}


def _parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; with ``only`` (a subcommand), the other subcommands get no arguments.

    A run parses one subcommand's arguments, and adding the ~90 arguments of all seven is most
    of the parser's cost (a few milliseconds of every invocation); the others are still
    listed, so ``--help`` and the message for an unknown command are the same.
    """
    p = _Parser(prog="hypercheck", description="Model checking and planning for HyperSTL.")
    p.add_argument("--version", action="version", version=f"hypercheck {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (text, add_args) in _SUBCOMMANDS.items():
        sp = sub.add_parser(name, help=text)
        if only is None or only == name:
            add_args(sp)
    return p


def _subcommand(argv: list[str]) -> str | None:
    """The subcommand ``argv`` starts with, or None (an option, nothing, or an unknown word)."""
    return argv[0] if argv and argv[0] in _SUBCOMMANDS else None


def _console(args):
    from ..present import report as R

    return R.make_console(quiet=args.quiet)


class _BadSpec(Exception):
    """A spec that does not load, with its text: main renders the error with the offending line."""

    def __init__(self, error: HypercheckError, source: str):
        super().__init__(error.message)
        self.error = error
        self.source = source


def _load(args):
    from .. import api

    source = api.read_spec_text(args.spec)
    allow = bool(getattr(args, "allow_python", False))
    isolate = getattr(args, "isolate", None)
    if isolate is not None and not allow:
        flag = "--isolate" if isolate else "--in-process"
        raise UsageError(f"{flag} says where the spec's Python simulator runs; running it at all needs"
                         " --allow-python too")
    isolate = allow and isolate is not False
    try:
        spec = api.loads(source, args.spec, allow_python=allow, isolate=isolate,
                         folder=Path(args.spec).resolve().parent if allow else None)
    except SolverError:
        raise  # the checker's emptiness test failed: not the spec's fault, the answer is unknown (main)
    except HypercheckError as e:
        raise _BadSpec(e, source) from None
    if not args.quiet:
        for w in spec.warnings:
            print(w.render(args.spec, source), file=sys.stderr)
    return spec, source


def _check_outputs(outputs: dict[str, str | None], inputs: list[str]) -> None:
    """Refuse, before any work, outputs that cannot be written or that would overwrite an input or each other.

    ``outputs`` maps each option (``--out``) to its path; ``inputs`` are the files the run reads
    (the spec, traces, inputs).  Paths are compared as files (links and ``..`` resolved).
    """
    from ..traceio import OutputFileError, check_destination

    given = {opt: path for opt, path in outputs.items() if path}
    for opt, path in given.items():
        check_destination(path, opt)
    seen: list[tuple[str, str]] = []
    for opt, path in given.items():
        for src in inputs:
            if _same_file(path, src):
                raise OutputFileError(path, f"{opt} names a file this run reads ({src}): it would be overwritten",
                                      "write the output to another file")
        for other, before in seen:
            if _same_file(path, before):
                raise OutputFileError(path, f"{other} and {opt} name the same file: one would replace the other")
        seen.append((opt, path))


def _same_file(a: str, b: str) -> bool:
    """Whether paths ``a`` and ``b`` are one regular file (existing or to be made); a device is never one."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.exists() and pb.exists():
            return pa.is_file() and os.path.samefile(pa, pb)
    except OSError:
        return False
    return os.path.realpath(pa) == os.path.realpath(pb)


def _cmd_check(args) -> int:
    spec, _ = _load(args)
    if args.json:
        from ..present.results import check_document

        print(json.dumps(check_document(spec), indent=2))
    else:
        from ..present import report as R

        R.check_report(spec, _console(args))
    return EXIT_OK


def _read_set(paths, columns, kind):
    import numpy as np

    from ..traceio import SignalSet, read_signals

    sets = [read_signals(p, columns, kind) for p in paths]
    if len({s.values.shape[1] for s in sets}) > 1:
        desc = ", ".join(f"{p}: {s.values.shape[1]} samples" for p, s in zip(paths, sets))
        raise InputDataError(f"the {kind} files have traces of different lengths ({desc})")
    if len(sets) == 1:
        return sets[0]
    ids = []
    for p, s in zip(paths, sets):
        ids += [f"{p}:{i}" for i in s.ids]
    return SignalSet(tuple(ids), tuple(columns), np.concatenate([s.values for s in sets]), ", ".join(map(str, paths)))


def _cmd_monitor(args) -> int:
    from .. import api
    from ..present import report as R
    from ..present.plot import check_path, plot_outcome
    from ..present.results import document

    if args.plot:
        check_path(args.plot)
    if args.signal_of and not args.signal:
        raise UsageError("--signal-of says which signals --signal FILE writes: give --signal too")
    if args.signal:
        from ..present.results import SIGNAL_SUFFIXES

        if Path(args.signal).suffix not in SIGNAL_SUFFIXES:
            raise UsageError(f"--signal writes a {', '.join(SIGNAL_SUFFIXES[:-1])} or {SIGNAL_SUFFIXES[-1]} file,"
                             f" not {args.signal!r}")
    _check_outputs({"--plot": args.plot, "--signal": args.signal}, [args.spec, *args.traces])
    spec, _ = _load(args)
    if args.signal_of:
        api.signal_parts(spec, args.signal_of)  # a name that picks no conjunct: refused before any work
    if args.jobs > 1 and args.scheduler != "local":
        raise UsageError("-j sets the number of local worker processes of --scheduler local"
                         + (": a Dask cluster at an address has the workers it has (drop -j, or use"
                            " --scheduler local -j N)" if args.scheduler else
                            "; without --scheduler the traces are monitored in this process (drop -j)"))
    traces = _read_set(args.traces, spec.system.state_names, "traces")
    if args.scheduler:
        from . import distributed  # the cluster runner; it imports Dask when it connects

        with distributed.connect(args.scheduler, args.jobs if args.jobs > 1 else None) as client:
            out = api.monitor(spec, traces, evaluate=distributed.trace_set_evaluator(client),
                              signal=bool(args.signal), signal_of=args.signal_of or False)
    else:
        out = api.monitor(spec, traces, signal=bool(args.signal), signal_of=args.signal_of or False)
    if args.signal:
        from ..present.results import write_signal

        write_signal(args.signal, out.signal)
    if args.plot:
        plot_outcome(out, args.plot)
    if args.json:
        print(json.dumps(document(out), indent=2))
    else:
        R.monitor_report(out, _console(args), verbose=args.verbose)
        if args.plot:
            _console(args).print(f"wrote {R.escape(args.plot)}")
    return EXIT_OK if out.satisfied else EXIT_VIOLATED


def _cmd_simulate(args) -> int:
    from .. import api
    from ..present import report as R
    from ..present.results import document
    from ..traceio import format_csv, read_signals, write_signals, write_text

    _check_outputs({"-o": args.output}, [p for p in (args.spec, args.inputs, args.x0) if p])
    spec, source = _load(args)
    inputs = read_signals(args.inputs, spec.system.input_names, "inputs")
    x0 = read_signals(args.x0, spec.system.state_names, "initial states") if args.x0 else None
    try:
        out = api.simulate(spec, inputs, x0)
    except SimulatorError as e:
        raise _BadSpec(e, source) from None  # at the spec's 'from "..."': show the line
    if args.output and Path(args.output).suffix == ".json":  # the whole document, as synth --out writes it
        write_text(args.output, json.dumps(document(out), indent=2))
    elif args.output:
        write_signals(args.output, out.traces, out.inputs)
    if args.json:
        print(json.dumps(document(out), indent=2))
    else:
        R.simulate_report(out, args.output, _console(args))
        if not args.output and not args.quiet:
            sys.stdout.write(format_csv(out.traces, out.inputs))
    return EXIT_OK


def _write_traces(path: str, out) -> None:
    """Write the outcome's traces as CSV (states and inputs) or its whole JSON document."""
    from ..present.results import document
    from ..traceio import SignalSet, write_signals, write_text

    if Path(path).suffix == ".json":
        write_text(path, json.dumps(document(out), indent=2))
        return
    write_signals(path, SignalSet(out.names, out.spec.system.state_names, out.traces),
                  SignalSet(out.names, out.spec.system.input_names, out.inputs))


def _run_solver(args, solve, verdict_of, exits) -> int:
    """The shared body of synth and verify: solve, write --out and --plot, print JSON or the report."""
    from ..present import report as R
    from ..present.plot import check_path
    from ..solve.verdict import TraceRole

    if args.plot:
        check_path(args.plot)  # a bad picture name is refused before the solving starts
    _check_outputs({"--out": args.out, "--plot": args.plot}, [args.spec])  # so is a bad destination
    spec, source = _load(args)
    console = _console(args)
    kw = dict(time_limit=args.time_limit, solve_time_limit=args.solve_time_limit, node_limit=args.node_limit,
              max_size=args.max_size,
              mip_gap=args.mip_gap,
              iterations=args.iterations,
              max_iterations=args.max_iterations, solver=args.solver, confirm=args.confirm)
    if getattr(args, "non_vacuous", None):
        kw["non_vacuous"] = True
    if getattr(args, "min_robustness", None) is not None:
        kw["min_robustness"] = args.min_robustness
    if args.command == "verify":
        kw.update(_statistical_options(args))
    elif getattr(args, "chance", None) is not None:
        kw["chance"], kw["confidence"] = args.chance, args.confidence
    with R.live_progress(console, enabled=not (args.json or args.quiet)), _stoppable() as stopped:
        try:
            out = solve(spec, **kw)
        except HypercheckError as e:
            if e.span is None or isinstance(e, SolverError):
                raise
            raise _BadSpec(e, source) from None  # an error about a place in the spec: show the line
    # A CSV has no column for a role: the best traces of an undecided run (which do not
    # satisfy the formula) go only into a JSON document, where each is marked 'candidate'.
    keep_in_json = out.inputs is not None and TraceRole.CANDIDATE in out.roles
    return _deliver(args, out, console, stopped, exits.get(verdict_of(out), EXIT_UNKNOWN),
                    writable=out.inputs is not None, json_only=keep_in_json,
                    json_only_note="no plan, only candidates that do not satisfy the formula (use a .json file to"
                                   " keep them, marked as candidates)")


def _statistical_options(args) -> dict:
    """verify's keyword arguments for --chance, each option refused where it has no effect."""
    given = {flag: v for flag, v in (("--prob-at-least", args.prob_at_least), ("--indifference", args.indifference),
                                     ("--confidence", args.confidence), ("--samples", args.samples),
                                     ("--width", args.width)) if v is not None}
    if not args.chance:
        if given:
            raise UsageError(f"{', '.join(given)} {'asks' if len(given) == 1 else 'ask'} for statistical model"
                             " checking: add --chance")
        return {}
    test = args.prob_at_least is not None
    for flag in (("--samples", "--width") if test else ("--indifference",)):
        if flag in given:
            raise UsageError(f"{flag} does nothing {'with' if test else 'without'} --prob-at-least: "
                             + ("the sequential test draws samples until it decides" if test
                                else "it is the sequential test's indifference half-width"))
    kw: dict = {"chance": True, "prob_at_least": args.prob_at_least, "samples": args.samples}
    for name, v in (("confidence", args.confidence), ("indifference", args.indifference), ("width", args.width)):
        if v is not None:
            kw[name] = v
    return kw


def _deliver(args, out, console, stopped, code: int, *, writable: bool, json_only: bool, json_only_note: str) -> int:
    """Write ``--out`` and ``--plot``, print the report or the JSON document, and give the exit code.

    ``writable``: the outcome has traces to write; ``json_only``: they may only go into a JSON
    document (their role has no column in a CSV), else ``json_only_note`` says why nothing was written.
    """
    from ..present import report as R
    from ..present.plot import plot_outcome
    from ..present.results import document

    skipped_out = bool(args.out and writable and json_only and Path(args.out).suffix != ".json")
    written = None
    if args.out and writable and not skipped_out:
        _write_traces(args.out, out)
        written = args.out
    wrote = plot_outcome(out, args.plot) if args.plot and out.traces is not None else None
    if args.json:
        print(json.dumps(document(out), indent=2))
    else:
        R.report(out, console, verbose=args.verbose, wrote=written)
        esc = R.escape
        if written:
            console.print(f"wrote {esc(str(written))}")
        if skipped_out:
            console.print(f"[yellow]note:[/] {esc(args.out)} not written: {esc(json_only_note)}")
        if args.plot:
            console.print(f"wrote {esc(str(wrote))}" if wrote
                          else f"[yellow]note:[/] no traces to plot; {esc(args.plot)} not written")
    if stopped:
        print(f"hypercheck: stopped by {stopped[0]}", file=sys.stderr)
        return EXIT_SIGNAL[stopped[0]]
    return code


# The signals that stop a run the way Ctrl-C does (SIGHUP: the terminal went away), and the exit
# status of each: 128 + the signal's number, as shells report it.
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
EXIT_SIGNAL = {s.name: 128 + s.value for s in STOP_SIGNALS}


@contextlib.contextmanager
def _stoppable():
    """SIGINT, SIGTERM and SIGHUP ask the run to stop (the solver is cut short, the best candidate kept).

    Yields a list that holds the signal's name once one came. A second SIGINT stops at
    once (KeyboardInterrupt: nothing is kept). Outside the main thread, signals cannot be
    caught; the run is then not stoppable this way.
    """
    from ..solve.limits import clear_stop, request_stop

    got: list[str] = []

    def handler(signum, frame):
        name = signal.Signals(signum).name
        if got and signum == signal.SIGINT:
            raise KeyboardInterrupt
        if not got:
            got.append(name)
            request_stop(f"interrupted by {name}")
        blackbox = sys.modules.get("hypercheck.semantics.blackbox")
        if blackbox is not None:  # inside a simulator call: end it (the search keeps its best)
            blackbox.interrupt(f"interrupted by {name}")

    try:
        saved = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    except ValueError:  # not the main thread
        saved = {}
    clear_stop()
    try:
        yield got
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
        clear_stop()


def _cmd_verify(args) -> int:
    from .. import api
    from ..solve.verdict import Verdict

    return _run_solver(args, api.verify, lambda o: o.verdict,
                       {Verdict.HOLDS: EXIT_OK, Verdict.VIOLATED: EXIT_VIOLATED, Verdict.ESTIMATED: EXIT_OK})


def _cmd_synth(args) -> int:
    from .. import api
    from ..solve.verdict import SynthStatus

    return _run_solver(args, api.synth, lambda o: o.status,
                       {SynthStatus.PLAN: EXIT_OK, SynthStatus.INFEASIBLE: EXIT_VIOLATED})


def _cmd_falsify(args) -> int:
    from .. import api
    from ..present import report as R
    from ..present.plot import check_path

    if args.plot:
        check_path(args.plot)
    _check_outputs({"--out": args.out, "--plot": args.plot}, [args.spec])
    spec, source = _load(args)
    console = _console(args)
    with R.live_progress(console, enabled=not (args.json or args.quiet)), _stoppable() as stopped:
        try:
            out = api.falsify(spec, budget=args.budget, time_limit=args.time_limit, seed=args.seed,
                              optimizer=args.optimizer, control_points=args.control_points,
                              interpolation=args.interpolation, jobs=args.jobs)
        except HypercheckError as e:
            if e.span is None or isinstance(e, SolverError):
                raise
            raise _BadSpec(e, source) from None
    # A CSV has no column for a role: the closest traces of a search that found nothing (they
    # satisfy the formula) go only into a JSON document, where each is marked 'closest'.
    return _deliver(args, out, console, stopped, EXIT_VIOLATED if out.falsified else EXIT_UNKNOWN,
                    writable=out.traces is not None, json_only=not out.falsified,
                    json_only_note="no counterexample, only the closest traces, which satisfy the formula (use a"
                                   " .json file to keep them, marked as closest)")


def _cmd_test(args) -> int:
    from ..present import report as R
    from .regress import collect, regression_document, run_all

    files = collect(args.paths)
    console = R.make_console()  # --quiet trims the table, it does not silence the summary
    t0 = time.perf_counter()
    if args.scheduler and args.scheduler != "local" and args.jobs > 1:
        raise UsageError("-j sets the number of local worker processes; a Dask cluster at an address has the"
                         " workers it has (drop -j, or use --scheduler local -j N)")
    with contextlib.ExitStack() as stack:
        client = None
        if args.scheduler:
            from . import distributed  # the cluster runner; it imports Dask when it connects

            client = stack.enter_context(distributed.connect(args.scheduler, args.jobs if args.jobs > 1 else None))
        with R.live_regression(console, len(files), enabled=not (args.json or args.quiet)) as tick:
            if client is not None:
                results = distributed.run_all(client, files, time_limit=args.time_limit, on_result=tick)
            else:
                results = run_all(files, jobs=args.jobs, time_limit=args.time_limit, on_result=tick)
    wall = time.perf_counter() - t0
    if args.json:
        print(json.dumps({**regression_document(results), "wall_seconds": wall}, indent=2))
    else:
        R.regression_report(results, console, quiet=args.quiet, wall=wall)
    return EXIT_OK if all(r.passed for r in results) else EXIT_VIOLATED


COMMANDS = {"test": _cmd_test, "check": _cmd_check, "monitor": _cmd_monitor, "simulate": _cmd_simulate,
            "synth": _cmd_synth, "verify": _cmd_verify,
            "falsify": _cmd_falsify}


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code.

    With ``--json`` every exit prints one JSON document on stdout, errors included
    (``docs/json.md``, "Errors"); the human-readable error still goes to stderr.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    _Parser.json_errors = "--json" in argv
    try:
        args = _parser(_subcommand(argv)).parse_args(argv)
    finally:
        _Parser.json_errors = False
    as_json = bool(getattr(args, "json", False))
    from .. import api  # numpy, lark and the rest: the bulk of start-up

    _end_startup()
    try:
        with api.deep_stack("processed"):
            return COMMANDS[args.command](args)
    except _BadSpec as bad:
        print(bad.error.render(args.spec, bad.source), file=sys.stderr)
        if as_json:
            _print_error_json(args.command, EXIT_BAD_INPUT, _entries(bad.error, args.spec))
        return EXIT_BAD_INPUT
    except (SolverError, ClusterLost) as e:
        # The solver (or the cluster) failed in a way that is not a verdict: the answer is unknown, with the cause.
        print(f"hypercheck: unknown: {e.message}", file=sys.stderr)
        if as_json:
            from ..present.results import error_entry

            _print_error_json(args.command, EXIT_UNKNOWN,
                              [error_entry("cluster" if isinstance(e, ClusterLost) else "solver", e.message)])
        return EXIT_UNKNOWN
    except HypercheckError as e:
        where = getattr(args, "spec", None) or getattr(e, "path", None) or "hypercheck"
        print(e.render(where), file=sys.stderr)
        if as_json:
            _print_error_json(args.command, EXIT_BAD_INPUT, _entries(e, where))
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        # The reader of stdout went away (`| head`): stop quietly, as Unix tools do, with the
        # status of a write to a closed pipe (128 + SIGPIPE); it is neither a verdict nor a bug.
        _silence_stdout()
        return EXIT_PIPE
    except Exception as e:  # noqa: BLE001 - a bug must still end in a clear message and exit code
        if not _caused_by_interrupt(e):
            return _internal_error(args, as_json, e)
        return _interrupted(args, as_json)  # a Ctrl-C that an import turned into its own error
    except KeyboardInterrupt:
        return _interrupted(args, as_json)


def _interrupted(args, as_json: bool) -> int:
    print("hypercheck: interrupted", file=sys.stderr)
    if as_json:
        from ..present.results import error_entry

        _print_error_json(args.command, 130, [error_entry("interrupted", "interrupted")])
    return 130


def _caused_by_interrupt(e: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in ``e``'s chain (an extension module's import can wrap one in its own error)."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def _internal_error(args, as_json: bool, e: Exception) -> int:
    if args.debug or os.environ.get("HYPERCHECK_DEBUG"):
        traceback.print_exception(e)
    print(f"hypercheck: internal error: {type(e).__name__}: {e}\n"
          "  this is a bug in hypercheck; re-run with --debug for the traceback", file=sys.stderr)
    if as_json:
        from ..present.results import error_entry

        _print_error_json(args.command, EXIT_INTERNAL, [error_entry("internal error", f"{type(e).__name__}: {e}")])
    return EXIT_INTERNAL


EXIT_PIPE = 141


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # no real stdout (embedded, or replaced in tests)
        pass


def _exit_at_once(signum, frame) -> None:  # noqa: ARG001 - a signal handler's signature
    """During start-up nothing is running or being written: a Ctrl-C ends the process at once, quietly.

    (Raised as KeyboardInterrupt inside numpy's or lark's import, it printed their traceback.)
    """
    os.write(2, b"hypercheck: interrupted\n")
    os._exit(128 + signum)


def _end_startup() -> None:
    """Ctrl-C raises KeyboardInterrupt again (main answers it), once the imports of start-up are done."""
    with contextlib.suppress(ValueError):  # not the main thread
        if signal.getsignal(signal.SIGINT) is _exit_at_once:
            signal.signal(signal.SIGINT, signal.default_int_handler)


def run() -> None:
    """Console-script entry point."""
    with contextlib.suppress(ValueError):
        signal.signal(signal.SIGINT, _exit_at_once)
    # OpenBLAS (numpy's BLAS) starts a worker thread per core when numpy is imported, and each
    # spins for about 2^28 cycles before it sleeps: some 0.05 s of CPU in a process that lives a
    # few tenths of a second. 2^4 cycles lets them sleep at once; they still work in parallel when
    # a product is large enough. A value the user set is kept. This must precede numpy's import.
    os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "4")
    raise SystemExit(main())
