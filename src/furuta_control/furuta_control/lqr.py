"""Discrete LQR by the seed's Riccati iteration, and the reference gain (no rclpy).

Section 5.2 of the seed iterates the Riccati difference equation backwards
from ``P_N = Q``:

    P_{k-1} = A' P_k A - A' P_k B (R + B' P_k B)^-1 B' P_k A + Q

until it stops changing, then ``L = (R + B' P B)^-1 B' P A``. Convergence is
declared when the largest change of an entry of P is at most
``tolerance * max(1, max|P|)``; past ``max_iterations`` the design fails.
The result is checked: the closed loop ``A - B L`` must have every
eigenvalue inside the unit circle.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class LQRError(ValueError):
    """The weights or the model cannot give a stabilising LQR; the message says why."""


@dataclass(frozen=True)
class LQRDesign:
    """A converged design.

    Attributes
    ----------
    L : ndarray, shape (1, 4)
        State feedback gain, u = -L x (u per rad, per rad/s).
    P : ndarray, shape (4, 4)
        The converged Riccati solution.
    iterations : int
        Riccati steps taken.
    closed_loop_poles : ndarray
        Eigenvalues of A - B L.
    """

    L: np.ndarray
    P: np.ndarray
    iterations: int
    closed_loop_poles: np.ndarray


def check_weights(Q: np.ndarray, R: np.ndarray, n: int = 4, m: int = 1) -> None:
    """Refuse weights that are not Q = Q' >= 0 (n x n) and R = R' > 0 (m x m).

    Raises
    ------
    LQRError
        Naming the offending matrix.
    """
    if Q.shape != (n, n):
        raise LQRError(f"Q must be {n}x{n}, got shape {Q.shape}")
    if R.shape != (m, m):
        raise LQRError(f"R must be {m}x{m}, got shape {R.shape}")
    if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(R))):
        raise LQRError("Q and R must be finite")
    scale = max(1.0, float(np.max(np.abs(Q))))
    if not np.allclose(Q, Q.T, rtol=0.0, atol=1e-12 * scale):
        raise LQRError("Q must be symmetric")
    if np.min(np.linalg.eigvalsh(Q)) < -1e-12 * scale:
        raise LQRError("Q must be positive semi-definite "
                       f"(smallest eigenvalue {np.min(np.linalg.eigvalsh(Q)):.3g})")
    if not np.allclose(R, R.T) or np.min(np.linalg.eigvalsh(R)) <= 0.0:
        raise LQRError("R must be positive definite")


def check_stabilisable(A: np.ndarray, B: np.ndarray) -> None:
    """Refuse (A, B) with an uncontrollable mode on or outside the unit circle (PBH test)."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - 1e-9:
            pbh = np.hstack([lam * np.eye(n) - A, B])
            if np.linalg.matrix_rank(pbh, tol=1e-9) < n:
                raise LQRError(f"(A, B) is not stabilisable: mode {lam:.4g} is uncontrollable")


def dlqr_iterative(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *,
                   tolerance: float = 1e-10, max_iterations: int = 100_000) -> LQRDesign:
    """The seed's backward Riccati iteration (see module docstring).

    Parameters
    ----------
    A, B : ndarray
        Discrete model, shapes (n, n) and (n, m).
    Q, R : ndarray
        State and input weights.
    tolerance : float, keyword-only
        Relative convergence threshold on P.
    max_iterations : int, keyword-only
        Iteration cap.

    Raises
    ------
    LQRError
        Bad weights, a non-stabilisable pair, no convergence within the cap,
        or an unstable closed loop (Q does not see an unstable mode).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R = np.atleast_2d(np.asarray(R, dtype=float))
    check_weights(Q, R, A.shape[0], B.shape[1])
    check_stabilisable(A, B)
    P = Q.copy()
    for iteration in range(1, max_iterations + 1):
        BtP = B.T @ P
        gain = np.linalg.solve(R + BtP @ B, BtP @ A)
        P_next = A.T @ P @ A - (A.T @ P @ B) @ gain + Q
        P_next = 0.5 * (P_next + P_next.T)
        if not np.all(np.isfinite(P_next)):
            raise LQRError("Riccati iteration diverged (P not finite)")
        change = float(np.max(np.abs(P_next - P)))
        P = P_next
        if change <= tolerance * max(1.0, float(np.max(np.abs(P)))):
            break
    else:
        raise LQRError(f"Riccati iteration did not converge in {max_iterations} steps "
                       f"(last change {change:.3g})")
    BtP = B.T @ P
    L = np.linalg.solve(R + BtP @ B, BtP @ A)
    poles = np.linalg.eigvals(A - B @ L)
    if np.max(np.abs(poles)) >= 1.0:
        raise LQRError("closed loop A - B L is unstable: Q does not penalise an unstable "
                       f"mode (pole magnitude {np.max(np.abs(poles)):.4f})")
    return LQRDesign(L=L, P=P, iterations=iteration, closed_loop_poles=poles)


def reference_gain(A: np.ndarray, B: np.ndarray, L: np.ndarray, C: np.ndarray) -> float:
    """l_r of eq. 10: static gain 1 from the reference to C x in closed loop.

    ``l_r = 1 / (C (I - A + B L)^-1 B)``.

    Raises
    ------
    LQRError
        If the closed loop has no static gain to C x (a zero at z = 1).
    """
    n = A.shape[0]
    static = float((np.atleast_2d(C) @ np.linalg.solve(np.eye(n) - A + B @ L, B))[0, 0])
    if abs(static) < 1e-12:
        raise LQRError("the closed loop has no static gain from u to the reference output")
    return 1.0 / static
