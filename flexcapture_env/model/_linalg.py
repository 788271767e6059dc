"""Compiled (numba) dense LU factorisation with partial pivoting, shared by every kernel.

The kernels solve small dense systems (the AVF Newton matrix, the base block M_bb of eq. 6,
the rigid-equivalent inertia) in place, on preallocated arrays, inside compiled loops where
``np.linalg`` would allocate per call; these two functions are that solver:

    lu_factor(A, piv)    A <- L U of P A in place (L unit lower, below the diagonal; U on and
                         above it), piv[k] the row swapped with row k; False if A is singular
    lu_solve(LU, piv, b) b <- A^-1 b in place from the factors
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def lu_factor(A, piv):
    """In-place LU with partial pivoting; returns False if singular."""
    n = A.shape[0]
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        if big == 0.0 or not np.isfinite(big):
            return False
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            A[i, k] *= inv
            lik = A[i, k]
            if lik != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= lik * A[k, j]
    return True


@njit(cache=True)
def lu_solve(LU, piv, b):
    """Overwrite b with the solution of A x = b, from ``lu_factor``'s LU and piv."""
    n = LU.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= LU[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= LU[i, j] * b[j]
        b[i] = acc / LU[i, i]
