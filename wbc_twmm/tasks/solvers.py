"""QP back-ends by name: the warm-started proxsuite QP (default) or any solver of ``qpsolvers``.

A :class:`~wbc_twmm.stack.TaskStack` hands every QP level to the back-end ``solver=`` names, through the one
interface of :class:`wbc_twmm.tasks.qp.Backend` (its reduction of the equalities and its polish are shared, so the
back-ends differ only in the core solve of an inequality-constrained QP):

- ``"proxqp"``: :class:`~wbc_twmm.tasks.qp.WarmQP`, proxsuite dense QPs kept alive and warm-started (the fast path;
  proxsuite is a dependency).
- any other name of ``qpsolvers.available_solvers`` (``"osqp"``, ``"quadprog"``, ``"daqp"``, …): :class:`QpsolversQP`,
  a fresh ``qpsolvers.solve_problem`` call per solve, imported only when asked for (``qpsolvers`` is an optional
  dependency).
"""

from __future__ import annotations

import numpy as np

from .qp import Backend, Reduced, WarmQP, eliminate

__all__ = ["DEFAULT_SOLVER", "QpsolversQP", "check_solver", "eliminate", "installed_solvers", "make_qp"]

DEFAULT_SOLVER = "proxqp"
"""The back-end a stack uses unless told otherwise."""


def installed_solvers() -> tuple[str, ...]:
    """Names ``solver=`` accepts here: ``"proxqp"`` and the solvers ``qpsolvers`` finds installed."""
    try:
        import qpsolvers
    except ImportError:
        return (DEFAULT_SOLVER,)
    return (DEFAULT_SOLVER, *sorted(s for s in qpsolvers.available_solvers if s != DEFAULT_SOLVER))


def check_solver(name: str) -> str:
    """``name`` if it is an installed back-end.

    Raises:
        ValueError: naming the field and listing the installed back-ends.
    """
    if name == DEFAULT_SOLVER:
        return name
    installed = installed_solvers()
    if not isinstance(name, str) or name not in installed:
        raise ValueError(f"solver must be one of the installed QP solvers {list(installed)}, got {name!r}")
    return name


def make_qp(solver: str, eps_abs: float, max_iter: int) -> Backend:
    """A back-end (``solver`` already checked by :func:`check_solver`).

    Args:
        solver: ``"proxqp"`` or a ``qpsolvers`` name.
        eps_abs: tolerance of the iterative solvers (proxqp, OSQP); the active-set ones (quadprog, daqp) are exact.
        max_iter: iteration limit of the iterative solvers.
    """
    if solver == DEFAULT_SOLVER:
        return WarmQP(eps_abs, max_iter)
    return QpsolversQP(solver, eps_abs, max_iter)


class QpsolversQP(Backend):
    """One ``qpsolvers`` solver called afresh on each reduced problem (lo ≤ G·y ≤ hi rewritten as G·y ≤ h).

    Args:
        solver: a name of ``qpsolvers.available_solvers``.
        eps_abs: OSQP's ``eps_abs`` (with ``eps_rel = 0`` and OSQP's own polishing); unused by the exact solvers.
        max_iter: OSQP's iteration limit is 50·``max_iter`` (ADMM takes many cheap iterations).
    """

    def __init__(self, solver: str, eps_abs: float, max_iter: int) -> None:
        import qpsolvers

        super().__init__(eps_abs, max_iter)
        self._qpsolvers = qpsolvers
        self.name = solver
        self._options: dict[str, object] = {}
        if solver == "osqp":
            # verbose=False: OSQP otherwise prints "Polishing not needed ..." on stdout at every solve.
            self._options = {
                "eps_abs": eps_abs,
                "eps_rel": 0.0,
                "max_iter": 50 * max_iter,
                "polishing": True,
                "verbose": False,
            }
        elif solver == "daqp":
            # primal_tol 1e-6 by default; the proximal-point iterations (eps_prox) keep its dual factorisation sane on
            # the levels' Hessians, whose tie-break eigenvalues are 1e-8 (without them daqp calls feasible icub
            # levels infeasible)
            self._options = {"primal_tol": 1e-10, "eps_prox": 1e-4, "eta_prox": 1e-9, "iter_limit": 10 * max_iter}

    def _core(self, red: Reduced, guess: np.ndarray) -> tuple[np.ndarray, bool, str]:
        up, down = np.isfinite(red.hi), np.isfinite(red.lo)
        G = np.vstack([red.G[up], -red.G[down]])
        h = np.concatenate([red.hi[up], -red.lo[down]])
        P = red.P
        if self.name == "osqp":  # OSQP takes CSC matrices (qpsolvers warns on every solve when given dense ones)
            import scipy.sparse

            P, G = scipy.sparse.csc_matrix(P), scipy.sparse.csc_matrix(G)
        problem = self._qpsolvers.Problem(P, red.q, G, h)
        warm = {"initvals": guess} if self.name == "osqp" else {}  # the active-set wrappers warn that they ignore it
        try:
            solution = self._qpsolvers.solve_problem(problem, solver=self.name, **warm, **self._options)
        except Exception as err:  # a back-end's own failure (e.g. quadprog's "constraints are inconsistent")
            return guess, False, f"{self.name}: {type(err).__name__}: {err}"
        if solution.x is None or not solution.found:
            return guess, False, f"{self.name}: no solution found"
        return np.asarray(solution.x, dtype=float), True, f"{self.name}: solved"
