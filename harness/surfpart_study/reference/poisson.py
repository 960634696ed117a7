"""The vectorised NumPy form of the mesh seeds' Poisson-disk subset, as it was
before csrc/poisson.c: Luby's rounds on the pairs SciPy's k-d tree finds. The
reference surfpart.seeding.poisson_subset is tested against bit for bit
(np.array_equal, tests/study/test_poisson.py); the seeds and every golden
that seeds from the mesh are the same as this form gives.
"""
import numpy as np
from scipy.spatial import cKDTree

__all__ = ["poisson_subset_luby", "MAX_ROUNDS"]

MAX_ROUNDS = 64


def poisson_subset_luby(points, rho, rng):
    """Indices of a maximal subset of `points` with no two closer than rho
    (Luby's maximal independent set on the pairs within rho, random
    priorities; vectorised rounds)."""
    n = len(points)
    # (an unbalanced tree builds in half the time; the pairs are the same set)
    pairs = cKDTree(points, balanced_tree=False, compact_nodes=False).query_pairs(rho, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    prio = rng.random(n)
    state = np.zeros(n, np.int8)          # 0 undecided, 1 in, -1 out
    # a pair with a decided end takes no further part: only the pairs
    # with both ends undecided are kept from round to round, and of each
    # such pair only the direction (i, j) with prio[j] > prio[i] beats i
    higher = prio[j] > prio[i]
    for _ in range(MAX_ROUNDS):
        und = state == 0
        if not und.any():
            break
        # i joins when no undecided neighbour j has a higher priority
        beaten = np.zeros(n, bool)
        beaten[i[higher]] = True
        join = und & ~beaten
        state[join] = 1
        out = np.zeros(n, bool)
        out[j[join[i]]] = True
        state[out & (state == 0)] = -1
        live = (state[i] == 0) & (state[j] == 0)
        i, j, higher = i[live], j[live], higher[live]
    state[state == 0] = 1                 # (only after MAX_ROUNDS: never in practice)
    return np.flatnonzero(state == 1)
