"""The ways of deciding a SolvePlan problem, one module each, over the shared :class:`~..plan.Planner`.

* :mod:`.exact`: linear dynamics and affine predicates, the exact two-phase MILP and the boundary rules;
* :mod:`.relaxation`: nonlinear dynamics over their sound relaxation (its "infeasible" is a proof);
* :mod:`.linearisation`: sequential linearisation with a trust region (finds plans, proves nothing);
* :mod:`.leader`: leader first, for several decision traces with a guard on the first one.

Which runs, in what order and with what fallback, is :mod:`..portfolio`'s alone.
"""
