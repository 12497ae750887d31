"""Linear models Z_c(s; θ) ≈ c + B θ of the controller impedance, at an anchor θ0.

Two cases, chosen once by the solver's method: :class:`AffineModel` (CCP,
structures with an affine form: exact, independent of θ0) and
:class:`LinearisedModel` (SCP: the Jacobian linearisation at θ0).  Each gives
the model on the transparency-cost grid (:meth:`cost`), on the constraint
grid (:meth:`constraint`) and at any frequencies (:meth:`at`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["AffineModel", "LinearisedModel", "make_model", "linear_term"]


def linear_term(B: np.ndarray, theta) -> np.ndarray:
    """B θ summed term by term, shape (n,) (or (n_sets, n) for 2-D ``theta``), without BLAS.

    ``B``: shape (n, n_params).  OpenBLAS splits these thin products over
    threads once n reaches a few thousand (the constraint grid of a plant
    set of four models); on a loaded 2-core machine, next to numba's threads,
    one such call took 6 ms instead of 10 µs (the four-model ε-front of
    tests/benchmarks/bench_plant_set.py under cProfile: 17.0 s, 6.2 s with
    one BLAS thread).  The same bits as
    ``theta @ B.T`` (the same order of the sums; tests/test_epsilon_models.py).
    """
    theta = np.asarray(theta, dtype=float)
    acc = theta[..., 0, None] * B[:, 0]
    for k in range(1, B.shape[1]):
        acc = acc + theta[..., k, None] * B[:, k]
    return acc


class AffineModel:
    """Z_c = c + B θ exactly (the structure's affine basis); the constraint-grid part is the grid's cache."""

    def __init__(self, structure, s_cost: np.ndarray, grid) -> None:
        self.structure, self.grid = structure, grid
        basis = structure.affine_basis(s_cost)
        self._cost = (basis.phi0, basis.phi.T)

    def cost(self, theta0) -> tuple[np.ndarray, np.ndarray]:
        """(c, B) on the transparency-cost frequencies, shapes (K,), (K, n_p)."""
        return self._cost

    def constraint(self, theta0) -> tuple[np.ndarray, np.ndarray]:
        """(c, B) on the constraint grid, shapes (M,), (M, n_p)."""
        return self.grid.con_model

    def at(self, s: np.ndarray, theta0) -> tuple[np.ndarray, np.ndarray]:
        """(c, B) at the complex frequencies ``s``."""
        basis = self.structure.affine_basis(s)
        return basis.phi0, basis.phi.T


class LinearisedModel:
    """Z_c ≈ Z_c(θ0) + J(θ0)(θ − θ0) (:meth:`Structure.jacobian`), for any structure."""

    def __init__(self, structure, s_cost: np.ndarray, grid) -> None:
        self.structure, self.s_cost, self.grid = structure, s_cost, grid
        # the last (θ0, frequencies, c, B) per kind: an SCP step asks for the
        # model at the same anchor two to four times (the screened step, each
        # build, the correction's first check); s^α dominated those calls
        self._last: dict[str, tuple] = {}

    def _cached(self, kind: str, omega: np.ndarray, s_of, theta0):
        """(c, B) at θ0 on ``omega``, recomputed when θ0 or the frequency array (by identity) changed."""
        key = np.asarray(theta0, dtype=float).tobytes()
        last = self._last.get(kind)
        # (the grid replaces omega_con when it grows, never changes it in place)
        if last is None or last[0] != key or last[1] is not omega:
            last = self._last[kind] = (key, omega, *self.at(s_of(omega), theta0))
        return last[2:]

    def cost(self, theta0):
        """(c, B) on the transparency-cost frequencies at θ0."""
        return self._cached("cost", self.s_cost, lambda s: s, theta0)

    def constraint(self, theta0):
        """(c, B) on the constraint grid at θ0."""
        return self._cached("constraint", self.grid.omega_con, lambda w: 1j * w, theta0)

    def at(self, s: np.ndarray, theta0):
        """(c, B) at the complex frequencies ``s``, linearised at θ0."""
        z0 = self.structure.impedance(s, theta0)
        B = self.structure.jacobian(s, theta0).T
        return z0 - linear_term(B, theta0), B


def make_model(method: str, structure, s_cost: np.ndarray, grid):
    """:class:`AffineModel` for ``method="ccp"``, :class:`LinearisedModel` for ``"scp"``."""
    return (AffineModel if method == "ccp" else LinearisedModel)(structure, s_cost, grid)
