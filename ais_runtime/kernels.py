"""The idiotypic network's step on its arrays, compiled (numba, cached on disk): round 1, round 2 and
Farmer's concentrations exactly as ais_runtime/network.py's docstring writes them. On 40 x 8 arrays
numpy's cost is its per-call overhead, not the arithmetic; here each round is one call.
"""

from __future__ import annotations

import numpy as np
from seeds.jit import njit


@njit(cache=True)
def idiotope(P0, P, span):
    """I = max(P0 - P, 0) / (p_max - p_min): the match lost since the seeds (a row or the matrix)."""
    return np.maximum(P0 - P, 0.0) / span


@njit(cache=True)
def provisional(P0, P, c, a, span):
    """Round 1: the provisional winner v = argmax beta * c, beta = P[:, a] (the lowest index on ties),
    and the idiotope it exposes, I[v] (a new row)."""
    v = np.argmax(P[:, a] * c)
    return v, idiotope(P0[v], P[v], span)


@njit(cache=True)
def idiotypic_round(P, c, a, v, idio, b, k1, c0, grow, rate, k2, c_min, c_max, S, act) -> int:
    """Round 2 into S, then the concentrations c (if grow) and the activations act = S * c:

        rho[k] = P[k, :] . idio,  rho[v] = 0            (recognition of v's idiotope)
        D[k] = (c[v] / c0) rho[k],  D[v] = -k1 sum_k (c[k] / c0) rho[k]
        S = beta + b D
        c = clip(c + rate c D + k2 (c0 - c), c_min, c_max)

    the winner argmax act (the lowest index on ties), or -1 if an activation is not finite."""
    rho = (P * idio).sum(axis=1)
    rho[v] = 0.0
    rel = c / c0
    d = rel[v] * rho
    d[v] = -k1 * (rel * rho).sum()
    S[:] = P[:, a] + b * d
    if grow:
        c[:] = np.minimum(np.maximum(c + rate * c * d + k2 * (c0 - c), c_min), c_max)
    return _select(S, c, act)


@njit(cache=True)
def rl_round(P, c, a, S, act) -> int:
    """No idiotypic round: S = beta, act = S * c; the winner as idiotypic_round's."""
    S[:] = P[:, a]
    return _select(S, c, act)


@njit(cache=True)
def _select(S, c, act) -> int:
    act[:] = S * c
    if not np.isfinite(act).all():
        return -1
    return np.argmax(act)
