"""The convexified ε-subproblem as a list of constraint blocks.

Variables x = (ξ, t_1..t_K): θ = lower + D ξ with D = diag(upper − lower),
so that 0 ≤ ξ ≤ 1, and t_k ≥ |Z_c(jω_k; θ)| / |Z_c(jω_k; θ0)| the epigraph
variables of the majorised cost; the objective is Σ_k W_k t_k / ln b.  Each
block is one kind of constraint, given in ξ (every cone divided by |Z_c(θ0)|
at its frequency, which leaves it unchanged but makes all entries O(1):
Clarabel then needs about half the iterations).  A block gives its rows
for the conic backend (``A``, ``b``: b − A ξ in the cone) and its readable
cvxpy constraints (:meth:`cvxpy`), which the cvxpy backend solves instead:
the two are the same constraint written twice, checked against each other
by ``tests/test_epsilon_backends.py``.

A new ε constraint is one :class:`LinearBlock` or :class:`SocBlock`
subclass (or a :class:`NormBound`) returned by an
:class:`EpsilonConstraint`, plus its check of a verified design
(``docs/extending.md``, "A new ε-constraint").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import clarabel
import numpy as np
import scipy.sparse as sp

from .backend import TANGENT_REGULARIZATION, ConicProblem

__all__ = ["LinearBlock", "SocBlock", "BoxBlock", "CostBlock", "DiscBlock", "TangentBlock", "NormBound",
           "Anchor", "EpsilonConstraint", "Subproblem"]


def _re(c: np.ndarray, B: np.ndarray, xi):
    """Re and Im of c + B ξ as cvxpy expressions."""
    return c.real + B.real @ xi, c.imag + B.imag @ xi


class LinearBlock:
    """Rows b − A ξ ≥ 0 (a nonnegative cone); ``A`` (m, n_p), ``b`` (m,)."""

    kind = "linear"
    A: np.ndarray
    b: np.ndarray

    def __len__(self) -> int:
        return int(self.b.shape[0])

    def cvxpy(self, xi, t) -> list:
        """The rows as cvxpy constraints (subclasses write them readably)."""
        return [self.A @ xi <= self.b] if len(self) else []


class SocBlock:
    """Cones (b_r − A_r ξ) ∈ SOC(d), one per row r; ``A`` (m, d, n_p), ``b`` (m, d)."""

    kind = "soc"
    A: np.ndarray
    b: np.ndarray
    #: the first row of cone k also holds −t_k (the cost's epigraph variable)
    epigraph = False

    def __len__(self) -> int:
        return int(self.b.shape[0])

    def cvxpy(self, xi, t) -> list:
        """The cones as cvxpy constraints (subclasses write them readably)."""
        import cvxpy as cp

        out = []
        for r in range(len(self)):
            u = self.b[r] - self.A[r] @ xi
            out.append(cp.SOC(u[0], u[1:]))
        return out


class BoxBlock(LinearBlock):
    """0 ≤ ξ ≤ 1: the parameter bounds (or the SCP trust region)."""

    def __init__(self, n_p: int) -> None:
        self.n_p = n_p
        self.A = np.vstack([-np.eye(n_p), np.eye(n_p)])
        self.b = np.concatenate([np.zeros(n_p), np.ones(n_p)])

    def cvxpy(self, xi, t) -> list:
        return [xi >= 0, xi <= 1]


class CostBlock(SocBlock):
    """|c + B ξ| ≤ t_k at each transparency frequency (c, B: Z_c/|Z_c(θ0)| in ξ)."""

    epigraph = True

    def __init__(self, c: np.ndarray, B: np.ndarray) -> None:
        self.c, self.B = c, B
        K, n_p = B.shape
        A = np.zeros((K, 3, n_p))
        A[:, 1] = -B.real
        A[:, 2] = -B.imag
        self.A = A
        self.b = np.stack([np.zeros(K), c.real, c.imag], axis=1)

    def cvxpy(self, xi, t) -> list:
        import cvxpy as cp

        zr, zi = _re(self.c, self.B, xi)
        return [cp.norm(cp.vstack([zr, zi]), 2, axis=0) <= t]


class DiscBlock(LinearBlock):
    """|Z_c + g| ≥ ε|Z_c| as the supporting half-plane of the excluded disc (``constraint="disc"``, ε < 1).

    |Z_c + g| ≥ ε|Z_c| ⇔ Z_c outside the disc of centre −g/(1−ε²) and
    radius ε|g|/(1−ε²); its supporting half-plane at the point nearest
    Z_c(θ0) is the largest convex inner approximation: a linear row
    Re(conj(n)(Z_c − centre)) − radius ≥ 0, n the unit normal.  ``z0``:
    Z_c(θ0) at each row's frequency, ``c``, ``B``: Z_c·w in ξ, ``w`` =
    1/|Z_c(θ0)|, ``eps``: each row's level.
    """

    def __init__(self, z0, c, B, g, eps, w) -> None:
        centre = -g / (1.0 - eps**2)
        radius = eps * np.abs(g) / (1.0 - eps**2)
        nrm = z0 - centre
        nh = np.conj(nrm) / np.abs(nrm)
        self.c, self.B, self.nh, self.offset, self.bound = c, B, nh, centre * w, radius * w
        self.b = np.real(nh * (c - centre * w)) - radius * w
        self.A = -np.real(nh[:, None] * B)

    def cvxpy(self, xi, t) -> list:
        import cvxpy as cp

        if not len(self):
            return []
        zr, zi = _re(self.c, self.B, xi)
        # Re(n̄ (Z − centre)) ≥ radius, with n̄ = nh
        nh, o = self.nh, self.offset
        return [cp.multiply(nh.real, zr - o.real) - cp.multiply(nh.imag, zi - o.imag) >= self.bound]


class TangentBlock(SocBlock):
    """|Z_c + g| ≥ ε|Z_c| with |Z_c + g| replaced by its tangent at θ0: ε|Z_c| ≤ Re(ū(Z_c + g)) (an SOC per row).

    ``uh`` = conj(u)/|u| with u = Z_c(θ0) + g; ``c``, ``B``, ``g``, ``w`` as
    in :class:`DiscBlock`; ``eps`` the level (per row, or one number).
    """

    def __init__(self, uh, c, B, g, eps, w) -> None:
        self.c, self.B, self.uh, self.gw, self.eps = c, B, uh, g * w, eps
        lc = np.real(uh * (c + g * w))
        lB = np.real(uh[:, None] * B)
        e = eps[:, None] if np.ndim(eps) else eps
        self.A = np.stack([-lB, -e * B.real, -e * B.imag], axis=1)
        self.b = np.stack([lc, eps * c.real, eps * c.imag], axis=1)

    def cvxpy(self, xi, t) -> list:
        import cvxpy as cp

        if not len(self):
            return []
        zr, zi = _re(self.c, self.B, xi)
        uh, gw = self.uh, self.gw
        tangent = cp.multiply(uh.real, zr + gw.real) - cp.multiply(uh.imag, zi + gw.imag)
        return [cp.multiply(self.eps, cp.norm(cp.vstack([zr, zi]), 2, axis=0)) <= tangent]


class NormBound(SocBlock):
    """|c + B ξ| ≤ bound per row (e.g. a cap on |Z_c| at some frequencies): a ready-made block for new constraints."""

    def __init__(self, c: np.ndarray, B: np.ndarray, bound) -> None:
        self.c, self.B = np.atleast_1d(c), np.atleast_2d(B)
        self.bound = np.broadcast_to(np.asarray(bound, dtype=float), self.c.shape)
        m, n_p = self.B.shape
        A = np.zeros((m, 3, n_p))
        A[:, 1] = -self.B.real
        A[:, 2] = -self.B.imag
        self.A = A
        self.b = np.stack([self.bound, self.c.real, self.c.imag], axis=1)

    def cvxpy(self, xi, t) -> list:
        import cvxpy as cp

        zr, zi = _re(self.c, self.B, xi)
        return [cp.norm(cp.vstack([zr, zi]), 2, axis=0) <= self.bound]


@dataclass
class Anchor:
    """What a constraint block is built from: the anchor θ0, the box of ξ and the Z_c model.

    Attributes
    ----------
    theta0 : ndarray, shape (n_params,)
        The anchor design.
    lower, scale : ndarray, shape (n_params,)
        θ = lower + scale · ξ.
    epsilon : float
        The level of this subproblem [-].
    model : AffineModel or LinearisedModel
        Z_c ≈ c + B θ (:mod:`~robust_phri.methods.epsilon.models`).
    """

    theta0: np.ndarray
    lower: np.ndarray
    scale: np.ndarray
    epsilon: float
    model: object

    def impedance(self, s) -> tuple[np.ndarray, np.ndarray]:
        """(c, B) with Z_c(s) ≈ c + B ξ at the complex frequencies ``s`` (exact for CCP)."""
        c, B = self.model.at(np.atleast_1d(np.asarray(s, dtype=complex)), self.theta0)
        return c + B @ self.lower, B * self.scale[None, :]


class EpsilonConstraint:
    """A further constraint of the ε-subproblems (``constraints=`` of :class:`EpsilonSolver`).

    Subclasses give :meth:`block`, the constraint convexified at an anchor
    (an inner approximation, so that the descent's iterates keep it), and
    :meth:`check`, its test on a verified design: a level whose design fails
    it has status ``short``.
    """

    #: named in a level's message when :meth:`check` fails
    name = "constraint"

    def block(self, anchor: Anchor):
        """The block at ``anchor`` (:class:`LinearBlock` or :class:`SocBlock`)."""
        raise NotImplementedError

    def check(self, theta: np.ndarray) -> bool:
        """True when the design ``theta`` meets the constraint."""
        raise NotImplementedError


@dataclass
class Subproblem:
    """One convex subproblem: min Σ ``cost_scale``_k t_k over the blocks' constraints.

    The conic form (:meth:`conic`) puts the linear blocks first, in order,
    as one nonnegative cone, then the cones of the SOC blocks, in order; the
    t_k columns are the first rows of the :class:`CostBlock`'s cones.
    """

    blocks: list
    n_p: int
    cost_scale: np.ndarray
    role: str = "descent"
    _conic: ConicProblem | None = field(default=None, repr=False)

    @property
    def q(self) -> np.ndarray:
        """The objective's coefficients of x = (ξ, t)."""
        return np.concatenate([np.zeros(self.n_p), self.cost_scale])

    def conic(self) -> ConicProblem:
        """The Clarabel data (CSC assembled directly: scipy's hstack/vstack cost more than the arithmetic)."""
        if self._conic is not None:
            return self._conic
        n_p = self.n_p
        lin = [b for b in self.blocks if b.kind == "linear"]
        soc = [b for b in self.blocks if b.kind == "soc"]
        n_lin = sum(len(b) for b in lin)
        A_theta = np.vstack([b.A for b in lin] + [b.A.reshape(-1, n_p) for b in soc])
        b = np.concatenate([blk.b for blk in lin] + [blk.b.ravel() for blk in soc])
        cones = [clarabel.NonnegativeConeT(n_lin)]
        row, t_rows = n_lin, None
        for blk in soc:
            d = blk.b.shape[1] if blk.b.ndim == 2 else 3
            if blk.epigraph:
                t_rows = row + d * np.arange(len(blk))
            cones += [clarabel.SecondOrderConeT(d)] * len(blk)
            row += d * len(blk)
        K = self.cost_scale.size
        # n_p dense columns, then one −1 per t_k column (int32 indices: scipy
        # would otherwise check and convert them)
        n_rows = A_theta.shape[0]
        data = np.concatenate([A_theta.T.ravel(), -np.ones(K)])
        indices = np.concatenate([np.tile(np.arange(n_rows, dtype=np.int32), n_p), t_rows.astype(np.int32)])
        indptr = np.concatenate([np.arange(n_p + 1, dtype=np.int32) * n_rows,
                                 n_p * n_rows + np.arange(1, K + 1, dtype=np.int32)])
        A = sp.csc_matrix((data, indices, indptr), shape=(n_rows, n_p + K))
        # nearly parallel tangent cones of neighbouring points: a smaller regularisation (backend)
        reg = TANGENT_REGULARIZATION if any(isinstance(blk, TangentBlock) for blk in soc) else None
        self._conic = ConicProblem(self.q, A, b, cones, self.role, reg)
        return self._conic

    def cvxpy(self):
        """(cvxpy problem, expression of x = (ξ, t)): every block's readable constraints."""
        import cvxpy as cp

        xi, t = cp.Variable(self.n_p), cp.Variable(self.cost_scale.size)
        cons = [c for blk in self.blocks for c in blk.cvxpy(xi, t)]
        return cp.Problem(cp.Minimize(self.cost_scale @ t), cons), cp.hstack([xi, t])
