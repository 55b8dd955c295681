"""Outcomes as plain JSON documents (``--json``, ``--out FILE.json``, ``api.to_dict(outcome)``).

The schema is documented in ``docs/json.md``; ``SCHEMA`` changes only when a
field is removed or changes meaning (new fields may be added within a version).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

from ..solve.outcome import FalsifyOutcome, MonitorOutcome, SimulationOutcome, SynthOutcome, VerifyOutcome

SCHEMA = "hypercheck-result/1"


def _num(v):
    """A float for JSON: None for missing, and non-finite values as None too (JSON has no inf)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _round(it) -> dict:
    return {"level": it.level, "round": it.round, "candidate_robustness": _num(it.candidate_robustness),
            "counterexample_robustness": _num(it.counterexample_robustness), "source": it.source.value,
            "seconds": it.seconds, "note": it.note}


def _solve(r) -> dict:
    return {"phase": r.phase, "status": r.status.value, "seconds": r.seconds, "encode_seconds": r.encode_seconds,
            "validate_seconds": r.validate_seconds, "variables": r.size.get("variables"),
            "binaries": r.size.get("binaries"), "rows": r.size.get("rows"), "value": _num(r.value),
            "true_robustness": _num(r.true_robustness), "accepted": r.accepted, "nodes": r.nodes,
            "cuts": r.cuts, "gap": _num(r.gap)}


def _traces(out) -> dict:
    if out.traces is None:
        return {}
    return {n: {"role": role, "states": out.traces[i].tolist(), "inputs": out.inputs[i].tolist()}
            for i, (n, role) in enumerate(zip(out.names, out.roles))}


def _head(out, command: str) -> dict:
    return _spec_head(out.spec, command)


def _spec_head(spec, command: str) -> dict:
    return {
        "schema": SCHEMA,
        "command": command,
        "spec": spec.path,
        "system": spec.system.name,
        "prefix": [{"quantifier": q.kind.value, "trace": q.name} for q in spec.prefix],
        "horizon": spec.horizon,
        "expect": spec.expect,
    }


def check_document(spec) -> dict:
    """The document of ``hypercheck check --json``: the spec's head, as every document has it, and its summary."""
    from .summary import spec_summary

    summary = spec_summary(spec)
    del summary["path"]  # the head's "spec"
    return {**_spec_head(spec, "check"), "verdict": "ok", "summary": summary}


def _milp(out) -> dict | None:
    size = out.milp_size
    if not size:
        return None
    big = out.solves[-1].big_m
    return {"variables": size.get("variables"), "binaries": size.get("binaries"), "rows": size.get("rows"),
            "big_m_max": big[0], "big_m_median": big[1]}


def _solver_fields(out) -> dict:
    """The fields synth and verify documents share: how the run went and the traces it gives."""
    return {
        "linearised": out.linearised,
        "linearised_by": [{"line": p.span.line if p.span else None, "column": p.span.column if p.span else None,
                           "what": p.what} for p in out.linearised_by],
        "disturbed": (None if out.disturbed is None else
                      {"disturbances": list(out.disturbed.disturbances), "scenarios": out.disturbed.scenarios,
                       "nominal": list(out.disturbed.nominal), "shared_drift": out.disturbed.shared}),
        "milp": _milp(out),
        "solves": [_solve(r) for r in out.solves],
        "iterations": [_round(it) for it in out.rounds],
        "timings": dict(out.seconds),
        "reasons": list(out.reasons),
        "warnings": list(out.warnings),
        "wall_clock_limited": out.wall_clock_limited,
        "states": list(out.spec.system.state_names),
        "inputs": list(out.spec.system.input_names),
        "traces": _traces(out),
    }


def synth_document(out) -> dict:
    """The JSON document of a synthesis outcome."""
    doc = _head(out, "synth")
    doc.update({
        "verdict": out.status,
        "certainty": out.certainty,
        "how": out.how,
        "message": out.message,
        "robustness": _num(out.robustness),
        "robustness_of": out.robustness_of,
        "robustness_floor": _num(out.robustness_floor),
        "robust": out.robust,
        "objective": _num(out.objective),
        "optimal": out.optimal,
        "gap": _num(out.gap),
        "relative_gap": _num(out.relative_gap),
        "cuts": out.cuts,
        "min_robustness": out.min_robustness,
        "chance": (None if out.chance is None else
                   {"samples": out.chance.samples, "violations": out.chance.violations,
                    "epsilon": out.chance.epsilon, "confidence": out.chance.confidence,
                    "asked": out.chance.chance, "scenarios": out.chance.scenarios, "rounds": out.chance.rounds}),
        "plan": ({"trace": out.names[0], "inputs": out.inputs[0].tolist()} if out.inputs is not None else None),
        **_solver_fields(out),
    })
    return doc


def verify_document(out) -> dict:
    """The JSON document of a verification outcome."""
    doc = _head(out, "verify")
    doc.update({"verdict": out.verdict, "certainty": out.certainty, "message": out.message,
                **_solver_fields(out), "probability": _probability(out.probability)})
    return doc


def _probability(p) -> dict | None:
    """verify --chance's measurement (None for a model check)."""
    if p is None:
        return None
    return {"samples": p.samples, "holds": p.holds, "out_of_bounds": p.out_of_bounds, "estimate": _num(p.estimate),
            "confidence": p.confidence, "lower": _num(p.lower), "upper": _num(p.upper), "asked": p.asked,
            "indifference": p.indifference, "decision": p.decision, "seed": p.seed}


def falsify_document(out) -> dict:
    """The JSON document of a falsification: violated with a counterexample, or unknown (never holds)."""
    doc = _head(out, "falsify")
    doc.update({
        "verdict": out.verdict,
        "certainty": out.certainty,
        "message": out.message,
        "falsified": out.falsified,
        "robustness": _num(out.robustness),
        "simulations": out.simulations,
        "simulations_to_falsify": out.simulations_to_falsify,
        "budget": out.budget,
        "optimizer": out.optimizer,
        "control_points": out.control_points,
        "interpolation": out.interpolation,
        "seed": out.seed,
        "progress": [{"simulations": n, "robustness": _num(r)} for n, r in out.progress],
        "timings": dict(out.seconds),
        "reasons": list(out.reasons),
        "warnings": list(out.warnings),
        "wall_clock_limited": out.wall_clock_limited,
        "states": list(out.spec.system.state_names),
        "inputs": list(out.spec.system.input_names),
        "traces": _traces(out),
    })
    return doc


def monitor_document(out) -> dict:
    """The JSON document of a monitoring outcome (exact over the given traces)."""
    sig = out.traces
    doc = _head(out, "monitor")
    doc.update({
        "verdict": out.verdict,
        "certainty": out.certainty,
        "robustness": _num(out.robustness),
        "robust": out.robust,
        "trace_count": len(sig.ids),
        "samples": int(sig.values.shape[1]),
        "choices": [{"quantifier": c.quantifier.kind.value, "variable": c.quantifier.name,
                     "trace": sig.ids[c.trace], "role": c.role} for c in out.choices],
        "timings": dict(out.seconds),
        "warnings": list(out.warnings),
        "states": list(out.spec.system.state_names),
    })
    return doc


def simulate_document(out) -> dict:
    """The JSON document of a simulation: the rollouts, in the shape of synth's and verify's ``traces``, without roles.

    A simulation evaluates no formula, so the document has no verdict and no certainty.
    """
    doc = _head(out, "simulate")
    sig, u = out.traces, out.inputs
    doc.update({
        "trace_count": len(sig.ids),
        "samples": int(sig.values.shape[1]),
        "timings": dict(out.seconds),
        "warnings": list(out.warnings),
        "states": list(sig.columns),
        "inputs": list(u.columns),
        "traces": {tid: {"states": sig.values[i].tolist(), "inputs": u.values[i].tolist()}
                   for i, tid in enumerate(sig.ids)},
    })
    return doc


def document(out: SynthOutcome | VerifyOutcome | FalsifyOutcome | MonitorOutcome | SimulationOutcome) -> dict:
    """The JSON document of any outcome."""
    match out:
        case SynthOutcome():
            return synth_document(out)
        case VerifyOutcome():
            return verify_document(out)
        case FalsifyOutcome():
            return falsify_document(out)
        case MonitorOutcome():
            return monitor_document(out)
        case SimulationOutcome():
            return simulate_document(out)
    raise TypeError(f"not an outcome: {type(out).__name__}")


def error_document(command: str | None, exit_code: int, errors: list[dict]) -> dict:
    """The JSON document of a run that ended in an error (bad input, exit 2; a bug, exit 4; interrupted).

    Each error is ``{"kind", "message", "path", "line", "column", "hint"}`` (position fields
    null where the error has none).
    """
    return {"schema": SCHEMA, "command": command, "verdict": "error", "exit_code": exit_code, "errors": errors}


def error_entry(kind: str, message: str, path: str | None = None, span=None, hint: str | None = None) -> dict:
    return {"kind": kind, "message": message, "path": path, "line": span.line if span else None,
            "column": span.column if span else None, "hint": hint}


# ---------------------------------------------------------------- the robustness signal

SIGNAL_SUFFIXES = (".csv", ".npz", ".json")


def _bool_word(b) -> str:
    return "true" if b else "false"


def signal_columns(sig) -> list[tuple[str, object, object]]:
    """``(suffix, robustness, holds)`` per signal: the formula's ("") then each part's (" 1", " 2", ...)."""
    return [("", sig.robustness, sig.holds)] + [(f" {i}", p.robustness, p.holds)
                                                 for i, p in enumerate(sig.parts, 1)]


def signal_csv(sig, rows: int = 1 << 16) -> Iterator[bytes]:
    """The signal as CSV, a block of ``rows`` lines at a time: one row per t (the longest signal's
    times), the columns ``t, robustness, holds`` and, for each part, ``robustness N, holds N``; a
    cell is blank where its signal is not defined. Numbers are written as ``repr`` writes them."""
    import numpy as np

    from ..csvblocks import float_text, int_text, join_rows

    cols = signal_columns(sig)
    yield ",".join(["t"] + [x for s, _, _ in cols for x in (f"robustness{s}", f"holds{s}")]).encode() + b"\n"
    length = max(len(r) for _, r, _ in cols)
    for start in range(0, length, rows):
        stop = min(length, start + rows)
        fields = [int_text(np.arange(start, stop))]
        for _, r, h in cols:
            r, h = np.asarray(r[start:stop]), np.asarray(h[start:stop], dtype=bool)
            blank = np.zeros(stop - start - len(r), dtype="S1")  # past this signal's end
            fields += [np.concatenate([float_text(r), blank]) if len(r) else blank,
                       np.concatenate([np.where(h, b"true", b"false"), blank]) if len(h) else blank]
        yield join_rows(fields)


def signal_document(sig) -> dict:
    """The signal as JSON: non-finite robustness values are null (JSON has no inf), as in every document."""
    def one(r, h) -> dict:
        return {"t": list(range(len(r))), "robustness": [_num(float(v)) for v in r], "holds": [bool(b) for b in h]}

    return {**one(sig.robustness, sig.holds),
            "parts": [{"formula": p.formula, **one(p.robustness, p.holds)} for p in sig.parts]}


def write_signal(path: str, sig) -> None:
    """The signal to ``path``: CSV (:func:`signal_csv`), JSON (:func:`signal_document`) or .npz (arrays
    ``t``, ``robustness``, ``holds``, and ``robustness_N``, ``holds_N``, ``formula_N`` per part), atomically."""
    import json
    from pathlib import Path

    import numpy as np

    from ..traceio import replacing, write_text

    suffix = Path(path).suffix
    if suffix == ".csv":
        with replacing(path) as tmp, open(tmp, "wb") as f:
            for block in signal_csv(sig):
                f.write(block)
    elif suffix == ".json":
        write_text(path, json.dumps(signal_document(sig), indent=1))
    else:
        arrays: dict = {"t": np.arange(len(sig.robustness)), "robustness": sig.robustness, "holds": sig.holds}
        for i, p in enumerate(sig.parts, 1):
            arrays.update({f"robustness_{i}": p.robustness, f"holds_{i}": p.holds, f"formula_{i}": np.array(p.formula)})
        with replacing(path) as tmp:
            np.savez(tmp, **arrays)
