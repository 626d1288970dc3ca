"""The strict-priority core: one level solve per method, and the solvers built on it.

- :mod:`.gram_schmidt`: the compiled Gram-Schmidt solve of every level (the
  stack's fast solver, inside its compiled step), which declines a level above its
  condition limit;
- :mod:`.svd`: the rank-revealing SVD solve of the same equations (the fallback,
  and the solver of the constrained cascade's levels);
- :mod:`.solvers`: the solver interface a :class:`~pinodual.TaskStack` is given
  by name or by instance: equality-only (``"fast"``, ``"svd"``) and constrained
  (``"daqp-hierarchical"``, ``"cascade"``, in :mod:`pinodual.control.hierarchy`).
"""
