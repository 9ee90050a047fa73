"""The banded cyclic solve of the linearly implicit joint step, and the step itself."""
from __future__ import annotations

import numpy as np
import pytest

from cvt_sim.kernel.step import _solve_ring
from cvt_sim.model import ChainModel
from cvt_sim.params import load_config
from cvt_sim.simulate import Simulator, settle

SOLVE_REL_TOL = 1e-10     # well-conditioned SPD ring (mass + stiffness): direct solve to round-off


def _ring_system(n: int, rng: np.random.Generator, open_chain: bool):
    D = np.zeros((n, 3, 3))
    E = np.zeros((n, 3, 3))
    A = np.zeros((3 * n, 3 * n))
    for i in range(n):
        D[i] += np.diag([0.03, 0.03, 5e-7])
    for j in range(n - 1 if open_chain else n):
        i, l = j, (j + 1) % n
        Ji = np.array([[-1, 0, rng.normal() * 5e-3], [0, -1, rng.normal() * 5e-3]])
        Jl = np.array([[1, 0, rng.normal() * 5e-3], [0, 1, rng.normal() * 5e-3]])
        a = 1.3
        D[i] += a * Ji.T @ Ji
        D[l] += a * Jl.T @ Jl
        E[j] += a * Ji.T @ Jl
    for i in range(n):
        A[3 * i:3 * i + 3, 3 * i:3 * i + 3] = D[i]
    for j in range(n):
        i, l = j, (j + 1) % n
        A[3 * i:3 * i + 3, 3 * l:3 * l + 3] += E[j]
        A[3 * l:3 * l + 3, 3 * i:3 * i + 3] += E[j].T
    return D, E, A


@pytest.mark.parametrize("n, open_chain", [(75, False), (25, False), (4, False), (20, True), (3, True)])
def test_solve_ring_matches_dense(n, open_chain):
    rng = np.random.default_rng(n)
    D, E, A = _ring_system(n, rng, open_chain)
    rhs = rng.normal(size=3 * n)
    R = np.zeros((n, 3, 4))
    R[:, :, 0] = rhs.reshape(n, 3)
    _solve_ring(D, E, np.zeros((n, 3, 3)), np.zeros((n, 3, 3)), R, n, np.zeros((5, 3, 3)))
    x = np.linalg.solve(A, rhs)
    assert np.allclose(R[:, :, 0].ravel(), x, rtol=SOLVE_REL_TOL, atol=SOLVE_REL_TOL * np.abs(x).max())


def test_linear_implicit_tracks_explicit_at_small_step():
    """At a step far below every joint period the implicit joints change nothing visible."""
    cfg = load_config("physical_involute")
    st = settle(cfg).state
    model = ChainModel.from_config(cfg)
    from cvt_sim.model import Inputs
    a = Simulator(model, st.copy(), Inputs.from_config(cfg), "semi_implicit", 2e-7)
    b = Simulator(model, st.copy(), Inputs.from_config(cfg), "linear_implicit", 2e-7)
    a.advance(500)
    b.advance(500)
    pa, pb = a.state.poses, b.state.poses
    assert np.max(np.abs(pa[:, :2] - pb[:, :2])) < 2e-7          # m, over 0.1 ms
    assert np.max(np.abs(a.outputs().tension_N - b.outputs().tension_N)) < 0.05 * np.abs(a.outputs().tension_N).max()
