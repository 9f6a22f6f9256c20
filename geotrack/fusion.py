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
scale; in the FINDINGS prototype (3,500 pixels, s ≈ 140) that is an absolute weight ≈ 140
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

__all__ = ["pixel_block_scale", "solve_stacked"]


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


def solve_stacked(A, r, rho, C, c, w, *, damping: float) -> tuple[np.ndarray, float]:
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

    Returns
    -------
    dq : ndarray of shape (n,)
    scale : float, the pixel-block scale ``s`` used for the constraint rows
    """
    n = A.shape[1] if len(A) else C.shape[1]
    Aw = A * rho[:, None] if rho is not None else A
    M = _gram(Aw, A)
    g = Aw.T @ r
    s = pixel_block_scale(A, rho)
    tr = np.trace(M)
    if len(C):
        Cw = C * ((w * s) ** 2)[:, None]
        M = M + Cw.T @ C
        g = g + Cw.T @ c
        tr += s**2 * np.einsum("ij,ij->", C, C)
    mu = damping * tr / n if tr > 0 else 1.0
    M = M + mu * np.eye(n)
    try:
        dq = scipy.linalg.cho_solve(scipy.linalg.cho_factor(M), g)
    except (np.linalg.LinAlgError, ValueError):  # not positive definite, or NaN/inf inside
        dq = np.full(n, np.nan)
    return dq, s
