"""The constraint grid: the frequencies where |1 + L| ≥ ε is imposed, and its screening.

The constraint grid is a subset of the evaluator's robustness grid: every
``stride``-th point plus the neighbourhood of each corner's minimum of
|1 + L|; it grows as the descent follows the minima (on the evaluator's
refinement grid, :meth:`ConstraintGrid.offending_frequencies`).  Per
constraint row (a robustness corner, or a stability corner of another
scenario, e.g. contact) it holds g = P Z_eq; in box mode the centre and the
generators of the value set of P Z_eq over the box.  The stability rows are
written κ|1 + L| ≥ ε with κ = max(1, ε/margin) (:meth:`set_level`), so
every comparison with ε holds for them unchanged.

Stability scenarios other than the robustness one (e.g. contact, k_eq up to
3000 N/m in problems/franka_contact.toml) add constraint rows after the ρ
rows: at each of their corners that is not a robustness corner,
|1 + L| ≥ min(``STABILITY_MARGIN``, ε) on the constraint grid, linearised at
the anchor exactly like the ρ rows (so the segment from a stable anchor stays
off −1 on the samples), screened, and tracked at their local minima.  An
anchor with less contact margin than that lowers only their requirement
(:meth:`ConstraintGrid.fit_stability_rows`), never ε of the ρ rows.  A
problem whose stability scenarios are the robustness scenario (the paper's:
S1) has no such rows: its fronts are bitwise those without them.  A plant
set (several plant models, ``Problem.plant_models``) repeats every row
for each model: rows are (model, corner) pairs, g = P_m Z_eq, the ρ rows of
all models first, then their stability rows; in box mode one row per model.

The constraints are held per *point*, a (row, frequency) pair, in index
arrays (``point_row``, ``point_col`` into ``omega_con``, sorted by row, then
column): a model's rows have points at the stride grid and at the
frequencies its own minima asked for, not at the other models' (which would
make the work M × n_con(M), n_con growing with M too: the four-model front
spent most of its time on such points).  With one model every row has a
point at every frequency, in the order of the dense (rows × n_con) array,
so its fronts are those of the dense grid bit for bit.  Only the
constraint points with |1 + L| < ``screen`` · ε at the anchor enter a
subproblem; the rest are checked at its solution
(:meth:`~robust_phri.methods.epsilon.descent.DescentMixin._screened_step`).
"""

from __future__ import annotations

import numpy as np

from ...model.loop import equivalent_impedance
from ..metrics import box_terms
from ..metrics.kernels import affine_offending, zonotope_support
from .box_offending import box_offending
from .models import linear_term

__all__ = ["ConstraintGrid", "local_minima"]


def _split_sets(g: np.ndarray) -> tuple:
    """(centre, real and imaginary parts of the generators, contiguous) of box rows ``g`` (centre first)."""
    return g[0], np.ascontiguousarray(g[1:].real), np.ascontiguousarray(g[1:].imag)


def _set_ratio(z: np.ndarray, g0: np.ndarray, gr: np.ndarray, gi: np.ndarray) -> np.ndarray:
    """min over t ∈ [−1, 1]^n of |z + g0 + Σ_k t_k g_k| / |z| = min |1 + L| over the box, shape of ``z``.

    ``z``: Z_c, shape (N,); ``g0``: the centres, (N,); ``gr``, ``gi``: the
    generators' parts, (n_gen, N).  The distance of the unscaled zonotope
    divided by |Z_c| (that of 1 + G/Z_c is the same up to rounding) spares
    the complex quotients; the design-independent parts are split once.
    """
    return _support(z + g0, gr, gi)[0] / np.abs(z)


def _support(c: np.ndarray, gr: np.ndarray, gi: np.ndarray) -> tuple:
    """:func:`~robust_phri.methods.metrics.kernels.zonotope_support` of centres ``c`` (all parts contiguous: its compiled signature)."""
    return zonotope_support(np.ascontiguousarray(c.real), np.ascontiguousarray(c.imag), gr, gi)


def _clip_index(i: np.ndarray, n: int) -> np.ndarray:
    """``i`` clipped to 0 … n − 1 (np.clip of integers costs thrice as much here)."""
    return np.minimum(np.maximum(i, 0), n - 1)


def local_minima(y: np.ndarray, level: float) -> np.ndarray:
    """Mask of the samples of each row that are local minima below ``level`` (ends compared with their one neighbour)."""
    idx = y < level
    idx[:, 1:] &= y[:, 1:] <= y[:, :-1]
    idx[:, :-1] &= y[:, :-1] <= y[:, 1:]
    return idx


class ConstraintGrid:
    """Constraint rows and frequencies of one structure's ε-subproblems.

    Parameters
    ----------
    problem : Problem
    structure : Structure
    evaluator : DesignEvaluator
        Its robustness grid, refinement grid and worst-case mode are used.
    n_params : int
    stride : int
        The initial grid is every ``stride``-th point of the robustness grid.
    stability_margin : float
        |1 + L| required at the stability rows while ε ≥ it [-].
    """

    def __init__(self, problem, structure, evaluator, n_params: int, *, stride: int,
                 stability_margin: float) -> None:
        self.problem, self.structure, self.ev = problem, structure, evaluator
        self.n_p = int(n_params)
        self.stride = stride
        ev = evaluator
        #: ``worst_case = "box"``: one constraint per frequency on the value set of P Z_eq over the box
        self.box = ev.worst_case == "box"
        rob = ev.corners[ev.rob_idx]
        # a corner with Z_eq ≡ 0 has |1 + L| ≡ 1: no constraint for ε ≤ 1
        self.rob = rob[np.any(rob != 0, axis=1)]
        # the corners of the stability scenarios other than the robustness one
        # (e.g. contact) that are not robustness corners: constraint rows
        # |1 + L| ≥ min(stability_margin, ε) after the ρ rows.  The robustness
        # scenario's own other corners stay with the verification, as before
        # (its fronts are unchanged); the box mode's stability is its zero
        # exclusion, verified.
        others = tuple(n for n in problem.stability_scenarios if n != problem.robustness.scenario)
        stab = problem.stability_corners(others) if others and not self.box else np.empty((0, 3))
        stab = stab[np.any(stab != 0, axis=1)]
        self.stab_rows = stab[~(stab[:, None, :] == self.rob[None, :, :]).all(axis=2).any(axis=1)]
        #: the plant models, nominal first: every row is repeated for each (one model: the rows as always)
        self.plants = tuple(problem.plant_models.values())
        self.n_models = len(self.plants)
        n_c, n_s = (1 if self.box else self.rob.shape[0]), self.stab_rows.shape[0]
        #: ρ rows (model-major): one per model in box mode, else one per (model, robustness corner)
        self.n_rob = self.n_models * n_c
        #: per model, its constraint rows: its ρ rows, then its stability rows
        self.model_rows = tuple(np.concatenate([np.arange(m * n_c, (m + 1) * n_c),
                                                self.n_rob + np.arange(m * n_s, (m + 1) * n_s)])
                                for m in range(self.n_models))
        self.stability_margin = float(stability_margin)
        #: per constraint row, the factor κ of the scaled ratio κ|1 + L| ≥ ε (1 on the ρ rows)
        self.kappa = np.ones(self.n_rob + self.n_models * n_s)
        self._stab_req = self.stability_margin  # |1 + L| required at those rows at the current level
        self.omega_dense = ev.omega
        self._log_omega_dense = np.log(ev.omega)
        # the evaluator refines ρ on a grid refine_factor times denser (its
        # samples at every refine_factor-th point are the dense grid's, checked
        # below); the constraint grid follows the minima on that fine grid
        self._fine_factor = int(getattr(ev, "refine_factor", 32))
        fine = ev.robustness_grid.denser(self._fine_factor).omega()
        aligned = fine.size == (ev.omega.size - 1) * self._fine_factor + 1 and np.allclose(
            fine[:: self._fine_factor], ev.omega, rtol=1e-12)
        self._omega_fine = fine if aligned else None
        self._fine_cache = None  # (g, affine model) on the fine grid, built on first use
        self._model_blocks = None  # per model, (g dense, g fine) of its rows, contiguous, built on first use
        self.dense_basis = self.structure.affine_basis(1j * self.omega_dense) if self.structure.is_affine else None
        self.g_dense = self.g(1j * self.omega_dense)
        #: box: per model, its sets on the dense grid split for the compiled distance (:func:`_split_sets`)
        self._dense_sets = [_split_sets(b) for b in self._model_blocks_of(self.g_dense)] if self.box else None
        self._fine_sets = None  # the same on the fine grid, built on first use
        self._clear()

    @property
    def has_stability_rows(self) -> bool:
        """Rows of stability scenarios other than the robustness one (scaled by κ)."""
        return bool(self.stab_rows.size)

    def g(self, s: np.ndarray) -> np.ndarray:
        """P(s) Z_eq,i(s) for every constraint row, shape (n_rows, n_s).

        Box mode: per model the centre and the generators of the value set of
        P Z_eq over the robustness box (:func:`robust_phri.methods.metrics.box_terms`),
        shape (n_models (1 + n_gen), n_s).
        """
        if self.box:
            # per model: the centre, then the generators (model-major blocks of 1 + n_gen rows)
            return np.vstack([self.g_model(m, s) for m in range(self.n_models)])
        z_rob = equivalent_impedance(s, self.rob[:, 0], self.rob[:, 1], self.rob[:, 2])
        p = [plant(s)[None, :] for plant in self.plants]
        rows = [pm * z_rob for pm in p]
        if self.stab_rows.size:
            z_stab = equivalent_impedance(s, self.stab_rows[:, 0], self.stab_rows[:, 1], self.stab_rows[:, 2])
            rows += [pm * z_stab for pm in p]
        return np.vstack(rows) if len(rows) > 1 else rows[0]

    def g_model(self, m: int, s: np.ndarray) -> np.ndarray:
        """:meth:`g` of model ``m``'s rows (``model_rows[m]``; box: its centre and generators), shape (n, n_s)."""
        p = self.plants[m](s)
        if self.box:
            a0, a = box_terms(p, s, self.ev.robustness_box)
            return np.vstack([a0[None, :], a])
        rows = [p[None, :] * equivalent_impedance(s, self.rob[:, 0], self.rob[:, 1], self.rob[:, 2])]
        if self.stab_rows.size:
            z_stab = equivalent_impedance(s, self.stab_rows[:, 0], self.stab_rows[:, 1], self.stab_rows[:, 2])
            rows.append(p[None, :] * z_stab)
        return np.vstack(rows) if len(rows) > 1 else rows[0]

    def fit_stability_rows(self, r: np.ndarray, epsilon: float) -> np.ndarray:
        """Lower the stability rows' requirement to what the current iterate has, when it has less.

        ``r``: :meth:`point_ratio` at the iterate (rescaled in place and
        returned).  The iterate (a stable anchor, or reached from one inside
        the convex set) keeps its contact margin; without this its shortfall
        at a stability row would lower ε of the ρ rows too (``_iterate``
        never asks more than the anchor has), and the level would slide.
        """
        if not self.stab_rows.size or self.box:
            return r
        k = self._n_rob_points
        m = float(r[k:].min(initial=np.inf))
        if 0.0 < m < epsilon:
            f = m / epsilon
            self.kappa[self.n_rob :] /= f
            self._stab_req *= f
            r[k:] /= f
        return r

    def stability_rows_margin(self, theta) -> float:
        """Smallest |1 + L| of the stability rows at ``theta``, unscaled [-] (inf without rows).

        On the robustness grid and at the constraint points (where the
        descent tracked their minima on the fine grid).
        """
        if not self.stab_rows.size or self.box:
            return np.inf
        k = self._n_rob_points
        at_points = self.point_ratio(theta)[k:] / self.kappa[self.point_row[k:]]
        return float(min(self.dense_ratio(theta)[self.n_rob :].min(initial=np.inf), at_points.min(initial=np.inf)))

    def set_level(self, epsilon: float) -> None:
        """Scale the stability rows for level ``epsilon``: κ|1 + L| ≥ ε ⇔ |1 + L| ≥ min(stability_margin, ε)."""
        self._stab_req = min(self.stability_margin, float(epsilon))
        self.kappa[self.n_rob :] = max(1.0, float(epsilon) / self.stability_margin)

    # ------------------------------------------------ frequencies and points
    def _clear(self) -> None:
        """An empty constraint grid: no frequencies, no points."""
        self.omega_con = np.empty(0)
        self._con_sorted = np.empty(0)  # the frequencies sorted, and the column of each
        self._con_col = np.empty(0, dtype=np.int64)
        self._owned = [np.empty(0)] * self.n_models  # per model, its frequencies, sorted
        #: per constraint point, its row and its column (index into ``omega_con``), sorted by (row, column)
        self.point_row = np.empty(0, dtype=np.int64)
        self.point_col = np.empty(0, dtype=np.int64)
        #: per point, P Z_eq of its row at its frequency (box: the centre and generators, shape (1 + n_gen, n_points))
        self.point_g = np.empty((self.g_dense.shape[0] // self.n_models, 0) if self.box else 0, dtype=complex)
        self._key = np.empty(0, dtype=np.int64)
        self._point_sets = None  # box: ``point_g`` split (:func:`_split_sets`), built on first use
        self._support_memo = None  # box: (centres, result) of the last :meth:`_point_support`
        self._n_rob_points = 0
        # affine model c + B θ of Z_c on the constraint grid (CCP): it only
        # changes when the grid grows, so it is extended, never rebuilt
        self.con_model = (np.empty(0, dtype=complex), np.empty((0, self.n_p), dtype=complex))

    @staticmethod
    def _new_values(known: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """The values of ``omega`` not in the sorted ``known``, sorted and unique."""
        # membership by binary search: setdiff1d (sort and unique of the whole
        # grid) cost more than the rest of a step's bookkeeping
        k = np.minimum(np.searchsorted(known, omega), max(known.size - 1, 0))
        return np.unique(omega[known[k] != omega] if known.size else omega)

    def add_frequencies(self, omega) -> int:
        """Add frequencies [rad/s] to the constraint grid; returns how many (model, frequency) pairs were new.

        ``omega``: an array (a constraint point at each row of every model) or
        a sequence of one array per model (points at that model's rows only,
        e.g. :meth:`offending_frequencies`): each model's rows are sampled
        where its own |1 + L| has its minima, so the number of points grows
        linearly with the number of models.
        """
        if isinstance(omega, (list, tuple)):
            if len(omega) != self.n_models:
                raise ValueError(f"add_frequencies: {len(omega)} frequency arrays for {self.n_models} plant models")
            per_model = [np.asarray(w, dtype=float).ravel() for w in omega]
        else:
            per_model = [np.asarray(omega, dtype=float).ravel()] * self.n_models
        self._add_columns(per_model[0] if self.n_models == 1 else np.concatenate(per_model))
        added = 0
        for m, w in enumerate(per_model):
            new = self._new_values(self._owned[m], w)
            if new.size:
                self._owned[m] = np.sort(np.concatenate([self._owned[m], new]))
                self._add_points(m, new)
                added += new.size
        return added

    def _add_columns(self, omega: np.ndarray) -> None:
        """Append the new ones of ``omega`` to ``omega_con`` (and the affine model's rows)."""
        new = self._new_values(self._con_sorted, omega)
        if not new.size:
            return
        values = np.concatenate([self._con_sorted, new])
        cols = np.concatenate([self._con_col, self.omega_con.size + np.arange(new.size)])
        order = np.argsort(values, kind="stable")
        self._con_sorted, self._con_col = values[order], cols[order]
        self.omega_con = np.concatenate([self.omega_con, new])
        if self.structure.is_affine:
            basis = self.structure.affine_basis(1j * new)
            c0, B0 = self.con_model
            self.con_model = (np.concatenate([c0, basis.phi0]), np.vstack([B0, basis.phi.T]))

    def _add_points(self, m: int, new: np.ndarray) -> None:
        """Points at every row of model ``m`` at the frequencies ``new`` (sorted, already columns)."""
        cols = self._con_col[np.searchsorted(self._con_sorted, new)]
        g = self.g_model(m, 1j * new)
        rows = np.array([m]) if self.box else self.model_rows[m]
        p_row = np.repeat(rows, new.size)
        p_col = np.tile(cols, rows.size)
        key = (p_row << 32) + p_col
        order = np.argsort(key, kind="stable")
        pos = np.searchsorted(self._key, key[order])
        self._key = np.insert(self._key, pos, key[order])
        self.point_row = np.insert(self.point_row, pos, p_row[order])
        self.point_col = np.insert(self.point_col, pos, p_col[order])
        if self.box:
            self.point_g = np.insert(self.point_g, pos, np.tile(g, rows.size)[:, order], axis=1)
            self._point_sets = self._support_memo = None
        else:
            self.point_g = np.insert(self.point_g, pos, g.ravel()[order])
        self._n_rob_points = int(np.searchsorted(self.point_row, self.n_rob))

    def init(self, theta) -> None:
        """Every ``stride``-th robustness-grid point and the minima of |1 + L| at ``theta``."""
        self._clear()
        self.add_frequencies(self.omega_dense[:: self.stride])
        self.add_frequencies(self.offending_frequencies(theta, np.inf))

    def z_con(self, theta) -> np.ndarray:
        """Z_c on the constraint grid, shape (n_con,) or (n_sets, n_con) for 2-D ``theta``."""
        theta = np.asarray(theta, dtype=float)
        if self.structure.is_affine:
            c, B = self.con_model
            return c + linear_term(B, theta)
        return self.structure.impedance(1j * self.omega_con, theta)

    @property
    def n_points(self) -> int:
        """Number of constraint points ((row, frequency) pairs)."""
        return int(self.point_row.size)

    def point_kappa(self) -> np.ndarray:
        """κ of each point's row, shape (n_points,)."""
        return self.kappa[self.point_row]

    def point_ratio(self, theta) -> np.ndarray:
        """|Z_c + g| / |Z_c| = |1 + L| at every constraint point, shape (n_points,).

        The stability rows' points (after the ρ rows') are scaled by κ
        (:meth:`set_level`), so that every point's constraint reads ratio ≥ ε.
        """
        z = self.z_con(theta)
        zp = z[self.point_col]
        if self.box:
            return self._point_support(zp)[0] / np.abs(zp)
        r = np.abs(zp + self.point_g) / np.abs(z)[self.point_col]
        if self.stab_rows.size:
            k = self._n_rob_points
            r[k:] *= self.kappa[self.point_row[k:]]
        return r

    def active_minima(self, r: np.ndarray, level: float) -> int:
        """Runs of neighbouring frequencies, over all rows, where the point ratios ``r`` are below ``level``.

        One where a single minimum of |1 + L| holds the design (ρ smooth
        there), more at a kink of ρ (two frequencies or corners active).
        """
        low = self.dense(r, np.inf)[:, self._con_col] < level  # (rows, frequencies in increasing order)
        return int(np.count_nonzero(low[:, 0]) + np.count_nonzero(low[:, 1:] & ~low[:, :-1]))

    def dense(self, values: np.ndarray, fill: float) -> np.ndarray:
        """Per-point ``values`` as an array (n_rows, n_con) (box: (n_models, n_con)), ``fill`` where no point."""
        out = np.full((self.kappa.size if not self.box else self.n_models, self.omega_con.size), fill,
                      dtype=values.dtype)
        out[self.point_row, self.point_col] = values
        return out

    def ratio(self, theta) -> np.ndarray:
        """:meth:`point_ratio` as an array (n_rows, n_con), inf where a row has no point (no constraint)."""
        return self.dense(self.point_ratio(theta), np.inf)

    def dense_ratio(self, theta) -> np.ndarray:
        """|1 + L| on the evaluator's robustness grid, shape (n_corners, n_omega) (stability rows unscaled)."""
        theta = np.asarray(theta, dtype=float)
        if self.dense_basis is not None:
            b = self.dense_basis
            z = b.phi0 + linear_term(b.phi.T, theta)
        else:
            z = self.structure.impedance(1j * self.omega_dense, theta)
        if self.box:
            return np.stack([_set_ratio(z, *sets) for sets in self._dense_sets])
        return np.abs(1.0 + self.g_dense / z[None, :])

    def min_ratio_at(self, omega, theta) -> float:
        """Smallest |1 + L| of each model's ρ rows at its frequencies ``omega`` (one array per model) [-]."""
        out = np.inf
        for m, w in enumerate(omega):
            w = np.asarray(w, dtype=float)
            if not w.size:
                continue
            z = self.structure.impedance(1j * w, theta)
            g = self.g_model(m, 1j * w)
            r = self.box_ratio(z, g) if self.box else np.abs(1.0 + g[: self.rob.shape[0]] / z[None, :])
            out = min(out, float(r.min(initial=np.inf)))
        return out

    # --------------------------------------------------------- box worst case
    @staticmethod
    def box_ratio(z: np.ndarray, g: np.ndarray) -> np.ndarray:
        """min over the box of |Z_c + P Z_eq| / |Z_c| = min |1 + L|, shape of ``z``.

        ``g`` holds the centre and the generators of P Z_eq over the box
        (rows of :meth:`g_model`), broadcast against ``z`` along the last axes.
        """
        z = np.asarray(z, dtype=complex)
        shape = np.broadcast_shapes(z.shape, g.shape[1:])
        g = np.broadcast_to(g, (g.shape[0], *shape)).reshape(g.shape[0], -1)
        return _set_ratio(np.broadcast_to(z, shape).ravel(), *_split_sets(g)).reshape(shape)

    def box_rows(self, z: np.ndarray, g: np.ndarray) -> np.ndarray:
        """:meth:`box_ratio` of every model's block of ``g``, shape (n_models, *z.shape)."""
        return np.stack([self.box_ratio(z, b) for b in self._model_blocks_of(g)])

    def _model_blocks_of(self, g: np.ndarray) -> list:
        """Box: ``g`` (rows of :meth:`g`) cut into its models' blocks (centre and generators)."""
        k = g.shape[0] // self.n_models
        return [g[m * k : (m + 1) * k] for m in range(self.n_models)]

    def anchor_points(self, z0: np.ndarray) -> np.ndarray:
        """The values of P Z_eq whose constraints |Z_c + g| ≥ ε|Z_c| are linearised at Z_c = ``z0``, per point.

        ``z0``: Z_c(θ0) on the constraint grid, shape (n_con,).  Corners:
        each point's P Z_eq (``point_g``).  Box: per point the point g* of the
        value set G nearest −Z_c(θ0): with n0 = (z0 + g*)/|z0 + g*|,
        Re(conj(n0) g*) = min_{g ∈ G} Re(conj(n0) g) (support function), so
        the corners' tangent row Re(conj(n0)(Z_c + g*)) ≥ ε|Z_c| is
        min_{g ∈ G} |Z_c + g| ≥ … linearised: an inner approximation valid
        for every g ∈ G, exact at θ0 (the tangent of the convex distance from
        −Z_c to G).
        """
        if not self.box:
            return self.point_g
        zp = z0[self.point_col]
        # zonotope_nearest's arithmetic
        d, ur, ui = self._point_support(zp)
        return d * (ur + 1j * ui) - zp

    def _point_support(self, zp: np.ndarray) -> tuple:
        """(d, u_r, u_i) of the zonotopes Z_c + G at the points (``zp``: Z_c per point), box mode.

        The last call's result is kept: a quarter of the calls (an anchor's
        tangents after its ratios, a restoration's first check) repeat it.
        """
        if self._point_sets is None:
            self._point_sets = _split_sets(self.point_g)
        g0, gr, gi = self._point_sets
        c = zp + g0
        memo = self._support_memo
        if memo is not None and memo[0].shape == c.shape and np.array_equal(memo[0], c):
            return memo[1]
        out = _support(c, gr, gi)
        self._support_memo = (c, out)
        return out

    def anchor_g(self, z0: np.ndarray) -> np.ndarray:
        """:meth:`anchor_points` as an array (n_rows, n_con) (box: (n_models, n_con)), NaN where a row has no point."""
        return self.dense(self.anchor_points(z0), np.nan)

    def offending_frequencies(self, theta, epsilon: float) -> tuple:
        """Per model, the dense-grid frequencies near each local minimum of its |1 + L| below ``epsilon`` [rad/s].

        For each such minimum the sample, its two neighbours and the vertex of
        the parabola in ln ω (where the evaluator's refined ρ sits) are returned.
        Each corner's global minimum is always included (the evaluator
        refines ρ there); with ``epsilon = inf`` only those.  The stability
        rows are treated alike, unscaled (|1 + L| below ``epsilon``): the
        samples must follow the minima where a contact loop could cross −1
        between them, not only those near its requirement.  Returns one array
        per plant model (its rows' minima), for :meth:`add_frequencies`.
        """
        theta, epsilon = np.asarray(theta, dtype=float), float(epsilon)
        if self.n_models == 1:
            return (self._offending(theta, epsilon),)
        if self._compiled_offending:
            return tuple(self._offending(theta, epsilon, m) for m in range(self.n_models))
        y = self.dense_ratio(theta) ** 2  # once for every model's rows
        return tuple(self._offending(theta, epsilon, m, y) for m in range(self.n_models))

    @property
    def _compiled_offending(self) -> bool:
        # the corners' pass or the box's (box_offending), on an aligned fine grid of an affine structure
        return self._omega_fine is not None and self.dense_basis is not None

    def _offending(self, theta, epsilon: float, model=None, y=None) -> np.ndarray:
        """:meth:`offending_frequencies` of model ``model``'s rows (None: every row) [rad/s].

        ``y``: |1 + L|² of every row on the dense grid, when already computed (numpy path).
        """
        w = self.omega_dense
        if self._compiled_offending and self.box:
            _, basis_f = self._fine_terms()
            b, m = self.dense_basis, model or 0
            near, vertex = box_offending(theta, b.phi0, b.phi, *self._dense_sets[m], basis_f.phi0, basis_f.phi,
                                         *self._fine_box_sets()[m], self._fine_factor, float(epsilon) ** 2)
            return np.unique(np.concatenate([w[near], self._omega_fine[vertex]]))
        if self._compiled_offending:
            g_f, basis_f = self._fine_terms()
            g_d = self.g_dense
            if model is not None:
                g_d, g_f = self._model_terms()[model]
            b = self.dense_basis
            near, vertex = affine_offending(theta, b.phi0, b.phi, g_d,
                                            basis_f.phi0, basis_f.phi, g_f, self._fine_factor, float(epsilon) ** 2)
            return np.unique(np.concatenate([w[near], self._omega_fine[vertex]]))
        y = self.dense_ratio(theta) ** 2 if y is None else y
        row_id = np.arange(y.shape[0])
        if model is not None:
            row_id = np.array([model]) if self.box else self.model_rows[model]
            y = y[row_id]
        idx = np.zeros_like(y, dtype=bool) if np.isinf(epsilon) else local_minima(y, epsilon**2)
        # each corner's smallest sample always: the evaluator refines ρ around
        # it, where a dip between samples can be far deeper than the samples
        idx[np.arange(y.shape[0]), np.argmin(y, axis=1)] = True
        rows_i, cols = np.nonzero(idx)
        inner = (cols > 0) & (cols < w.size - 1)
        r, c = rows_i[inner], cols[inner]
        y0, y1, y2 = y[r, c - 1], y[r, c], y[r, c + 1]
        curv = y0 - 2 * y1 + y2
        lw = self._log_omega_dense
        h = lw[1] - lw[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.where(curv > 0, 0.5 * h * (y0 - y2) / curv, 0.0)
        near = np.concatenate([cols, _clip_index(cols - 1, w.size), _clip_index(cols + 1, w.size)])
        q = self._fine_factor
        if self._omega_fine is not None and c.size:
            # the smallest fine-grid sample within one coarse step of each
            # minimum, and its neighbours: where the evaluator's refinement
            # finds ρ, so that a design feasible on the constraint grid is
            # rarely short when verified
            wf = self._omega_fine
            J = _clip_index(c[:, None] * q + np.arange(-q, q + 1)[None, :], wf.size)
            yf = self._fine_ratio2(theta, row_id[r][:, None], J)
            j = J[np.arange(J.shape[0]), np.argmin(yf, axis=1)]
            vertex = wf[_clip_index(np.concatenate([j - 1, j, j + 1]), wf.size)]
        else:
            # quantised so that the vertices of successive iterates mostly
            # coincide and the constraint grid grows slowly
            k = np.round(np.clip(off, -h, h) * q / h).astype(int)
            vertex = np.exp(lw[c] + k * h / q)
        return np.unique(np.concatenate([w[near], vertex]))

    def fine_window(self, theta, level: float) -> tuple:
        """Per model, the fine-grid frequencies within one dense step of each minimum of its |1 + L| below ``level`` [rad/s]."""
        if self._omega_fine is None:
            return self.offending_frequencies(theta, level)
        low = local_minima(self.dense_ratio(theta), level)
        q = self._fine_factor
        out = []
        for m in range(self.n_models):
            rows = low if self.n_models == 1 else low[[m] if self.box else self.model_rows[m]]
            cols = np.unique(np.nonzero(rows)[1])
            J = _clip_index(cols[:, None] * q + np.arange(-q, q + 1)[None, :], self._omega_fine.size)
            out.append(self._omega_fine[np.unique(J)])
        return tuple(out)

    def _model_terms(self) -> list:
        """Per model, (P Z_eq of its rows on the dense grid, on the fine grid), contiguous (compiled pass)."""
        if self._model_blocks is None:
            g_f, _ = self._fine_terms()
            self._model_blocks = [(np.ascontiguousarray(self.g_dense[rows]), np.ascontiguousarray(g_f[rows]))
                                  for rows in self.model_rows]
        return self._model_blocks

    def _fine_terms(self):
        """(P Z_eq per constraint corner, affine basis or None) on the fine grid, built on first use."""
        if self._fine_cache is None:
            s = 1j * self._omega_fine
            basis = self.structure.affine_basis(s) if self.structure.is_affine else None
            self._fine_cache = (self.g(s), basis)
        return self._fine_cache

    def _fine_box_sets(self) -> list:
        """Box: per model, its sets on the fine grid split (:func:`_split_sets`), built on first use."""
        if self._fine_sets is None:
            self._fine_sets = [_split_sets(b) for b in self._model_blocks_of(self._fine_terms()[0])]
        return self._fine_sets

    def _fine_ratio2(self, theta, corner, idx) -> np.ndarray:
        """|1 + L|² at fine-grid indices ``idx`` for constraint corners ``corner`` (broadcast)."""
        g, basis = self._fine_terms()
        theta = np.asarray(theta, dtype=float)
        if basis is not None:
            # only the samples asked for (a product over the whole fine grid
            # would cost more than everything else here)
            z = basis.phi0[idx] + sum(t * basis.phi[k][idx] for k, t in enumerate(theta))
        else:
            z = self.structure.impedance(1j * self._omega_fine[idx.ravel()], theta).reshape(idx.shape)
        if self.box:
            zf = z.ravel()
            r = np.stack([_set_ratio(zf, g0[idx].ravel(), gr[:, idx].reshape(gr.shape[0], -1),
                                     gi[:, idx].reshape(gi.shape[0], -1)).reshape(idx.shape)
                          for g0, gr, gi in self._fine_box_sets()])
            if self.n_models == 1:
                return r[0] ** 2
            return r[np.broadcast_to(corner, idx.shape), np.arange(idx.shape[0])[:, None],
                     np.arange(idx.shape[1])[None, :]] ** 2
        f = 1.0 + g[corner, idx] / z
        return f.real**2 + f.imag**2
