"""QP levels: one problem statement, one reduction and one polish shared by every back-end.

Every back-end solves

    min ½·xᵀHx + gᵀx   s.t.   A·x = b,   l ≤ C·x ≤ u,   lb ≤ x ≤ ub

through :meth:`Backend.solve` ``(H, g, A, b, C, l, u, lb, ub, x0=None) -> (x, solved, status name)``, in three
steps, only the second of which is the back-end's own:

1. **Reduction** (:func:`reduce_problem`). The equalities (A's rows, C's rows with l = u, the fixed variables
   lb = ub) are compressed by one SVD and eliminated: x = x₀ + Z·y, Z an orthonormal basis of their null space
   (row directions with σ ≤ 1e-13·σ_max count as dependent), x₀ the caller's point ``x0`` when it knows one that
   meets them (a hierarchy's previous level: the frozen rows then hold to rounding, whatever the back-end's
   tolerance, so strict priority holds by construction), else their least-norm solution (refused as inconsistent
   beyond 1e-9 relative). What is left, min ½·yᵀPy + qᵀy s.t. lo ≤ G·y ≤ hi (C's other rows and the finite
   variable bounds), has no equality: no back-end sees the near-dependent rows that the frozen levels of a
   hierarchy give (quadprog refuses them, daqp and OSQP stall on them).
2. **Core solve** of the reduced problem: :class:`WarmQP` (proxsuite, warm-started from the last solution) or
   :class:`~wbc_twmm.tasks.solvers.QpsolversQP` (any ``qpsolvers`` solver).
3. **Polish** (:func:`polish`, OSQP's solution polishing, Stellato et al., Math. Prog. Comp. 2020, §5.2). The rows at
   zero slack in the core's answer are taken as equalities and the QP on that face is solved exactly (the reduction
   again); rows it breaks are added, rows whose (unique) multiplier has the wrong sign dropped, a few times. The
   polished point replaces the core's when it meets every row to 1e-9 relative and its objective is not above the
   core's. An iterative solver's answer (proxqp, OSQP: accurate to their absolute tolerance) then becomes the exact
   optimum of the face it found, which is what an active-set solver (quadprog, daqp) returns, so the back-ends agree
   to rounding and a level's residual is not limited by a tolerance. The same polish is tried first from the last
   solution (the level's previous tick, or its previous proximal step): when its face, corrected, is certified
   optimal, the core is not called (an active-set warm start; the active set rarely changes between ticks).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, replace

import numpy as np
import proxsuite

_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED

DEPENDENT = 1e-13
"""σ/σ_max at or below which a direction of the equality rows counts as dependent (it is left free)."""

_CONSISTENT = 1e-9
"""Largest equality residual of the least-norm x₀, relative to 1 + max|b|, for the equalities to be consistent."""

_FEASIBLE = 1e-9
"""Largest violation of a row, relative to 1 + |bound|, that a returned point may have."""

_SLAB = 1e-10
"""Relative widening of the rows for a second core solve when the first fails (the polish then uses the exact rows)."""

_MAX_ITER_IN = 10
"""proxsuite's inner iterations per outer one (1500 by default: solo12's degenerate posture level ran 886 979 in all
for 73 s within ``max_iter`` = 1000 outer ones)."""

_SHORT_ITER = 30
"""proxsuite's first, short budget of outer iterations per form (see :meth:`WarmQP._attempts`)."""

_POLISH_STEPS = 8
"""At most this many active-set corrections per polish."""


def eliminate(A: np.ndarray, b: np.ndarray, n: int, point: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(x₀, Z): a solution of A·x = b and an orthonormal basis of A's null space (σ ≤ ``DEPENDENT``·σ_max free).

    x₀ is ``point`` when given (a point known to meet the rows), else the least-norm solution over the independent
    directions.
    """
    if len(A) == 0:
        return (np.zeros(n) if point is None else point), np.eye(n)
    U, s, Vt = _svd(A)
    rank = int(np.sum(s > DEPENDENT * float(s[0]))) if len(s) and s[0] > 0.0 else 0
    if point is None:
        point = Vt[:rank].T @ ((U[:, :rank].T @ b) / s[:rank])
    return point, Vt[rank:].T


def _svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full SVD by LAPACK's gesvd (scipy, imported on first use).

    numpy's gesdd (divide and conquer) took 140 ms on a 42x85 equality block of romeo with OpenBLAS's default
    threads on this 2-core machine (0.3 ms on one thread); gesvd takes 0.5 ms either way.
    """
    from scipy.linalg import svd

    return svd(A, full_matrices=True, lapack_driver="gesvd", check_finite=False)


def _lstsq(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least-norm least squares by a pivoted QR (LAPACK's gelsy, scipy; gelsd has gesdd's threading cost)."""
    from scipy.linalg import lstsq

    return lstsq(A, b, lapack_driver="gelsy", check_finite=False)[0]


@dataclass
class Reduced:
    """min ½·yᵀPy + qᵀy s.t. lo ≤ G·y ≤ hi (unit rows), x = x0 + Z·y; ``inconsistent``: the equalities have none."""

    x0: np.ndarray
    Z: np.ndarray
    P: np.ndarray
    q: np.ndarray
    G: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    inconsistent: bool = False

    def objective(self, y: np.ndarray) -> float:
        """½·yᵀPy + qᵀy."""
        return float(0.5 * y @ (self.P @ y) + self.q @ y)

    def violation(self, y: np.ndarray) -> float:
        """Largest row violation at y, relative to 1 + |bound| (0 when every row holds)."""
        return float(np.max(_excess(self, self.G @ y), initial=0.0))


def _excess(red: Reduced, row: np.ndarray) -> np.ndarray:
    """Per row, how far it is beyond its bounds, relative to 1 + |bound| (−inf for an infinite bound)."""
    with np.errstate(invalid="ignore"):
        low = np.where(np.isfinite(red.lo), (red.lo - row) / (1.0 + np.abs(red.lo)), -np.inf)
        high = np.where(np.isfinite(red.hi), (row - red.hi) / (1.0 + np.abs(red.hi)), -np.inf)
    return np.maximum(low, high)


def reduce_problem(H, g, A, b, C, l, u, lb, ub, x0: np.ndarray | None = None) -> Reduced:  # noqa: E741
    """The problem without equalities (step 1 of the module docstring); ``x0``: a point meeting the equalities.

    With ``x0`` the rows' bounds are widened to contain y = 0 (x₀ itself): a level keeps the point the level above
    returned, whose own residue (≤ 1e-9 relative) is no reason to fail.
    """
    n = len(g)
    eq_rows: list[np.ndarray] = [] if A is None or not len(A) else [np.atleast_2d(A)]
    eq_vals: list[np.ndarray] = [] if A is None or not len(A) else [np.atleast_1d(b)]
    C_keep = l_keep = u_keep = None
    if C is not None and len(C):
        fixed = l == u
        if fixed.any():
            eq_rows.append(C[fixed])
            eq_vals.append(u[fixed])
        keep = ~fixed & (np.isfinite(l) | np.isfinite(u))
        C_keep, l_keep, u_keep = C[keep], l[keep], u[keep]
    box = np.zeros(0, dtype=np.intp)
    if lb is not None:
        fixed = lb == ub
        if fixed.any():
            eq_rows.append(np.eye(n)[fixed])
            eq_vals.append(ub[fixed])
        box = np.flatnonzero(~fixed & (np.isfinite(lb) | np.isfinite(ub)))
    inconsistent = False
    if eq_rows:
        E, e = np.vstack(eq_rows), np.concatenate(eq_vals)
        start, Z = eliminate(E, e, n, x0)
        if x0 is None:
            inconsistent = bool(np.abs(E @ start - e).max() > _CONSISTENT * (1.0 + np.abs(e).max()))
    else:
        start, Z = (np.zeros(n) if x0 is None else x0), np.eye(n)
    if eq_rows:
        P = Z.T @ (H @ Z)
        P, q = 0.5 * (P + P.T), Z.T @ (H @ start + g)
    else:
        P, q = 0.5 * (H + H.T), H @ start + g
    if (C_keep is None or not len(C_keep)) and not len(box):
        empty = np.zeros(0)
        return Reduced(start, Z, P, q, np.zeros((0, Z.shape[1])), empty, empty, inconsistent)
    G_rows, lo, hi = [], [], []
    if C_keep is not None and len(C_keep):
        G_rows.append(C_keep @ Z)
        row = C_keep @ start
        lo.append(l_keep - row)
        hi.append(u_keep - row)
    if len(box):
        G_rows.append(Z[box])
        lo.append(lb[box] - start[box])
        hi.append(ub[box] - start[box])
    m = Z.shape[1]
    G = np.vstack(G_rows) if G_rows else np.zeros((0, m))
    lo_all = np.concatenate(lo) if lo else np.zeros(0)
    hi_all = np.concatenate(hi) if hi else np.zeros(0)
    # Unit rows: a row the equalities nearly fix (norm 1e-6 in y) would otherwise hide a large move of y behind a
    # tiny residual, and the slacks and tolerances below are then distances in y. Rows they fix entirely (norm
    # ≤ 1e-12 of the largest) are constants: dropped, or the equalities are inconsistent with them.
    norms = np.sqrt(np.einsum("ij,ij->i", G, G))
    fixed = norms <= 1e-12 * max(float(norms.max(initial=0.0)), 1e-300)
    if fixed.any():
        inconsistent |= x0 is None and bool(np.any((lo_all[fixed] > _FEASIBLE) | (hi_all[fixed] < -_FEASIBLE)))
        G, lo_all, hi_all, norms = G[~fixed], lo_all[~fixed], hi_all[~fixed], norms[~fixed]
    G, lo_all, hi_all = G / norms[:, None], lo_all / norms, hi_all / norms
    if x0 is not None:
        lo_all, hi_all = np.minimum(lo_all, 0.0), np.maximum(hi_all, 0.0)
    return Reduced(start, Z, P, q, G, lo_all, hi_all, inconsistent)


def _face_solve(red: Reduced, rows: np.ndarray, values: np.ndarray) -> np.ndarray | None:
    """The minimiser of ½yᵀPy + qᵀy on G[rows]·y = values (``None``: inconsistent rows or a singular face)."""
    m = len(red.q)
    F = red.G[rows]
    y1, N = eliminate(F, values, m)
    if len(rows) and np.abs(F @ y1 - values).max() > _CONSISTENT * (1.0 + np.abs(values).max()):
        return None
    if not N.shape[1]:
        return y1
    try:
        step = np.linalg.solve(N.T @ (red.P @ N), -(N.T @ (red.P @ y1 + red.q)))
    except np.linalg.LinAlgError:
        return None
    return y1 + N @ step


def _dual_check(red: Reduced, rows: np.ndarray, sign: np.ndarray, y: np.ndarray) -> tuple[bool, int | None]:
    """(KKT holds, the row to release otherwise) at the face minimiser y: ∇f = −Σ sign_i·μ_i·G_i with μ ≥ 0.

    ``sign`` is +1 for a row at its upper bound, −1 at its lower one. With independent rows the multipliers are
    unique (least squares); with dependent ones (a degenerate vertex, e.g. an unloaded sole corner, where all its
    pyramid faces and its normal bound meet) some non-negative set must exist, which non-negative least squares
    decides.
    """
    if not len(rows):
        return True, None
    grad = red.P @ y + red.q
    B = (red.G[rows] * sign[:, None]).T
    mu = _lstsq(B, -grad)
    if np.all(mu >= -1e-9 * max(1.0, float(np.abs(mu).max()))):
        return True, None
    s = _svd(B)[1]
    dependent = len(s) < len(rows) or s[-1] <= DEPENDENT * s[0]
    if dependent and _nonnegative_fit(B, -grad) <= 1e-8 * (1.0 + np.linalg.norm(grad)):
        return True, None
    return False, int(rows[np.argmin(mu)])


def _nonnegative_fit(B: np.ndarray, r: np.ndarray) -> float:
    """The least ‖B·μ − r‖ over μ ≥ 0 (Lawson-Hanson non-negative least squares: scipy's ``nnls``, imported then)."""
    from scipy.optimize import nnls

    return float(nnls(B, r, maxiter=50 * B.shape[1])[1])


def polish(red: Reduced, y: np.ndarray, active_tol: float) -> tuple[np.ndarray, bool]:
    """(the exact optimum of the face ``y`` sits on, True) when the KKT conditions certify it, else (``y``, False).

    Args:
        red: the reduced problem.
        y: an approximate solution (the core solver's answer, or the last solution as a warm start).
        active_tol: slack, relative to 1 + |bound|, below which a row is taken as active.
    """
    if not len(red.lo):
        return y, False
    row = red.G @ y
    with np.errstate(invalid="ignore"):  # an infinite bound is never active
        at_lo = np.isfinite(red.lo) & (row - red.lo <= active_tol * (1.0 + np.abs(red.lo)))
        at_hi = np.isfinite(red.hi) & (red.hi - row <= active_tol * (1.0 + np.abs(red.hi))) & ~at_lo
    for _ in range(_POLISH_STEPS):
        rows = np.flatnonzero(at_lo | at_hi)
        y_face = _face_solve(red, rows, np.where(at_lo[rows], red.lo[rows], red.hi[rows]))
        if y_face is None:
            return y, False
        g_row = red.G @ y_face
        excess = _excess(red, g_row)
        if excess.max(initial=-np.inf) > _FEASIBLE:  # the face leaves a row: take it in
            i = int(np.argmax(excess))
            at_lo[i], at_hi[i] = (True, False) if red.lo[i] > g_row[i] else (False, True)
            continue
        certified, release = _dual_check(red, rows, np.where(at_lo[rows], -1.0, 1.0), y_face)
        if certified:
            return y_face, True
        if release is None:
            return y, False
        at_lo[release] = at_hi[release] = False
    return y, False


class Backend(abc.ABC):
    """A QP back-end: the reduction, the back-end's core solve of the reduced problem, the polish.

    Args:
        eps_abs: the core's absolute tolerance; rows within ``max(1e-9, 100·eps_abs)`` relative slack of a bound
            count as active for the polish.
        max_iter: the core's iteration limit.
    """

    name: str

    def __init__(self, eps_abs: float, max_iter: int) -> None:
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self.iterations = 0
        self._last: np.ndarray | None = None  # the last solution (full space), the warm start's source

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
        x0: np.ndarray | None = None,
    ) -> tuple[np.ndarray, bool, str]:
        """Solve; returns (x, solved, status name). ``x0``: a point known to meet the equalities (optional)."""
        red = reduce_problem(H, g, A, b, C, l, u, lb, ub, x0)
        if red.inconsistent:
            return red.x0, False, f"{self.name}: inconsistent equalities"
        m = red.Z.shape[1]
        if m == 0:
            ok = red.violation(np.zeros(0)) <= _FEASIBLE
            return red.x0, ok, f"{self.name}: fixed by the equalities" + ("" if ok else ", outside the bounds")
        if not len(red.lo):  # no inequality left: the minimiser in closed form (P is positive definite)
            try:
                y = np.linalg.solve(red.P, -red.q)
            except np.linalg.LinAlgError:
                return red.x0, False, f"{self.name}: singular Hessian"
            ok, name = True, f"{self.name}: solved (no inequality)"
        else:
            active_tol = max(1e-9, 100.0 * self.eps_abs)
            warm = self._last is not None and len(self._last) == len(g)
            guess = red.Z.T @ (self._last - red.x0) if warm else np.zeros(m)
            y, certified = polish(red, guess, active_tol) if warm else (guess, False)
            if certified:  # the last solution's face, corrected, is this problem's optimum: no solver needed
                self.iterations = 0
                x = red.x0 + red.Z @ y
                self._last = x
                return x, True, f"{self.name}: the warm start's face, certified by its KKT conditions"
            # The core sees the objective scaled to a unit largest curvature, so that its absolute tolerance is
            # relative (solo12's COM level has curvatures ≤ 3e-3: proxqp ran 92 000 iterations at 1e-10 unscaled).
            factor = 1.0 / max(float(np.abs(np.diag(red.P)).max()), 1e-300)
            scaled = replace(red, P=red.P * factor, q=red.q * factor)
            first = None
            for attempt in self._attempts(scaled, guess):
                y, ok, name = attempt
                first = first or name
                if not np.all(np.isfinite(y)):
                    continue
                # a KKT certificate holds whoever found the point: a failed core's iterate is polished too
                y_polished, certified = polish(red, y, active_tol)
                if certified:
                    y, ok = y_polished, True
                    break
                if ok and red.violation(y) <= max(_FEASIBLE, 10.0 * self.eps_abs):
                    break
            else:
                return red.x0, False, first
        x = red.x0 + red.Z @ y
        self._last = x
        return x, ok, name

    @abc.abstractmethod
    def _core(self, red: Reduced, guess: np.ndarray) -> tuple[np.ndarray, bool, str]:
        """(y, solved, status name) of the reduced problem, started from ``guess`` where the solver can."""

    def _attempts(self, red: Reduced, guess: np.ndarray):
        """The core's tries, in order, until one is certified.

        As given, then with the rows widened by 1e-10 (an active-set solver at a degenerate vertex, where the level
        above pins y onto many faces).
        """
        yield self._core(red, guess)
        slab = _SLAB * (1.0 + np.abs(red.lo)), _SLAB * (1.0 + np.abs(red.hi))
        y, ok, name = self._core(replace(red, lo=red.lo - slab[0], hi=red.hi + slab[1]), guess)
        yield y, ok, name + " (bounds widened by 1e-10)"


class WarmQP(Backend):
    """proxsuite dense QPs of the reduced problem, one per (variables, rows) size, kept alive and warm-started.

    Each tick starts from the last solution mapped into the new reduced coordinates (y = Zᵀ·(x_last − x₀)). The
    warm start is requested before ``init()``: proxsuite 0.8.0 crashes when it is set between ``init()`` and the
    first ``solve()``. A level is tried with proxsuite's Ruiz equilibration, then without it (with the scaled
    objective: solo12's COM level took 1 035 iterations with it and reached the iteration limit without; solo12's
    degenerate posture level 849 with it, 26 without; icub's posture level, which the level above pins onto many
    faces, is "primal infeasible" both ways, and the iterate without it polishes to the certified optimum).
    The infeasibility certificates' thresholds are 1e-9 instead of 1e-4: at 1e-4 they misfire on the
    small, well-posed problems of a task stack (a Hessian eigenvalue of 1e-5 is "dual infeasible").

    Args:
        eps_abs: absolute tolerance on the KKT residuals (proxsuite's default 1e-5 is too loose for control).
        max_iter: iteration limit per solve.
    """

    name = "proxqp"

    def __init__(self, eps_abs: float, max_iter: int) -> None:
        super().__init__(eps_abs, max_iter)
        self._qps: dict[tuple[int, int, bool], proxsuite.proxqp.dense.QP] = {}

    def _core(self, red: Reduced, guess: np.ndarray) -> tuple[np.ndarray, bool, str]:
        return self._proxqp(red, guess, equilibrate=True)

    def _attempts(self, red: Reduced, guess: np.ndarray):
        """With proxsuite's Ruiz equilibration, then without it (see the class docstring); a short budget first.

        The polish certifies an iterate proxqp has not finished with (solo12's posture level: certified after its
        iteration limit, 77 860 iterations and 3.5 s in), so each form is first given ``_SHORT_ITER`` outer
        iterations, and the full ``max_iter`` only when that iterate is not certified.
        """
        for budget in (min(_SHORT_ITER, self.max_iter), self.max_iter):
            yield self._proxqp(red, guess, True, budget)
            y, ok, name = self._proxqp(red, guess, False, budget)
            yield y, ok, name + " (without equilibration)"
            if budget == self.max_iter:
                break

    def _proxqp(
        self, red: Reduced, guess: np.ndarray, equilibrate: bool, max_iter: int | None = None
    ) -> tuple[np.ndarray, bool, str]:
        key = (len(red.q), len(red.lo), equilibrate)
        qp = self._qps.get(key)
        if qp is None:
            qp = proxsuite.proxqp.dense.QP(key[0], 0, key[1], False)
            settings = qp.settings
            settings.eps_abs = self.eps_abs
            settings.eps_rel = 0.0
            settings.max_iter_in = _MAX_ITER_IN
            settings.verbose = False
            settings.eps_primal_inf = 1e-9
            settings.eps_dual_inf = 1e-9
            settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START
            qp.init(red.P, red.q, None, None, red.G, red.lo, red.hi, compute_preconditioner=equilibrate)
            self._qps[key] = qp
        else:
            qp.update(red.P, red.q, None, None, red.G, red.lo, red.hi, None, None, equilibrate)
        qp.settings.max_iter = self.max_iter if max_iter is None else max_iter
        qp.solve(guess, None, qp.results.z)
        info = qp.results.info
        self.iterations = info.iter
        return qp.results.x.copy(), info.status == _SOLVED, f"proxqp: {info.status.name}"
