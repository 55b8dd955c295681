"""Fuzz families of issue 15, at a size that fits CI: nothing but the error family escapes.

Three families, each with a fixed seed so a failure is reproducible:

* **mutations of the shipped specs**: one to three token edits (deletions,
  repeats, extreme numbers, keywords in the wrong place) of every spec under
  ``specs/``. ``api.loads`` either returns a spec or raises the project's
  error family; a mutant that loads is then simulated and monitored on a
  random input sequence, and (slow) verified under a small budget;
* **well-typed random formulas on the shipped systems**: each shipped system
  with random one- and two-trace formulas over its states (thresholds inside
  the declared bounds, intervals inside the horizon), verified under a node
  and time budget; the outcome's witness or counterexample is re-checked by
  the monitor here, independently of the engine;
* **the command line**: mutants through ``hypercheck check`` and
  ``hypercheck verify --json`` in-process: exit codes 0-3 only, never
  "internal error".

Warnings are errors inside each run: a RuntimeWarning leaking from numpy is
a defect too (issue 15's wrong verdict began as one).
"""

from __future__ import annotations

import json
import random
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from hypercheck import api, cli
from hypercheck.errors import HypercheckError

ROOT = Path(__file__).resolve().parent.parent
SPECS = sorted((ROOT / "specs").rglob("*.hstl"))
TEXTS = [p.read_text() for p in SPECS]

_TOKEN = re.compile(r"\d+\.\d*(?:e[+-]?\d+)?|\d+(?:e[+-]?\d+)?|[A-Za-z_]\w*|<=|>=|==|!=|<->|->|\S")
_NUMBERS = ["0", "1", "-1", "2", "0.0", "3.5", "100", "1e300", "1e-300", "9e307", "-9e307", "1e400", "1e-400"]
_WORDS = ["a", "b", "x", "pos", "G", "F", "U", "exists", "forall", "horizon", "pi", "sin", "abs", "min", "max",
          "in", "not", "true", "false", "define", "region", "param", "option", "maximize", "minimize",
          "robustness", "box", "union", "end", "system", "state", "input", "next", "init", "output"]
_PUNCT = ["(", ")", "[", "]", ",", ".", "+", "-", "*", "/", "^", "<=", ">=", "!", "&", "|", "->", "=", ":", ".."]


def mutate(text: str, rng: random.Random) -> str:
    for _ in range(rng.randint(1, 3)):
        spans = [m.span() for m in _TOKEN.finditer(text)]
        i, j = spans[rng.randrange(len(spans))]
        tok, r = text[i:j], rng.random()
        if r < 0.2:
            new = ""
        elif r < 0.4 and tok[0].isdigit():
            new = rng.choice(_NUMBERS)
        elif r < 0.6:
            new = rng.choice(_WORDS)
        elif r < 0.75:
            new = rng.choice(_PUNCT)
        elif r < 0.9:
            k, m = spans[rng.randrange(len(spans))]
            new = text[k:m]
        else:
            new = f"{tok} {tok}"
        text = text[:i] + new + text[j:]
    return text


def _mutants(count: int, seed: int) -> list[str]:
    rng = random.Random(seed)
    return [mutate(rng.choice(TEXTS), rng) for _ in range(count)]


def _load(text: str):
    """The spec, or None for a spec the checker refuses; anything else fails the test."""
    try:
        return api.loads(text)
    except HypercheckError:
        return None


def _rollouts(spec, rng: np.random.Generator, count: int):
    """``count`` rollouts of uniformly random inputs within their declared bounds (a normal disturbance,
    which has none, from its law)."""
    sys_ = spec.system
    u = np.empty((count, spec.horizon, len(sys_.inputs)))
    for k, d in enumerate(sys_.inputs):
        if d.law is not None and d.law[0] == "normal":
            u[:, :, k] = rng.normal(d.law[1], d.law[2], size=(count, spec.horizon))
        else:
            u[:, :, k] = d.lo + (d.hi - d.lo) * rng.random((count, spec.horizon))
    return api.simulate(spec, u)


@pytest.mark.slow
def test_mutated_shipped_specs_load_or_raise_the_error_family():
    rng = np.random.default_rng(15)
    loaded = simulated = 0
    for text in _mutants(2000, seed=15):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            spec = _load(text)
            if spec is None:
                continue
            loaded += 1
            if spec.horizon > 60 or not spec.system.inputs:
                continue
            try:
                sim = _rollouts(spec, rng, 1)
                api.monitor(spec, sim.traces)
            except HypercheckError:
                continue
            simulated += 1
    # The family must exercise the later stages too, not only the parser.
    assert loaded > 150 and simulated > 150, (loaded, simulated)


@pytest.mark.slow
def test_mutated_shipped_specs_verify_or_raise_the_error_family():
    verified = 0
    for text in _mutants(1500, seed=1515):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            spec = _load(text)
            if spec is None or spec.horizon > 25:
                continue
            try:
                api.verify(spec, time_limit=2, node_limit=200)
            except HypercheckError:
                continue
            verified += 1
    assert verified > 60, verified


_SYSTEM = re.compile(r"^system\b.*?^end\b", re.S | re.M)


class _Formulas:
    """Random well-typed formula text over the states of one system."""

    def __init__(self, rng: random.Random, states, traces: list[str], horizon: int):
        self.r, self.states, self.traces, self.N = rng, states, traces, horizon

    def atom(self) -> str:
        r, d = self.r, self.r.choice(self.states)
        a = r.choice(self.traces)
        lo, hi = max(d.lo, -1e3), min(d.hi, 1e3)
        c = round(lo + (hi - lo) * r.random(), 3)
        op = r.choice(["<=", ">=", "<", ">"])
        if len(self.traces) > 1 and r.random() < 0.3:
            b = r.choice([t for t in self.traces if t != a])
            return f"{a}.{d.name} - {b}.{d.name} {op} {round((hi - lo) * (r.random() - 0.5), 3)}"
        if r.random() < 0.2:
            e = r.choice(self.states)
            return f"{a}.{d.name} + 2 * {a}.{e.name} {op} {c}"
        return f"{a}.{d.name} {op} {c}"

    def formula(self, budget: int, size: int) -> str:
        r = self.r
        if size <= 1:
            return self.atom()
        k = r.randrange(8)
        if k == 0:
            return f"!({self.formula(budget, size - 1)})"
        if k in (1, 2, 3):
            op = ["&", "|", "->"][k - 1]
            return f"({self.formula(budget, size // 2)}) {op} ({self.formula(budget, size // 2)})"
        if budget <= 0:
            return self.atom()
        lo = r.randint(0, budget)
        hi = r.randint(lo, budget)
        if k in (4, 5):
            return f"{'F' if k == 4 else 'G'}[{lo}, {hi}] ({self.formula(budget - hi, size - 1)})"
        if k == 6:
            return f"({self.formula(budget - hi, size // 2)}) U[{lo}, {hi}] ({self.formula(budget - hi, size // 2)})"
        return self.atom()


def _random_specs(count: int, seed: int) -> list[str]:
    rng = random.Random(seed)
    systems = []
    for text in TEXTS:
        spec = api.loads(text)
        taken = set(spec.system.state_names) | set(spec.system.input_names) | {o.name for o in spec.system.outputs}
        free = [t for t in ("a", "b", "c", "d", "r", "q") if t not in taken]
        systems.append((_SYSTEM.search(text).group(0), spec.system.states, free))
    out = []
    for _ in range(count):
        block, states, free = rng.choice(systems)
        horizon = rng.randint(1, 6)
        traces = free[: rng.choice([1, 1, 2])]
        gen = _Formulas(rng, states, traces, horizon)
        kinds = [rng.choice(["exists", "forall"]) for _ in traces]
        prefix = " ".join(f"{q} {t}." for q, t in zip(kinds, traces))
        out.append(f"{block}\nhorizon {horizon}\nformula {prefix} {gen.formula(horizon, rng.randint(1, 6))}\n")
    return out


def _recheck(spec, out, rng: np.random.Generator) -> bool:
    """One-trace verdicts against the monitor, independently of the engine; True when one was checked.

    A witness (``exists``, holds) or counterexample (``forall``, violated) must give the same
    verdict when monitored here; a proved ``forall`` that holds must hold on random rollouts,
    and a proved ``exists`` that is violated must fail on all of them.
    """
    verdict = str(out.verdict)
    if len(spec.prefix) != 1 or verdict == "unknown":
        return False
    kind = spec.prefix[0].kind.value
    if out.traces is not None:
        assert str(api.monitor(spec, out.traces).verdict) == verdict, (verdict, kind)
        return True
    if str(out.certainty) != "proved" or (kind, verdict) not in (("forall", "holds"), ("exists", "violated")):
        return False
    try:
        states = _rollouts(spec, rng, 64).traces.values
    except HypercheckError:  # integer inputs, or an initial set the sampler cannot draw from
        return False
    # Traces of the system stay within the declared state bounds; rollouts that leave them are not traces.
    lo = np.array([d.lo for d in spec.system.states])
    hi = np.array([d.hi for d in spec.system.states])
    inside = states[((states >= lo) & (states <= hi)).all(axis=(1, 2))]
    if not len(inside):
        return False
    sample = api.monitor(spec, inside)
    assert str(sample.verdict) == verdict, (verdict, kind)
    return True


@pytest.mark.slow
def test_random_formulas_on_the_shipped_systems_verify_without_internal_errors():
    rng = np.random.default_rng(150)
    decided = rechecked = 0
    for text in _random_specs(1000, seed=150):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            spec = api.loads(text)
            try:
                out = api.verify(spec, time_limit=5, node_limit=500)
            except HypercheckError:
                continue
            decided += str(out.verdict) != "unknown"
            rechecked += _recheck(spec, out, rng)
    # Node limits decide (the time limit is a safety net), so these counts do not move with load.
    assert decided > 800 and rechecked > 500, (decided, rechecked)


@pytest.mark.slow
def test_mutants_through_the_command_line_exit_0_to_3_and_never_internally(tmp_path, capsys):
    """``check`` and ``verify --json`` on mutants: a verdict, bad input (2) or unknown (3), never exit 4."""
    path = tmp_path / "mutant.hstl"
    codes: dict[int, int] = {}
    for i, text in enumerate(_mutants(300, seed=1500)):
        path.write_text(text)
        argv = ["check", str(path)] if i % 2 else ["verify", str(path), "--json", "--time-limit", "2",
                                                     "--node-limit", "200"]
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            code = cli.main(argv)
        out, err = capsys.readouterr()
        assert code in (0, 1, 2, 3) and "internal error" not in err, (code, err[-500:], text)
        if argv[0] == "verify" and code != 2:
            assert json.loads(out)["command"] == "verify"
        codes[code] = codes.get(code, 0) + 1
    assert codes.get(2, 0) > 100 and codes.get(0, 0) + codes.get(1, 0) > 20, codes
