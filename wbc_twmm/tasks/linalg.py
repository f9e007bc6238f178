"""Weighted, damped pseudo-inverse J⁺ = W⁻¹Jᵀ(JW⁻¹Jᵀ)⁻¹ (eq 30, with the paper's typo corrected).

The paper prints J⁺ = W⁻¹(JᵀJW⁻¹Jᵀ)⁻¹, which is not even dimensionally consistent; the weighted minimum-norm
inverse is W⁻¹Jᵀ(JW⁻¹Jᵀ)⁻¹: among the solutions of J·q̈ = b it gives the one of least q̈ᵀWq̈.

Near a singularity the inverse is damped, per singular value σ of J·W^(-1/2): directions with σ ≥ ε are inverted
exactly, directions with σ < ε get σ/(σ² + λ²) with λ² = λ_max²·(1 − σ²/ε²) (variable damping, Nakamura), and
directions with σ² below a rank tolerance (structural zeros, e.g. after a null-space projection) are dropped. The
result is bounded by about 1/λ_max whatever J.
"""

from __future__ import annotations

import math

import numpy as np

RANK_TOLERANCE = 1e-11
"""Eigenvalues of J·W⁻¹·Jᵀ below this fraction of the largest (or of 1) are structural zeros."""


def weighted_pinv(
    jac: np.ndarray, w_inv: np.ndarray | None, damping: float, threshold: float, exact: bool = False
) -> tuple[np.ndarray, bool]:
    """Weighted pseudo-inverse of ``jac`` with variable damping.

    Args:
        jac: J, shape (m, n).
        w_inv: diagonal of W⁻¹, shape (n,) (zero entries forbid those columns); ``None`` for W = I.
        damping: λ_max, the damping at σ = 0 [units of σ].
        threshold: ε, the singular value below which damping starts [units of σ]; ``damping <= threshold``.
        exact: no damping (rank-truncated inverse only), e.g. to build a null-space projector.

    Returns:
        (J⁺ of shape (n, m), whether any direction was damped).
    """
    jw = jac if w_inv is None else jac * w_inv
    gram = jw @ jac.T
    m = gram.shape[0]
    eps2 = threshold * threshold
    if m == 1:
        g = float(gram[0, 0])
        if g >= eps2:
            return jw.T / g, False
        return _scaled(jw.T, g, damping, eps2, exact)
    if m == 2:
        (a, b), (_, c) = gram.tolist()
        half_gap = math.hypot(0.5 * (a - c), b)
        if 0.5 * (a + c) - half_gap >= eps2:
            det = a * c - b * b
            return jw.T @ np.array([[c / det, -b / det], [-b / det, a / det]]), False
    elif m == 3:
        inverse = _inverse_3x3_if_above(gram, eps2)
        if inverse is not None:
            return jw.T @ inverse, False
    elif _above(gram, eps2):
        return np.linalg.solve(gram, jw).T, False  # G symmetric: (G⁻¹·J W⁻¹)ᵀ = W⁻¹Jᵀ·G⁻¹
    if m >= 3 and not exact:
        inverse = _low_rank_inverse_if_above(gram, eps2)
        if inverse is not None:
            return jw.T @ inverse, False
    lam, vec = np.linalg.eigh(gram)
    top = max(float(lam[-1]), 1.0)
    keep = lam > RANK_TOLERANCE * top
    small = keep & (lam < eps2) & (not exact)
    lam_safe = np.where(keep, lam, 1.0)
    denom = lam_safe + np.where(small, damping * damping * (1.0 - lam_safe / eps2), 0.0)
    factor = np.where(keep, 1.0 / denom, 0.0)
    return jw.T @ ((vec * factor) @ vec.T), bool(small.any())


def _above(gram: np.ndarray, eps2: float) -> bool:
    """Whether every eigenvalue of the symmetric G exceeds ε² (and the rank tolerance): G − ε²·I is Cholesky-able.

    The same test as the eigenvalue path's (no direction damped, none dropped) at a fraction of the cost of
    ``eigh``, which on a 29x29 gram took 4.5 ms with OpenBLAS's default threads on a loaded 2-core machine
    (0.2 ms for this Cholesky). λ_max ≤ trace(G), so ε² ≥ RANK_TOLERANCE·max(trace, 1) keeps every direction.
    """
    if eps2 < RANK_TOLERANCE * max(float(np.trace(gram)), 1.0):
        return False
    try:
        np.linalg.cholesky(gram - eps2 * np.eye(gram.shape[0]))
    except np.linalg.LinAlgError:
        return False
    return True


def _low_rank_inverse_if_above(gram: np.ndarray, eps2: float) -> np.ndarray | None:
    """G⁺ of a positive semi-definite G with structural zeros if its other eigenvalues exceed ε², else ``None``.

    A projected level (rows A·P, P the null-space projector of the levels above) has more rows than P has rank,
    so its gram has exact zeros that :func:`_above` refuses. A pivoted Cholesky factorisation G = L·Lᵀ + S stops
    when the largest remaining diagonal is below the rank tolerance over m, so that ‖S‖ ≤ trace S is below
    ``RANK_TOLERANCE``·max(max diag G, 1) ≤ ``RANK_TOLERANCE``·max(λ_max, 1): by Weyl's inequality the m − r
    dropped eigenvalues are the eigenvalue path's structural zeros. The r others are at least those of L·Lᵀ (S is
    positive semi-definite), i.e. of the r×r matrix M = Lᵀ·L, which a Cholesky factorisation of M − ε²·I tests:
    the eigenvalue path's undamped case (same classification, no direction damped), without ``eigh`` (4.5 ms for a
    29x29 gram with OpenBLAS's threads on a loaded 2-core machine). Then G⁺ = L·M⁻²·Lᵀ, to rounding of order
    ‖S‖/λ_min, like the eigenvalue path's own.
    """
    m = gram.shape[0]
    diag = gram.diagonal().copy()
    top = max(float(diag.max()), 1.0)
    trace = float(np.trace(gram))
    if not math.isfinite(trace) or eps2 < RANK_TOLERANCE * max(trace, 1.0):
        return None  # (a non-finite gram goes to the eigenvalue path as before)
    low = np.zeros((m, m))
    free = np.ones(m, dtype=bool)
    tol = RANK_TOLERANCE * top / m
    rank = 0
    for k in range(m):
        p = int(np.argmax(np.where(free, diag, -np.inf)))
        d = float(diag[p])
        if d <= tol:
            break
        col = (gram[:, p] - low[:, :k] @ low[p, :k]) / math.sqrt(d)
        col[~free] = 0.0  # the pivots already taken (rounding-level values)
        low[:, k] = col
        diag -= col * col
        free[p] = False
        rank = k + 1
    else:
        return None  # full rank: not a structural-zero case (_above has refused it)
    if rank == 0 or float(diag[free].sum()) >= RANK_TOLERANCE * top:
        return None
    low = low[:, :rank]
    small = low.T @ low
    try:
        np.linalg.cholesky(small - eps2 * np.eye(rank))
    except np.linalg.LinAlgError:
        return None
    return low @ np.linalg.solve(small, np.linalg.solve(small, low.T))


def _inverse_3x3_if_above(gram: np.ndarray, eps2: float) -> np.ndarray | None:
    """G⁻¹ of a symmetric 3x3 G in closed form (cofactors) when its smallest eigenvalue exceeds ε², else ``None``.

    λ_min(G) > ε² exactly when G − ε²·I is positive definite, which Sylvester's criterion tests on its leading
    principal minors: the same test as the eigenvalue path, without an eigendecomposition (a 3-row COM or
    position task takes this path).
    """
    (a, b, c), (_, d, e), (_, _, f) = gram.tolist()
    a2, d2, f2 = a - eps2, d - eps2, f - eps2
    if not (
        a2 > 0.0
        and a2 * d2 - b * b > 0.0
        and a2 * (d2 * f2 - e * e) - b * (b * f2 - c * e) + c * (b * e - c * d2) > 0.0
    ):
        return None
    A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
    det = a * A + b * B + c * C
    E, F, K = b * c - a * e, a * f - c * c, a * d - b * b
    return np.array([[A, B, C], [B, F, E], [C, E, K]]) / det


def _scaled(jw_t: np.ndarray, g: float, damping: float, eps2: float, exact: bool) -> tuple[np.ndarray, bool]:
    if g <= RANK_TOLERANCE * max(g, 1.0):
        return np.zeros_like(jw_t), False
    if exact:
        return jw_t / g, False
    return jw_t / (g + damping * damping * (1.0 - g / eps2)), True
