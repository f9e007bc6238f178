"""A persistent proxsuite dense QP: built once, then updated and warm-started each tick.

min ½·xᵀHx + gᵀx  s.t.  A·x = b,  l ≤ C·x ≤ u,  lb ≤ x ≤ ub.
"""

from __future__ import annotations

import numpy as np
import proxsuite

_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED


class WarmQP:
    """One proxsuite ``dense.QP`` of fixed dimensions kept alive between ticks.

    The warm start (previous solution) is requested before ``init()``: proxsuite 0.8.0 crashes when it is set
    between ``init()`` and the first ``solve()``.

    Args:
        n: number of variables.
        n_eq: number of equality rows.
        n_in: number of inequality rows.
        box: whether variable bounds lb ≤ x ≤ ub are present.
        eps_abs: absolute tolerance on the KKT residuals (proxsuite's default 1e-5 is too loose for control).
        max_iter: iteration limit per solve.
    """

    def __init__(self, n: int, n_eq: int, n_in: int, box: bool, eps_abs: float, max_iter: int) -> None:
        self.n_eq, self.n_in, self.box = n_eq, n_in, box
        self._qp = proxsuite.proxqp.dense.QP(n, n_eq, n_in, box)
        settings = self._qp.settings
        settings.eps_abs = eps_abs
        settings.eps_rel = 0.0
        settings.max_iter = max_iter
        settings.verbose = False
        # The infeasibility certificates use absolute thresholds (1e-4 by default) that misfire on the small,
        # well-posed problems of a task stack (a Hessian eigenvalue of 1e-5 is "dual infeasible" at 1e-4).
        settings.eps_primal_inf = 1e-9
        settings.eps_dual_inf = 1e-9
        settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._ready = False
        self.iterations = 0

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
        """Solve with new data; returns (x, solved, proxsuite status name)."""
        qp = self._qp
        if self._ready:
            qp.update(H, g, A, b, C, l, u, lb, ub, False)
        else:
            qp.init(H, g, A, b, C, l, u, lb, ub)
            self._ready = True
        qp.solve()
        info = qp.results.info
        self.iterations = info.iter
        status = info.status
        return qp.results.x.copy(), status == _SOLVED, status.name
