"""Graph constants of the follower topology (algorithm.md §1).

Pure functions on an undirected follower graph with vertices ``1..n`` given as
an edge list. The leader is not a vertex here: it enters through ``a_i0``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def neighbours(n: int, edges: Sequence[Sequence[int]]) -> dict[int, list[int]]:
    """Sorted neighbour lists ``{i: [j, ...]}`` for vertices ``1..n``."""
    out: dict[int, list[int]] = {i: [] for i in range(1, n + 1)}
    for i, j in edges:
        out[int(i)].append(int(j))
        out[int(j)].append(int(i))
    return {i: sorted(v) for i, v in out.items()}


def unreachable(n: int, edges: Sequence[Sequence[int]]) -> set[int]:
    """Vertices not reachable from vertex 1."""
    nb = neighbours(n, edges)
    seen = {1}
    stack = [1]
    while stack:
        for j in nb[stack.pop()]:
            if j not in seen:
                seen.add(j)
                stack.append(j)
    return set(range(1, n + 1)) - seen


def laplacian(n: int, edges: Sequence[Sequence[int]]) -> np.ndarray:
    """Graph Laplacian ``L = D - A`` (unit weights), shape ``(n, n)``."""
    lap = np.zeros((n, n))
    for i, j in edges:
        a, b = int(i) - 1, int(j) - 1
        lap[a, b] -= 1.0
        lap[b, a] -= 1.0
        lap[a, a] += 1.0
        lap[b, b] += 1.0
    return lap


def algebraic_connectivity(lap: np.ndarray) -> float:
    """Second-smallest eigenvalue ``lambda2(L)`` (ascending order)."""
    w = np.linalg.eigvalsh(lap)
    return float(w[1]) if len(w) > 1 else 0.0


def gamma_inf(lap: np.ndarray, omega: float, samples: int = 4000) -> float:
    """``sup_t e^{omega t} ||e^{-L t} - 11^T/N||_inf`` for ``omega < lambda2``.

    Evaluated on a dense grid up to the time where the slowest mode
    ``e^{(omega - lambda2) t}`` has decayed below 1e-9; the supremum of this
    smooth function is attained early (at ``t = 0`` for the paper's path graph,
    where it equals ``2 (N - 1) / N``).
    """
    n = lap.shape[0]
    w, v = np.linalg.eigh(lap)
    lam2 = w[1]
    if not omega < lam2:
        raise ValueError(f"omega = {omega} must be < lambda2 = {lam2} for Gamma_inf to be finite")
    t_end = 21.0 / (lam2 - omega)
    ts = np.concatenate([np.linspace(0.0, min(t_end, 5.0 / lam2), samples), np.linspace(0.0, t_end, samples)])
    proj = np.ones((n, n)) / n
    best = 0.0
    for t in ts:
        m = (v * np.exp(-w * t)) @ v.T - proj
        best = max(best, float(np.exp(omega * t) * np.abs(m).sum(axis=1).max()))
    return best


def initial_disagreement(xi: Sequence[Sequence[float]]) -> float:
    """G0 of Assumption 3: max infinity-norm deviation of ``xi_i`` from their mean."""
    arr = np.asarray(xi, dtype=float)
    return float(np.abs(arr - arr.mean(axis=0)).max())
