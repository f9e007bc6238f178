"""QP back-ends behind one interface: the warm-started proxsuite QP (default) or any solver of ``qpsolvers``.

Every back-end solves min ½·xᵀHx + gᵀx  s.t.  A·x = b,  l ≤ C·x ≤ u,  lb ≤ x ≤ ub  through
``solve(H, g, A, b, C, l, u, lb, ub) -> (x, solved, status name)``, so a :class:`~wbc_twmm.stack.TaskStack` hands
the same problem to whichever one ``solver=`` names:

- ``"proxqp"``: :class:`~wbc_twmm.tasks.qp.WarmQP`, one proxsuite dense QP per level kept alive and warm-started
  (the fast path; proxsuite is a dependency).
- any other name of ``qpsolvers.available_solvers`` (``"osqp"``, ``"quadprog"``, ``"daqp"``, …): a fresh
  ``qpsolvers.solve_problem`` call per solve, imported only when asked for (``qpsolvers`` is an optional
  dependency). The two-sided rows are rewritten as G·x ≤ h, rows with l = u and fixed variables (lb = ub) as
  equalities, and the equalities reduced to independent rows (quadprog refuses dependent ones, which the frozen
  levels of a hierarchy produce).
"""

from __future__ import annotations

import numpy as np

from .qp import WarmQP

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


def make_qp(solver: str, n: int, n_eq: int, n_in: int, box: bool, eps_abs: float, max_iter: int):
    """A back-end for problems of these dimensions (``solver`` already checked by :func:`check_solver`)."""
    if solver == DEFAULT_SOLVER:
        return WarmQP(n, n_eq, n_in, box, eps_abs, max_iter)
    return QpsolversQP(solver, eps_abs, max_iter)


class QpsolversQP:
    """One ``qpsolvers`` solver called afresh at each solve (no warm start).

    Args:
        solver: a name of ``qpsolvers.available_solvers``.
        eps_abs: tolerance passed to the iterative solvers (OSQP: also ``eps_rel = 0`` and solution polishing).
        max_iter: iteration limit of the iterative solvers.
    """

    def __init__(self, solver: str, eps_abs: float, max_iter: int) -> None:
        import qpsolvers

        self._qpsolvers = qpsolvers
        self.solver = solver
        self.iterations = 0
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
        elif solver == "proxqp":
            self._options = {"eps_abs": eps_abs, "eps_rel": 0.0, "max_iter": max_iter}

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        A: np.ndarray | None,
        b: np.ndarray | None,
        C: np.ndarray | None,
        l: np.ndarray | None,  # noqa: E741 (proxsuite's name)
        u: np.ndarray | None,
        lb: np.ndarray | None,
        ub: np.ndarray | None,
    ) -> tuple[np.ndarray, bool, str]:
        """Solve with new data; returns (x, solved, status name)."""
        n = len(g)
        eq_rows: list[np.ndarray] = [] if A is None else [np.atleast_2d(A)]
        eq_vals: list[np.ndarray] = [] if b is None else [np.atleast_1d(b)]
        g_rows: list[np.ndarray] = []
        g_vals: list[np.ndarray] = []
        if C is not None:
            fixed = l == u
            if fixed.any():
                eq_rows.append(C[fixed])
                eq_vals.append(u[fixed])
            up, down = np.isfinite(u) & ~fixed, np.isfinite(l) & ~fixed
            g_rows += [C[up], -C[down]]
            g_vals += [u[up], -l[down]]
        if lb is not None:
            eye = np.eye(n)
            fixed = lb == ub
            if fixed.any():
                eq_rows.append(eye[fixed])
                eq_vals.append(ub[fixed])
            up, down = np.isfinite(ub) & ~fixed, np.isfinite(lb) & ~fixed
            g_rows += [eye[up], -eye[down]]
            g_vals += [ub[up], -lb[down]]
        G = h = None
        if g_rows and sum(len(r) for r in g_rows):
            G, h = np.vstack(g_rows), np.concatenate(g_vals)
        # The equalities are eliminated (x = x₀ + Z·u, Z a basis of their null space): the frozen levels of a
        # hierarchy give dependent rows. When they also pin the solution onto bounds it already touches (a
        # degenerate vertex, which quadprog's and daqp's active sets report as infeasible), the solve is retried
        # with each equality as a slab |A·x − b| ≤ 1e-11·(1 + |b|).
        x, ok, name = self._solve_eliminated(H, g, eq_rows, eq_vals, G, h, n)
        if ok or not eq_rows:
            return x, ok, name
        A_eq, b_eq = np.vstack(eq_rows), np.concatenate(eq_vals)
        width = 1e-11 * (1.0 + np.abs(b_eq))
        G_slab = np.vstack([A_eq, -A_eq] + ([] if G is None else [G]))
        h_slab = np.concatenate([b_eq + width, -b_eq + width] + ([] if G is None else [h]))
        return self._solve_eliminated(H, g, [], [], G_slab, h_slab, n)

    def _solve_eliminated(self, H, g, eq_rows, eq_vals, G, h, n: int) -> tuple[np.ndarray, bool, str]:
        x0, Z = np.zeros(n), None
        if eq_rows:
            x0, Z = eliminate(np.vstack(eq_rows), np.concatenate(eq_vals), n)
            if Z.shape[1] == 0:
                ok = G is None or bool(np.all(G @ x0 <= h + 1e-9 * (1.0 + np.abs(h))))
                return x0, ok, f"{self.solver}: fixed by the equalities" + ("" if ok else ", outside the bounds")
        P, q = H, g
        if Z is not None:
            P, q = Z.T @ H @ Z, Z.T @ (H @ x0 + g)
            if G is not None:
                G, h = G @ Z, h - G @ x0
        P = 0.5 * (P + P.T)
        if self.solver == "osqp":  # OSQP takes CSC matrices (qpsolvers warns on every solve when given dense ones)
            import scipy.sparse

            P = scipy.sparse.csc_matrix(P)
            G = None if G is None else scipy.sparse.csc_matrix(G)
        problem = self._qpsolvers.Problem(P, q, G, h)
        try:
            solution = self._qpsolvers.solve_problem(problem, solver=self.solver, **self._options)
        except Exception as err:  # a back-end's own failure (e.g. quadprog's "constraints are inconsistent")
            return np.zeros(n), False, f"{self.solver}: {type(err).__name__}: {err}"
        if solution.x is None or not solution.found or not np.all(np.isfinite(solution.x)):
            return np.zeros(n), False, f"{self.solver}: no solution found"
        u = np.asarray(solution.x, dtype=float)
        return (u if Z is None else x0 + Z @ u), True, f"{self.solver}: solved"


def eliminate(A: np.ndarray, b: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(x₀, Z): the least-norm solution of A·x = b and an orthonormal basis of A's null space.

    Rows whose singular value is below 1e-10·σ_max count as dependent.
    """
    U, s, Vt = np.linalg.svd(A, full_matrices=True)
    rank = int(np.sum(s > 1e-10 * max(float(s[0]) if len(s) else 0.0, 1.0)))
    x0 = Vt[:rank].T @ ((U[:, :rank].T @ b) / s[:rank])
    return x0, Vt[rank:].T
