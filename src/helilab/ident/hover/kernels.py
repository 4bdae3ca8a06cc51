"""Compiled kernel: batched ZOH + segment simulation with least-squares initial states.

For every candidate: the exact ZOH model ``(Ad, Bd)`` (matrix exponential of the
augmented matrix, scaling and squaring with a degree-14 Taylor polynomial, accurate to
rounding), ``Phi_k = C Ad^k`` for ``k < L`` and ``G = sum_k Phi_k' W Phi_k``. For every
segment of ``L`` samples the forced response from ``x = 0`` gives residuals ``r_k``; the
free response is ``Phi_k x0``; the best ``x0`` solves ``G x0 = b`` with
``b = sum_k Phi_k' W r_k``, and the segment's cost is ``sum r_k' W r_k - b' x0``.

Candidates are processed in chunks of :data:`CHUNK` (padded), laid out individual-last
inside a chunk so that the innermost loops have a constant trip count and vectorise;
chunks are spread over threads. One kernel serves the cost (18) and the residual vector,
so every optimiser minimises exactly the same numbers.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Candidates per chunk (a compile-time trip count of the innermost loops).
CHUNK = 8
#: Below this fraction of the forced cost the closed form is recomputed directly.
_CANCEL = 1e-9
#: A model whose ``|C Ad^k|`` exceeds this within one segment counts as exploding.
_PHI_MAX = 1e60


@njit(cache=True, nogil=True)
def expm_zoh(A, B, dt, Ad, Bd):
    """Exact ZOH of one model: ``[[Ad, Bd], [0, I]] = exp([[A, B], [0, 0]] dt)``.

    Scaling and squaring: the augmented matrix is scaled by ``2^-s`` to 1-norm <= 1/2, a
    degree-14 Taylor polynomial (Horner) is evaluated and squared ``s`` times; the
    truncation error ``0.5^15 / 15!`` is far below rounding.
    """
    n, m = B.shape
    N = n + m
    M = np.zeros((N, N))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    norm = 0.0
    for c in range(N):
        s_c = 0.0
        for r in range(N):
            s_c += abs(M[r, c])
        norm = max(norm, s_c)
    s = 0
    while norm > 0.5 and s < 60:
        norm *= 0.5
        s += 1
    M *= 0.5 ** s
    E = np.eye(N)
    T = np.empty((N, N))
    for k in range(14, 0, -1):  # E = I + M/k E, Horner
        _matmul(M, E, T)
        for r in range(N):
            for c in range(N):
                E[r, c] = T[r, c] / k + (1.0 if r == c else 0.0)
    for _ in range(s):
        _matmul(E, E, T)
        E[:, :] = T
    Ad[:, :] = E[:n, :n]
    Bd[:, :] = E[:n, n:]


@njit(cache=True, nogil=True)
def _matmul(X, Y, out):
    """``out = X @ Y`` for small square matrices (no BLAS call overhead)."""
    N = X.shape[0]
    for r in range(N):
        for c in range(N):
            out[r, c] = 0.0
        for l in range(N):
            xl = X[r, l]
            for c in range(N):
                out[r, c] += xl * Y[l, c]


@njit(cache=True, nogil=True)
def _direct(Ad, Bd, y, u, meas, k0, L, sw, x0):
    """Cost of one segment simulated from ``x0`` (the safe way)."""
    nx, nu = Bd.shape
    x = x0.copy()
    xn = np.zeros(nx)
    acc = 0.0
    for k in range(k0, k0 + L):
        for j in range(meas.size):
            e = sw[j] * (y[k, j] - x[meas[j]])
            acc += e * e
        for r in range(nx):
            v = 0.0
            for c in range(nu):
                v += Bd[r, c] * u[k, c]
            for c in range(nx):
                v += Ad[r, c] * x[c]
            xn[r] = v
        for r in range(nx):
            x[r] = xn[r]
    return acc


@njit(cache=True, nogil=True, fastmath={"contract", "arcp", "nsz"}, error_model="numpy")
def _prepare(A, B, dt, meas, w, L, i0, AdC, BdC, PhiC, GinvC, ok):
    """ZOH, Phi and G^+ of the chunk's candidates (chunk layout, individual last)."""
    nx, nu = A.shape[1], B.shape[2]
    ny = meas.size
    Ad = np.zeros((nx, nx))
    Bd = np.zeros((nx, nu))
    for i in range(CHUNK):
        expm_zoh(A[i0 + i], B[i0 + i], dt, Ad, Bd)
        AdC[:, :, i] = Ad
        BdC[:, :, i] = Bd
    PhiC[:] = 0.0
    for j in range(ny):
        for i in range(CHUNK):
            PhiC[0, j, meas[j], i] = 1.0
    G = np.zeros((nx, nx, CHUNK))
    for k in range(L):
        if k > 0:
            for j in range(ny):
                for c in range(nx):
                    for l in range(nx):
                        for i in range(CHUNK):
                            PhiC[k, j, c, i] += PhiC[k - 1, j, l, i] * AdC[l, c, i]
        for j in range(ny):
            for a in range(nx):
                for c in range(nx):
                    for i in range(CHUNK):
                        G[a, c, i] += w[j] * PhiC[k, j, a, i] * PhiC[k, j, c, i]
    for i in range(CHUNK):
        good = ok[i0 + i]
        for v in PhiC[:, :, :, i].ravel():
            if not abs(v) < _PHI_MAX:
                good = False
                break
        ok[i0 + i] = good
        if good:
            GinvC[:, :, i] = np.linalg.pinv(np.ascontiguousarray(G[:, :, i]))
        else:
            GinvC[:, :, i] = 0.0
            AdC[:, :, i] = 0.0
            BdC[:, :, i] = 0.0


@njit(cache=True, nogil=True, fastmath={"contract", "arcp", "nsz"}, error_model="numpy")
def _chunk(A, B, dt, y, u, meas, starts, L, sw, i0, cost, res, store, ok):
    nx, nu, ny = A.shape[1], B.shape[2], meas.size
    AdC = np.zeros((nx, nx, CHUNK))
    BdC = np.zeros((nx, nu, CHUNK))
    PhiC = np.zeros((L, ny, nx, CHUNK))
    GinvC = np.zeros((nx, nx, CHUNK))
    _prepare(A, B, dt, meas, sw * sw, L, i0, AdC, BdC, PhiC, GinvC, ok)
    x = np.zeros((nx, CHUNK))
    xn = np.zeros((nx, CHUNK))
    b = np.zeros((nx, CHUNK))
    x0 = np.zeros((nx, CHUNK))
    accf = np.zeros(CHUNK)
    total = np.zeros(CHUNK)
    wr = np.zeros(CHUNK)
    for s in range(starts.size - 1):
        k0 = starts[s]
        x[:] = 0.0
        b[:] = 0.0
        accf[:] = 0.0
        for kk in range(L):
            k = k0 + kk
            for j in range(ny):
                mj = meas[j]
                w2 = sw[j] * sw[j]
                for i in range(CHUNK):
                    e = y[k, j] - x[mj, i]
                    wr[i] = w2 * e
                    accf[i] += wr[i] * e
                for r in range(nx):          # b += Phi_k' W r_k
                    for i in range(CHUNK):
                        b[r, i] += PhiC[kk, j, r, i] * wr[i]
                if store:
                    for i in range(CHUNK):
                        res[i0 + i, k - starts[0], j] = sw[j] * (y[k, j] - x[mj, i])
            if kk == L - 1:
                break
            for r in range(nx):
                for i in range(CHUNK):
                    xn[r, i] = 0.0
                for c in range(nu):
                    uc = u[k, c]
                    for i in range(CHUNK):
                        xn[r, i] += BdC[r, c, i] * uc
                for c in range(nx):
                    for i in range(CHUNK):
                        xn[r, i] += AdC[r, c, i] * x[c, i]
            for r in range(nx):
                for i in range(CHUNK):
                    x[r, i] = xn[r, i]
        for r in range(nx):                 # x0 = G^+ b
            for i in range(CHUNK):
                v = 0.0
                for c in range(nx):
                    v += GinvC[r, c, i] * b[c, i]
                x0[r, i] = v
        for i in range(CHUNK):
            c_seg = accf[i]
            if np.isfinite(c_seg):
                bx = 0.0
                for r in range(nx):
                    bx += b[r, i] * x0[r, i]
                c_seg = accf[i] - bx
                if not c_seg > _CANCEL * accf[i]:
                    d = _direct(AdC[:, :, i].copy(), BdC[:, :, i].copy(), y, u, meas, k0, L,
                                sw, x0[:, i].copy())
                    if d < accf[i]:
                        c_seg = d
                    else:
                        c_seg = accf[i]
                        x0[:, i] = 0.0
            else:
                x0[:, i] = 0.0
            total[i] += c_seg
        if store:                          # residuals of the forced + free response
            for kk in range(L):
                k = k0 + kk - starts[0]
                for j in range(ny):
                    for i in range(CHUNK):
                        v = 0.0
                        for r in range(nx):
                            v += PhiC[kk, j, r, i] * x0[r, i]
                        res[i0 + i, k, j] -= sw[j] * v
    for i in range(CHUNK):
        cost[i0 + i] = total[i] if ok[i0 + i] else np.inf


@njit(cache=True, parallel=True, nogil=True)
def segment_sim(A, B, dt, y, u, meas, starts, sw, cost, res, store, ok):
    """Cost (18) of every candidate, each segment with its least-squares initial state.

    Parameters
    ----------
    A, B : ndarray, shapes (n, nx, nx), (n, nx, nu)
        Continuous models; ``n`` a multiple of :data:`CHUNK` (pad with copies).
    dt : float
        Sample time [s].
    y, u : ndarray, shapes (M, ny), (M, nu)
        Outputs (the states ``meas``) and inputs, trim removed.
    meas : ndarray of int64
        State index of each output.
    starts : ndarray of int64
        Segment starts; every segment has ``starts[1] - starts[0]`` samples.
    sw : ndarray, shape (ny,)
        Square roots of the diagonal weights.
    cost : ndarray, shape (n,)
        Output; ``inf`` for a model that explodes within one segment (``|C Ad^k|`` above
        :data:`_PHI_MAX`, which also bounds the forced response, so no overflow occurs
        for the models that pass) or whose response overflows.
    res : ndarray, shape (n, S L, ny) or (0, 0, 0)
        Output when ``store``: weighted residuals ``sqrt(w) (y - y_sim)``.
    store : bool
        Write ``res``.
    ok : ndarray of bool, shape (n,)
        In: finite models; out: also not exploding.
    """
    n = A.shape[0]
    L = starts[1] - starts[0]
    for c in prange(n // CHUNK):
        _chunk(A, B, dt, y, u, meas, starts, L, sw, c * CHUNK, cost, res, store, ok)
