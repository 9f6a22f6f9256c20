"""The stacked weighted least-squares solve of eq. (9), with damping.

Minimise over q̇

    Σ_i ρ_i (a_iᵀ q̇ − r_i)²  +  Σ_j (w_j s)² (c_jᵀ q̇ − e_j)²  +  μ |q̇|²

where a_i are the pixel rows (eq. 4) with right-hand side r_i = −E_t (robust weights ρ_i),
c_j the constraint rows (eq. 8) with e_j = d_j − n_jᵀ p_j, and w_j the user's constraint
weights.

Weight normalisation: ``s = ‖diag(√ρ) A‖_F``, the Frobenius norm of the weighted pixel
block (= RMS pixel-row norm × √n_pixels). ``AᵀA`` grows like the number of model pixels and
``s²`` with it, so a weight means the same at any resolution, pyramid level or point count.
``w = 1`` makes one metre of constraint violation cost as much as the whole pixel block's
scale; in the prototype of docs/facts.md (3,500 pixels, s ≈ 140) that is an absolute weight ≈ 140
there, where w_abs ≈ 100 held the palm < 1 mm — so w ≈ 0.5–1 is the useful range.

Damping (Tikhonov / Levenberg): ``μ = damping · tr(AᵀρA + s² CᵀC) / n``, the trace of the
normal matrix at unit constraint weights, so unobservable directions (a hidden limb without
constraints) get a zero update instead of a singular solve. The weights are left out of μ
on purpose: with ``tr(M)`` of the weighted matrix μ grew like w², and at w ≥ 30 it froze
every joint — the skier stayed at its first pose (weights ablation, 2026-12-12: MPJPE
2.37 m at w = 1e4). The constraint rows do stay in μ: with the pixel block alone (μ about
30× smaller on the ski) the 40-frame ski clip at 320×240 lost the skier (MPJPE 89.6 vs
22.5 mm), so at w = 1 this is exactly the damping the tracker was measured with.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.optimize

__all__ = [
    "pixel_block_scale",
    "normal_equations",
    "stack_constraints",
    "solve_stacked",
    "bounded_solve",
]


def pixel_block_scale(A, rho=None) -> float:
    """``‖diag(√ρ) A‖_F`` of the pixel block (N, n) (1.0 when it is empty or zero)."""
    if len(A) == 0:
        return 1.0
    sq = np.einsum("ij,ij->i", A, A)
    s = float(np.sqrt(sq @ rho if rho is not None else sq.sum()))
    return s if s > 0 else 1.0


_CHUNK = 256


def _gram(Aw, A) -> np.ndarray:
    """``Awᵀ A`` summed over row blocks of 256: OpenBLAS multi-threads one tall product, and
    on a busy 2-core machine the thread hand-off made it ~10x slower (8.8 vs 0.8 ms at
    2,300 x 29); blocks this small stay single-threaded."""
    M = np.zeros((A.shape[1], A.shape[1]))
    for i in range(0, len(A), _CHUNK):
        M += Aw[i : i + _CHUNK].T @ A[i : i + _CHUNK]
    return M


def normal_equations(A, r, rho=None) -> tuple[np.ndarray, np.ndarray, float]:
    """The pixel block's normal equations ``(AᵀρA, Aᵀρr)`` and its scale ``s``."""
    Aw = A * rho[:, None] if rho is not None else A
    return _gram(Aw, A), Aw.T @ r, pixel_block_scale(A, rho)


def stack_constraints(M, g, s, C, c, w, *, damping: float):
    """Add the weighted constraint rows and the damping to the pixel normal equations.

    Returns ``(M + s² Cᵀ W² C + μ I, g + s² Cᵀ W² c, μ)`` with μ as in the module docstring.
    """
    n = M.shape[0]
    tr = np.trace(M)
    if len(C):
        Cw = C * ((w * s) ** 2)[:, None]
        M = M + Cw.T @ C
        g = g + Cw.T @ c
        tr += s**2 * np.einsum("ij,ij->", C, C)
    mu = damping * tr / n if tr > 0 else 1.0
    return M + mu * np.eye(n), g, mu


def solve_stacked(
    A, r, rho, C, c, w, *, damping: float, lower=None, upper=None
) -> tuple[np.ndarray, float]:
    """Solve eq. (9) for q̇ in the weighted least-squares sense.

    Parameters
    ----------
    A : ndarray of shape (N, n), pixel rows ``Gᵀ R J`` (eq. 4)
    r : ndarray of shape (N,), right-hand sides ``−E_t``
    rho : ndarray of shape (N,) or None, robust weights of the pixel rows
    C : ndarray of shape (m, n), constraint rows ``nᵀ J`` (eq. 8), metres per unit q̇
    c : ndarray of shape (m,), metres, ``d − nᵀ p``
    w : ndarray of shape (m,), constraint weights relative to the pixel block
    damping : float, relative Tikhonov damping (see module docstring)
    lower, upper : ndarray of shape (n,), optional
        Bounds on q̇ (−inf / inf where a coordinate is free), e.g. the distance of each
        joint from its limits. The bounded problem is solved exactly (see
        :func:`bounded_solve`), so constraint rows and limits hold together.

    Returns
    -------
    dq : ndarray of shape (n,)
    scale : float, the pixel-block scale ``s`` used for the constraint rows
    """
    if len(A) == 0:
        A, r = np.zeros((0, C.shape[1])), np.zeros(0)
        rho = None
    M, g, s = normal_equations(A, r, rho)
    M, g, _ = stack_constraints(M, g, s, C, c, w, damping=damping)
    return bounded_solve(M, g, lower, upper), s


def bounded_solve(M, g, lower=None, upper=None) -> np.ndarray:
    """``argmin ½ xᵀ M x − gᵀ x`` subject to ``lower ≤ x ≤ upper``, M symmetric positive
    definite (n, n); NaN where M is not (or holds NaN/inf).

    The unbounded minimiser ``M⁻¹ g`` is returned when it lies inside the box. Otherwise,
    with ``M = L Lᵀ``, the problem is the bounded linear least-squares problem
    ``min |Lᵀ x − L⁻¹ g|²``, solved by ``scipy.optimize.lsq_linear`` (BVLS, exact for
    this size).
    """
    n = len(g)
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(g))):
        return np.full(n, np.nan)
    if n == 0:
        return np.zeros(0)
    # LAPACK's Cholesky directly (what scipy.linalg.cho_factor / cho_solve call, without
    # their checks: this runs at every Gauss–Newton iteration)
    M = np.asarray(M, float)
    factor, info = scipy.linalg.lapack.dpotrf(M, lower=1, clean=0)
    if info != 0:  # not positive definite
        return np.full(n, np.nan)
    x, info = scipy.linalg.lapack.dpotrs(factor, np.asarray(g, float), lower=1)
    if info != 0:
        return np.full(n, np.nan)
    if lower is None and upper is None:
        return x
    lo = np.full(n, -np.inf) if lower is None else np.asarray(lower, float)
    hi = np.full(n, np.inf) if upper is None else np.asarray(upper, float)
    if np.all(x >= lo) and np.all(x <= hi):
        return x
    L = np.tril(factor)
    b = scipy.linalg.solve_triangular(L, g, lower=True)
    res = scipy.optimize.lsq_linear(L.T, b, bounds=(lo, hi), method="bvls")
    return np.clip(res.x, lo, hi)
