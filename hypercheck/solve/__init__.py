"""Deciding specs: the MILP form, the encoder, the planner (SolvePlan), recursive CEGIS, falsification,
the solver backends, progress events, and the verdict rules."""
