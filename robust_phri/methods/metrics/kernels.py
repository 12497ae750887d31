"""Compiled inner loop of the metrics for structures with an affine Z_c.

One pass over the sampled contour per parameter set gives what
:class:`robust_phri.methods.metrics.DesignEvaluator` otherwise computes with numpy
temporaries (``DesignEvaluator._contour_metrics_numpy``): for every corner,
the smallest sample of |1 + L|² on the imaginary axis and where it is (for
the refinement), the signed crossings of the negative real axis (winding
number) and the chord-clearance trust test of
:func:`robust_phri.model.stability.winding_from_samples`.  Z_c and 1/Z_c are
computed once per sample and shared by all corners.  No fastmath: the
arithmetic is the numpy path's up to the order of operations, and
``tests/test_kernels.py`` checks that both agree.

numba is used because this loop, about 2×10⁹ complex operations for the
paper's grid, is an order of magnitude faster compiled and fused than as
numpy temporaries.

The box kernels (``affine_box_margin``, ``affine_box_stability``) compute
the zonotope distance in the unscaled frame (:func:`_features_d2`), on the
imaginary axis that of a rectangle in closed form (:func:`_rect_window`):
the same distance as the numpy path's candidates, with other rounding
(``tests/test_box_features.py``).

Each ``prange`` kernel is compiled twice, parallel and serial, and
:func:`by_batch` picks one per call (:data:`PARALLEL_MIN_DESIGNS`): a
parallel launch costs far more than the work of a small batch, above all
when other processes keep the cores busy.  Every design is an independent
iteration whose reductions run sequentially inside it, so both give the
same bits (``tests/test_kernel_threads.py``).
"""

from __future__ import annotations

import contextlib
import functools
import types

import numba
import numpy as np
from numba import njit, prange

__all__ = ["affine_contour_metrics", "affine_refine_minima", "affine_offending", "affine_box_margin",
           "affine_box_stability", "box_features", "margin_features", "box_generator_terms", "PARALLEL_MIN_DESIGNS", "PARALLEL_MIN_BOX_DESIGNS", "by_batch",
           "min_designs", "serial_twin", "threads_for", "zonotope_distances",
           "zonotope_support"]

#: Smallest batch (designs) for which the contour kernels run on numba's threads.
#: Below it the calling thread does the work: with two other CPU-bound
#: processes on 2 cores a parallel launch waited about 10 ms for a busy core
#: (one design: 12.6 ms against 0.6 ms serial), while a batch of this size
#: takes about 15 ms on one thread (``tests/benchmarks/bench_evaluator.py``).
PARALLEL_MIN_DESIGNS = 1024
#: The same for the box kernels: each design costs about what the contour pass
#: costs (it was 30 times that before the unscaled-frame distance), so a parallel
#: launch pays off from the same batch size (the ε-front's batches of a few
#: hundred designs waited several times their serial time on a loaded machine).
PARALLEL_MIN_BOX_DESIGNS = 1024


def by_batch(parallel_kernel=None, *, box: bool = False):
    """The compiled ``parallel_kernel`` and its serial twin behind one call, chosen by batch size.

    The first argument of the kernel is θ, shape (n, p); the parallel form
    runs when n reaches :data:`PARALLEL_MIN_DESIGNS` (``box``:
    :data:`PARALLEL_MIN_BOX_DESIGNS`) and numba has more than one thread
    (``numba.set_num_threads(1)`` and
    :func:`robust_phri.methods.epsilon.threads.one_thread` select the serial
    form for every batch).  ``.parallel`` and ``.serial`` are both kernels.
    """
    if parallel_kernel is None:
        return functools.partial(by_batch, box=box)
    f = parallel_kernel.py_func
    serial = serial_twin(parallel_kernel)

    @functools.wraps(f)
    def run(theta, *args):
        if theta.shape[0] >= min_designs(box) and numba.get_num_threads() > 1:
            return parallel_kernel(theta, *args)
        return serial(theta, *args)

    run.parallel, run.serial = parallel_kernel, serial
    return run


def serial_twin(parallel_kernel):
    """The serial form of a compiled ``parallel=True`` kernel (``prange`` runs as ``range``), compiled on first call.

    Every design is an independent iteration, so it gives the parallel form's bits.
    """
    f = parallel_kernel.py_func
    # a copy under its own name: numba's on-disk cache is keyed by the qualified
    # name and the bytecode, not by ``parallel``, so the twins would share entries
    twin = types.FunctionType(f.__code__, f.__globals__, f.__name__ + "_serial", f.__defaults__, f.__closure__)
    twin.__qualname__ = f.__qualname__ + "_serial"
    # parallel=True implies numba's numpy error model (x/0 is inf or NaN, as in the numpy path): the twin keeps it
    return njit(cache=True, fastmath=False, error_model="numpy")(twin)


def min_designs(box: bool = False) -> int:
    """The batch size from which the (box) kernels run parallel (the module's values at call time)."""
    return PARALLEL_MIN_BOX_DESIGNS if box else PARALLEL_MIN_DESIGNS


@contextlib.contextmanager
def threads_for(n_designs: int, box: bool = False):
    """numba's thread count for a batch of ``n_designs``: 1 below :func:`min_designs`, else unchanged.

    For the parallel kernels outside this module (the indentation radii of
    :mod:`robust_phri.model.lowfreq`); the count is per Python thread and
    restored on exit.
    """
    n = numba.get_num_threads()
    if n_designs >= min_designs(box) or n == 1:
        yield
        return
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(n)


@by_batch
@njit(parallel=True, cache=True, fastmath=False)
def affine_contour_metrics(theta, phi0, phi, g, n_arc, rob, stab, trust_ratio):  # pragma: no cover - compiled
    """Contour metrics of an affine structure.

    One function, not several: the pass over the samples is fused (Z_c once
    per sample, shared by every corner), which a split into calls would undo.

    Parameters
    ----------
    theta : float64 (n, p)
    phi0 : complex128 (n_path,)
    phi : complex128 (p, n_path)
    g : complex128 (n_c, n_path)
        P Z_eq per corner on the contour path.
    n_arc : int
        Number of leading path samples on the indentation arc.
    rob, stab : bool (n_c,)
        Corners used for ρ, and for stability.
    trust_ratio : float

    Returns
    -------
    ymin : float64 (n, n_c)
        Smallest sampled |1 + L|² on the imaginary axis (inf for corners not in ``rob``).
    jmin : int64 (n, n_c)
        Its index into the axis samples (path index − n_arc).
    winding : int64 (n, n_c)
        Winding number W (0 for corners not in ``stab``).
    trusted : bool (n, n_c)
    """
    n = theta.shape[0]
    p = theta.shape[1]
    n_c = g.shape[0]
    n_path = phi0.shape[0]
    ymin_out = np.full((n, n_c), np.inf)
    jmin_out = np.zeros((n, n_c), dtype=np.int64)
    winding = np.zeros((n, n_c), dtype=np.int64)
    trusted = np.ones((n, n_c), dtype=np.bool_)
    k2 = trust_ratio * trust_ratio
    active = np.empty(n_c, dtype=np.int64)
    n_act = 0
    for c in range(n_c):
        if rob[c] or stab[c]:
            active[n_act] = c
            n_act += 1
    for i in prange(n):
        # 1/Z_c once per sample, shared by every corner: conj(Z_c)/|Z_c|²
        ir = np.empty(n_path)
        ii = np.empty(n_path)
        for j in range(n_path):
            zc = phi0[j]
            for k in range(p):
                zc += theta[i, k] * phi[k, j]
            inv = 1.0 / (zc.real * zc.real + zc.imag * zc.imag)
            ir[j] = zc.real * inv
            ii[j] = -zc.imag * inv
        for a in range(n_act):
            c = active[a]
            is_stab = stab[c]
            is_rob = rob[c]
            pre = 0.0
            pim = 0.0
            ppre = 0.0
            ppim = 0.0
            pm2 = 0.0
            clp = 0.0
            w = 0
            w1 = 0
            ok = True
            ymin = np.inf
            jmin = 0
            for j in range(n_path):
                gr = g[c, j].real
                gi = g[c, j].imag
                re = 1.0 + gr * ir[j] - gi * ii[j]
                im = gr * ii[j] + gi * ir[j]
                m2 = re * re + im * im
                if is_stab:
                    if j == 0:
                        im = 0.0  # f(ε) is real: drop rounding in its imaginary part
                    else:
                        dre = re - pre
                        dim = im - pim
                        if j == 1:
                            # the first segment and its mirror, counted once each (an odd
                            # winding number when f(ε) < 0: odd unstable open-loop poles)
                            w1 = _cross(pre, pim, re, im) + _cross(re, -im, pre, pim)
                        elif (pim > 0) != (im > 0):
                            x = pre - dre * pim / dim
                            if x < 0:
                                w += 1 if pim > 0 else -1
                        d2 = dre * dre + dim * dim
                        near = m2 if m2 < pm2 else pm2
                        if d2 <= near:
                            # every chord point is within |d|/2 of an end: clearance ≥ min|f|/2
                            cl = 0.25 * near
                        else:
                            t = -(pre * dre + pim * dim) / d2
                            t = min(max(t, 0.0), 1.0)
                            cx = pre + t * dre
                            cy = pim + t * dim
                            cl = cx * cx + cy * cy
                        if not (cl > 0):
                            ok = False
                        if j > 1:
                            sre = re - 2.0 * pre + ppre
                            sim = im - 2.0 * pim + ppim
                            lim = cl if cl < clp else clp
                            if sre * sre + sim * sim > k2 * lim:
                                ok = False
                        clp = cl
                if is_rob and j >= n_arc and m2 < ymin:
                    ymin = m2
                    jmin = j - n_arc
                ppre = pre
                ppim = pim
                pre = re
                pim = im
                pm2 = m2
            if is_stab:
                winding[i, c] = 2 * w + w1
                dl = (pre - 1.0) ** 2 + pim**2
                trusted[i, c] = ok and dl < 0.25  # f settled near 1 at ω_max
            if is_rob:
                ymin_out[i, c] = ymin
                jmin_out[i, c] = jmin
    return ymin_out, jmin_out, winding, trusted


@njit(cache=True, fastmath=False)
def _cross(are, aim, bre, bim):  # pragma: no cover - compiled
    """Signed crossing (+1 counter-clockwise) of the negative real axis by a → b."""
    if (aim > 0) == (bim > 0):
        return 0
    x = are - (bre - are) * aim / (bim - aim)
    if x < 0:
        return 1 if aim > 0 else -1
    return 0


@njit(cache=True, fastmath=False)
def _mag2_at(theta, i, phi0, phi, g, c, j):  # pragma: no cover - compiled
    zc = phi0[j]
    for k in range(theta.shape[1]):
        zc += theta[i, k] * phi[k, j]
    if zc == 0:  # Z_c = 0 (e.g. m_F = b_F = 0 on a grid): |1 + L| unbounded, not a ZeroDivisionError
        return np.inf
    f = 1.0 + g[c, j] / zc
    return f.real * f.real + f.imag * f.imag


@by_batch
@njit(parallel=True, cache=True, fastmath=False)
def affine_refine_minima(theta, phi0, phi, g, center, rob, half):  # pragma: no cover - compiled
    """Smallest |1 + L|² on a fine axis grid within ±``half`` samples of each coarse minimum.

    Ternary search over the fine samples of the bracket (|1 + L| taken to be
    unimodal within one coarse step on each side), the remaining few samples
    evaluated, and a parabola through the fine minimum and its neighbours.

    Parameters
    ----------
    theta : float64 (n, p)
    phi0, phi, g : the affine basis and P Z_eq per corner on the fine axis grid
    center : int64 (n, n_c)
        Fine index of each corner's coarse minimum.
    rob : bool (n_c,)
    half : int
        Fine samples per coarse step.

    Returns
    -------
    float64 (n,)
        Minimum over the robustness corners.
    """
    n = theta.shape[0]
    n_c = g.shape[0]
    n_f = phi0.shape[0]
    out = np.full(n, np.inf)
    for i in prange(n):
        best = np.inf
        for c in range(n_c):
            if not rob[c]:
                continue
            lo = max(center[i, c] - half, 0)
            hi = min(center[i, c] + half, n_f - 1)
            while hi - lo > 2:
                m1 = lo + (hi - lo) // 3
                m2 = hi - (hi - lo) // 3
                if _mag2_at(theta, i, phi0, phi, g, c, m1) < _mag2_at(theta, i, phi0, phi, g, c, m2):
                    hi = m2
                else:
                    lo = m1
            yb = np.inf
            jb = lo
            for j in range(lo, hi + 1):
                y = _mag2_at(theta, i, phi0, phi, g, c, j)
                if y < yb:
                    yb = y
                    jb = j
            if 0 < jb < n_f - 1:
                # vertex of the parabola through the fine minimum and its neighbours
                # (fine steps are equal in ln ω); it can only lower the value
                ym = _mag2_at(theta, i, phi0, phi, g, c, jb - 1)
                yp = _mag2_at(theta, i, phi0, phi, g, c, jb + 1)
                curv = ym - 2.0 * yb + yp
                if curv > 0 and ym >= yb and yp >= yb:
                    v = yb - (ym - yp) * (ym - yp) / (8.0 * curv)
                    yb = max(v, 0.0)
            if yb < best:
                best = yb
        out[i] = best
    return out


@njit(cache=True, fastmath=False)
def affine_offending(theta, phi0, phi, g, phi0_f, phi_f, g_f, q, level2):  # pragma: no cover - compiled
    """Samples around the local minima of |1 + L|² below ``level2`` for one design (ε-solver).

    The compiled form of :meth:`robust_phri.methods.epsilon.EpsilonSolver.offending_frequencies`
    on an aligned fine grid (fine index = ``q`` · dense index): one pass
    instead of some twenty numpy calls, which dominate for the few hundred
    samples of one design (so one long fused function).

    Parameters
    ----------
    theta : float64 (p,)
        The design, in the structure's units.
    phi0 : complex128 (n,)
        Affine offset of Z_c on the n samples of the dense axis grid [N s/m].
    phi : complex128 (p, n)
        Affine basis of Z_c per parameter on that grid [N s/m per unit of
        the parameter]: Z_c = phi0 + Σ_k θ_k phi[k].
    g : complex128 (n_corners, n)
        P Z_eq per constraint corner on that grid [N s/m].
    phi0_f, phi_f, g_f : complex128 (n_f,), (p, n_f), (n_corners, n_f)
        The same on the n_f samples of the fine grid (fine index = q ·
        dense index).
    q : int
        Fine samples per dense step.
    level2 : float
        Threshold on |1 + L|² (each corner's global minimum is always
        included; ``inf``: only that).

    Returns
    -------
    dense : int64 (k,)
        Each minimum's dense index and its two neighbours (clipped).
    fine : int64 (m,)
        For each minimum not at an end of the grid, the fine index of the
        smallest fine sample within one dense step and its two neighbours.
    """
    n_c, n = g.shape
    n_f = phi0_f.shape[0]
    y = np.empty((n_c, n))
    for j in range(n):
        zc = phi0[j]
        for k in range(theta.shape[0]):
            zc += theta[k] * phi[k, j]
        for c in range(n_c):
            if zc == 0:  # Z_c = 0: |1 + L| unbounded (a ZeroDivisionError in compiled code otherwise)
                y[c, j] = np.inf
                continue
            f = 1.0 + g[c, j] / zc
            y[c, j] = f.real * f.real + f.imag * f.imag
    dense = np.empty(3 * n_c * n, dtype=np.int64)
    fine = np.empty(3 * n_c * n, dtype=np.int64)
    nd = 0
    nf = 0
    for c in range(n_c):
        jbest = 0
        for j in range(n):
            if y[c, j] < y[c, jbest]:
                jbest = j
        for j in range(n):
            # each corner's smallest sample always (the evaluator refines ρ there)
            hit = j == jbest or (not np.isinf(level2) and y[c, j] < level2 and (j == 0 or y[c, j] <= y[c, j - 1])
                                 and (j == n - 1 or y[c, j] <= y[c, j + 1]))
            if not hit:
                continue
            dense[nd] = j
            dense[nd + 1] = max(j - 1, 0)
            dense[nd + 2] = min(j + 1, n - 1)
            nd += 3
            if j == 0 or j == n - 1:
                continue
            yb = np.inf
            jb = 0
            for jj in range(j * q - q, j * q + q + 1):
                jf = min(max(jj, 0), n_f - 1)
                zc = phi0_f[jf]
                for k in range(theta.shape[0]):
                    zc += theta[k] * phi_f[k, jf]
                if zc == 0:  # Z_c = 0: |1 + L| unbounded
                    continue
                f = 1.0 + g_f[c, jf] / zc
                v = f.real * f.real + f.imag * f.imag
                if v < yb:
                    yb = v
                    jb = jf
            fine[nf] = max(jb - 1, 0)
            fine[nf + 1] = jb
            fine[nf + 2] = min(jb + 1, n_f - 1)
            nf += 3
    return dense[:nd], fine[:nf]


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _mag(x, y):  # pragma: no cover - compiled
    """|x + i y|: √(x² + y²) where the squares are safe (within an ulp of hypot), hypot elsewhere."""
    m2 = x * x + y * y
    if m2 > 1e-280 and m2 < 1e280:
        return np.sqrt(m2)
    return np.hypot(x, y)


@njit(cache=True, fastmath=False, error_model="numpy")
def _zonotope_distance_at(cr, ci, gr, gi, n_gen):  # pragma: no cover - compiled
    """:func:`robust_phri.methods.metrics.zonotope_distance` of one set: centre (cr, ci), generators gr/gi[:n_gen].

    The same candidate directions (the normals ±n_k of every generator, the
    directions of the 2^n points c ± g_1 ± … ± g_n) and the same arithmetic.
    """
    return _vertex_part(cr, ci, gr, gi, n_gen, _normal_part(cr, ci, gr, gi, n_gen))


@njit(cache=True, fastmath=False, error_model="numpy")
def _normal_part(cr, ci, gr, gi, n_gen):  # pragma: no cover - compiled
    """max(0, the candidates ±n_k of :func:`_zonotope_distance_at`): a lower bound of the distance.

    It is > 0 iff 0 is outside the set, unless all generators are parallel
    (or zero): the edge normals are the separating axes of a polygon.
    """
    best = 0.0
    for k in range(n_gen):
        norm = _mag(gr[k], gi[k])
        if not norm > 0:
            continue
        nr = -gi[k] / norm
        ni = gr[k] / norm
        v = abs(nr * cr + ni * ci)
        for m in range(n_gen):
            v = v - abs(nr * gr[m] + ni * gi[m])
        if v > best:
            best = v
    return best


@njit(cache=True, fastmath=False, error_model="numpy")
def _vertex_part(cr, ci, gr, gi, n_gen, best):  # pragma: no cover - compiled
    """max(``best``, the vertex candidates of :func:`_zonotope_distance_at`)."""
    for mask in range(1 << n_gen):
        v = _vertex_candidate(cr, ci, gr, gi, n_gen, mask)
        if v > best:
            best = v
    return best


@njit(cache=True, fastmath=False, error_model="numpy")
def _vertex_candidate(cr, ci, gr, gi, n_gen, mask):  # pragma: no cover - compiled
    """h(u) = u·c − Σ|u·g_k| for u along c + Σ ±g_k (bit k of ``mask`` set: −g_k); −inf where that point is 0.

    Every candidate is a lower bound of the distance, in the arithmetic of
    :func:`_vertex_part` (which takes their maximum).
    """
    vr = cr
    vi = ci
    for k in range(n_gen):
        if (mask >> k) & 1:
            vr = vr - gr[k]
            vi = vi - gi[k]
        else:
            vr = vr + gr[k]
            vi = vi + gi[k]
    norm = _mag(vr, vi)
    if not norm > 0:
        return -np.inf
    ur = vr / norm
    ui = vi / norm
    v = ur * cr + ui * ci
    for k in range(n_gen):
        v = v - abs(ur * gr[k] + ui * gi[k])
    return v


#: Magnitudes (of centres, generators, |Z_c|²) inside which the squared forms of
#: :func:`_feature_d2` neither overflow nor underflow; outside, the candidates'
#: form (:func:`_zonotope_distance_at`) decides.
_SAFE_BIG = 1e60
_SAFE_SMALL = 1e-60
#: Designs per block of the box kernels' parallel loops (each block allocates its scratch once).
_BLOCK = 16


def box_features(a):
    """θ-independent parts of the exact distance to the zonotopes c + Σ_k t_k a_k (any centre c), per sample.

    Parameters
    ----------
    a : complex128 (n_gen, n)
        Generators (zero-padded) at n samples.

    Returns
    -------
    vs : complex128 (2^n_gen, n)
        Σ_k ±a_k, bit k of the row set: −a_k (the vertices less the centre).
    a2inv : float64 (n_gen, n)
        1/|a_k|² (0 for a zero generator).
    sx : float64 (n_gen, n)
        Σ_m |a_k × a_m| (the half-width of the set across a_k, times |a_k|).
    regular : bool (n,)
        The set is a proper polygon (two generators not parallel) of moderate
        size: :func:`_feature_d2` applies.
    """
    a = np.asarray(a, dtype=complex)
    n_gen, n = a.shape
    vs = np.zeros((1 << n_gen, n), dtype=complex)
    for mask in range(1 << n_gen):
        for k in range(n_gen):
            vs[mask] = vs[mask] - a[k] if (mask >> k) & 1 else vs[mask] + a[k]
    mag2 = a.real**2 + a.imag**2
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a2inv = np.where(mag2 > 0, 1.0 / mag2, 0.0)
        cross = a.real[:, None] * a.imag[None, :] - a.imag[:, None] * a.real[None, :]  # a_k × a_m
        sx = np.abs(cross).sum(axis=1)
        mag = np.sqrt(mag2)
        apart = np.abs(cross) > 1e-9 * mag[:, None] * mag[None, :]  # a_k and a_m not parallel
        proper = apart.any(axis=(0, 1)) if n_gen > 1 else np.zeros(n, dtype=bool)
        sized = np.all((mag2 == 0) | ((mag > _SAFE_SMALL) & (mag < _SAFE_BIG)), axis=0)
    regular = proper & sized & np.isfinite(vs).all(axis=0)
    return vs, a2inv, np.ascontiguousarray(sx), regular


def margin_features(a):
    """:func:`box_features` of the box margin's generators ``a`` (n_gen, n), then their rectangle form.

    On the imaginary axis each generator of P Z_eq is P times a real
    (Δb/2) or an imaginary (s Δm/2, Δk/(2s)) number: every one is parallel
    or perpendicular to u = P/|P|, and the set is the rectangle c + [−w₁, w₁] u
    + [−w₂, w₂] i u.  Returns ``(*box_features(a), ur, ui, w1, w2, rect)``:
    u as the direction of the largest generator, the half-widths Σ|a_k·u|
    and Σ|a_k × u|, and where the generators are within 1e-13 (of Σ|a_k|)
    of that form and of moderate size (:func:`_rect_window`).
    """
    a = np.asarray(a, dtype=complex)
    feat = box_features(a)
    n = a.shape[1]
    mag = np.abs(a)
    big = a[np.argmax(mag, axis=0), np.arange(n)] if a.shape[0] else np.zeros(n, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = big / np.abs(big)
        along = a.real * u.real + a.imag * u.imag
        across = a.imag * u.real - a.real * u.imag
        w1 = np.abs(along).sum(axis=0)
        w2 = np.abs(across).sum(axis=0)
        off = np.minimum(np.abs(along), np.abs(across)).sum(axis=0)
        total = mag.sum(axis=0)
        rect = (off <= 1e-13 * total) & (total > _SAFE_SMALL) & (total < _SAFE_BIG) & np.isfinite(u)
    u = np.where(rect, u, 1.0)
    return (*feat, np.ascontiguousarray(u.real), np.ascontiguousarray(u.imag), w1, w2, rect)


def _features_kernel(n_gen):
    """The compiled :func:`_features_d2` for ``n_gen`` generators.

    ``n_gen`` is a constant of each compiled form, so that the loops over
    the generators and vertices unroll inside the one loop over the samples
    (branch-free, it runs as vector instructions); with a run-time count the
    same loop is about three times slower.
    """
    n_vert = 1 << n_gen

    @njit(cache=True, fastmath=False, error_model="numpy")
    def features_d2(cr, ci, lo, a, vs, a2inv, sx, d2, outside):  # pragma: no cover - compiled
        for t in range(cr.shape[0]):
            j = lo + t
            x = cr[t]
            y = ci[t]
            out = False
            for k in range(n_gen):
                g = a[k, j]
                sep = abs(g.real * y - g.imag * x) - sx[k, j]
                out |= (sep > 0) & (a2inv[k, j] > 0)
            best = np.inf
            for mask in range(n_vert):
                v = vs[mask, j]
                vr = x + v.real
                vi = y + v.imag
                best = min(best, vr * vr + vi * vi)
                for k in range(n_gen):
                    if (mask >> k) & 1:
                        continue
                    # the segment v − τ a_k, τ ∈ [0, 2]: its foot at τ = v·a_k/|a_k|²
                    g = a[k, j]
                    w = a2inv[k, j]
                    dot = vr * g.real + vi * g.imag
                    cross = g.real * vi - g.imag * vr
                    best = min(best, cross * cross * w if (dot > 0) & (dot * w < 2.0) else np.inf)
            d2[t] = best if out else 0.0
            outside[t] = out

    return features_d2


_features_g0, _features_g1, _features_g2, _features_g3 = (_features_kernel(n) for n in range(4))
#: Below this fraction of |c|₁ + w₁ + w₂ a rectangle's distance is left to the general form (cancellation).
_RECT_NEAR = 1e-3


@njit(cache=True, fastmath=False, error_model="numpy")
def _features_d2(cr, ci, lo, a, vs, a2inv, sx, d2, outside):  # pragma: no cover - compiled
    """Squared distances from 0 to the zonotopes (cr + i ci)[t] + Σ_k s_k a_k[:, lo + t], |s_k| ≤ 1, into ``d2``.

    At regular samples (:func:`box_features`): 0 lies in a convex polygon
    iff no edge normal separates it (the normals of a zonotope's edges are
    those of its generators; ``outside``); outside, the nearest point lies
    on an edge, so the distance is the least over the vertices c + Σ ±a_k
    and over the segments between them along one a_k whose foot of the
    perpendicular from 0 falls inside (segments inside the set are farther
    than its boundary, so need not be told apart); inside, 0.  The box has
    three parameters: up to three generators (:func:`_features_kernel`).
    """
    n_gen = a.shape[0]
    if n_gen == 2:
        _features_g2(cr, ci, lo, a, vs, a2inv, sx, d2, outside)
    elif n_gen == 3:
        _features_g3(cr, ci, lo, a, vs, a2inv, sx, d2, outside)
    elif n_gen == 1:
        _features_g1(cr, ci, lo, a, vs, a2inv, sx, d2, outside)
    else:
        _features_g0(cr, ci, lo, a, vs, a2inv, sx, d2, outside)


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _zc_parts(theta, i, phi0, phi, lo, cr, ci):  # pragma: no cover - compiled
    """Z_c of design i at samples lo … lo + n − 1 (n = cr.size) into (cr, ci), its parameters outermost: vector loops."""
    for t in range(cr.shape[0]):
        cr[t] = phi0[lo + t].real
        ci[t] = phi0[lo + t].imag
    for k in range(theta.shape[1]):
        th = theta[i, k]
        for t in range(cr.shape[0]):
            cr[t] += th * phi[k, lo + t].real
            ci[t] += th * phi[k, lo + t].imag


@njit(cache=True, fastmath=False, error_model="numpy")
def _rect_window(theta, i, phi0, phi, a0, feat, lo, hi, d, work):  # pragma: no cover - compiled
    """The box margin's distances d[t] of :func:`_zonotope_window` where every sample's set is a rectangle; False: not applied.

    The set c + Σ s_k a_k, c = Z_c + a0, is the rectangle of
    :func:`margin_features` (on the imaginary axis, to rounding), whose
    distance from 0 is √(max(|c·u| − w₁, 0)² + max(|c × u| − w₂, 0)²):
    about a sixth of the work of the general zonotope's vertices and
    edges, the same distance to about 1e-16 of |c| + Σ|a_k| (hence within
    about 1e-13 of it where it exceeds :data:`_RECT_NEAR` (|c|₁ + w₁ + w₂),
    :func:`_rect_near`).  Only when every sample is a rectangle of moderate
    size (False otherwise: the caller takes the general form).
    """
    ur, ui, w1, w2, rect = feat[4], feat[5], feat[6], feat[7], feat[8]
    fw = work[0]
    n = hi - lo
    cr = fw[0, :n]
    ci = fw[1, :n]
    _zc_parts(theta, i, phi0, phi, lo, cr, ci)
    bad = False  # a Boolean reduction: it vectorises without fastmath
    for t in range(n):
        j = lo + t
        m2 = cr[t] * cr[t] + ci[t] * ci[t]
        x = cr[t] + a0[j].real
        y = ci[t] + a0[j].imag
        e1 = max(abs(x * ur[j] + y * ui[j]) - w1[j], 0.0)
        e2 = max(abs(y * ur[j] - x * ui[j]) - w2[j], 0.0)
        d[t] = np.sqrt(e1 * e1 + e2 * e2) / np.sqrt(m2)
        ok = (rect[j] & (m2 > _SAFE_SMALL * _SAFE_SMALL) & (m2 < _SAFE_BIG * _SAFE_BIG) & (abs(x) < _SAFE_BIG)
              & (abs(y) < _SAFE_BIG))
        bad |= not ok
    return not bad


@njit(cache=True, fastmath=False, error_model="numpy")
def _rect_near(theta, i, phi0, phi, a0, feat, j):  # pragma: no cover - compiled
    """The rectangle's distance at sample j is below :data:`_RECT_NEAR` (|c|₁ + w₁ + w₂) (or in the set): cancellation.

    There both forms lose digits, so the box margin takes the general form
    where its minimum is near the set (:func:`affine_box_margin`).
    """
    ur, ui, w1, w2 = feat[4], feat[5], feat[6], feat[7]
    zc = phi0[j]
    for k in range(theta.shape[1]):
        zc += theta[i, k] * phi[k, j]
    x = zc.real + a0[j].real
    y = zc.imag + a0[j].imag
    e1 = max(abs(x * ur[j] + y * ui[j]) - w1[j], 0.0)
    e2 = max(abs(y * ur[j] - x * ui[j]) - w2[j], 0.0)
    scale = abs(x) + abs(y) + w1[j] + w2[j]
    return not e1 * e1 + e2 * e2 > _RECT_NEAR * _RECT_NEAR * scale * scale


@njit(cache=True, fastmath=False, error_model="numpy")
def _zonotope_window(theta, i, phi0, phi, a0, a, feat, lo, hi, d, work):  # pragma: no cover - compiled
    """The box margin's distances d[t] = dist(0, Z_c + a0 + Σ s_k a_k)/|Z_c| at samples lo + t < hi (inf where Z_c = 0).

    The set of 1 + L over the box is (Z_c + a0 + Σ s_k a_k)/Z_c, so its
    distance from 0 is that of the unscaled set, whose generators are
    θ-independent (:func:`box_features`), over |Z_c|.  Where the squares
    are not safe (:data:`_SAFE_BIG`), the candidates' form of the scaled set
    (:func:`_box_distance_at`).  ``work``: scratch (float64 (5, n), bool (n,), float64 (n_gen,) twice).
    """
    vs, a2inv, sx, regular = feat[0], feat[1], feat[2], feat[3]
    fw, outside, gr, gi = work
    n = hi - lo
    cr = fw[0, :n]
    ci = fw[1, :n]
    m2 = fw[2, :n]
    d2 = fw[3, :n]
    bad = fw[4, :n]
    _zc_parts(theta, i, phi0, phi, lo, cr, ci)
    for t in range(n):
        m2[t] = cr[t] * cr[t] + ci[t] * ci[t]
        cr[t] += a0[lo + t].real
        ci[t] += a0[lo + t].imag
    _features_d2(cr, ci, lo, a, vs, a2inv, sx, d2, outside[:n])
    any_bad = False  # a Boolean reduction, not a float sum: without fastmath only the former vectorises
    for t in range(n):
        d[t] = np.sqrt(d2[t]) / np.sqrt(m2[t])
        safe = (regular[lo + t] & (m2[t] > _SAFE_SMALL * _SAFE_SMALL) & (m2[t] < _SAFE_BIG * _SAFE_BIG)
                & (abs(cr[t]) < _SAFE_BIG) & (abs(ci[t]) < _SAFE_BIG) & ((d2[t] >= 1e-240) | ~outside[t]))
        bad[t] = 0.0 if safe else 1.0
        any_bad |= not safe
    for t in range(n if any_bad else 0):
        if bad[t] == 0.0:
            continue
        zc = phi0[lo + t]
        for k in range(theta.shape[1]):
            zc += theta[i, k] * phi[k, lo + t]
        # Z_c = 0 (e.g. m_F = b_F = 0 on a grid): |1 + L| unbounded
        d[t] = np.inf if zc == 0 else _box_distance_at(a0, a, lo + t, zc, gr, gi)


@njit(cache=True, fastmath=False, error_model="numpy")
def _window_min(theta, i, phi0, phi, a0, a, feat, lo, hi, d, work):  # pragma: no cover - compiled
    """(min, first argmin) of the box margin's distances at samples lo … hi − 1 (inf, lo if none is below inf).

    By the rectangle's form where it applies and its minimum is not near
    the set (:func:`_rect_near`), else by the general zonotope's.
    """
    if _rect_window(theta, i, phi0, phi, a0, feat, lo, hi, d, work):
        best, jb = _first_min(d, hi - lo)
        if not _rect_near(theta, i, phi0, phi, a0, feat, lo + jb):
            return best, lo + jb
    _zonotope_window(theta, i, phi0, phi, a0, a, feat, lo, hi, d, work)
    best, jb = _first_min(d, hi - lo)
    return best, lo + jb


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _first_min(d, n):  # pragma: no cover - compiled
    """(min, first argmin) of d[:n] ((inf, 0) if none is below inf)."""
    best = np.inf
    jb = 0
    for t in range(n):
        if d[t] < best:
            best = d[t]
            jb = t
    return best, jb


@njit(cache=True, fastmath=False, error_model="numpy")
def _box_distance_at(a0, a, j, zc, gr, gi):  # pragma: no cover - compiled
    """The zonotope distance at sample j in the scaled frame (centre 1 + a0/Z_c, generators a_k/Z_c), by the candidates."""
    inv = 1.0 / zc
    c = 1.0 + a0[j] * inv
    n_gen = a.shape[0]
    for k in range(n_gen):
        g = a[k, j] * inv
        gr[k] = g.real
        gi[k] = g.imag
    return _zonotope_distance_at(c.real, c.imag, gr, gi, n_gen)


@by_batch(box=True)
@njit(parallel=True, cache=True, fastmath=False)
def affine_box_margin(theta, phi0, phi, a0, a, feat, phi0f, phif, a0f, af, featf, r):  # pragma: no cover - compiled
    """Exact min over ω and over the robustness box of |1 + L(jω)| for an affine structure.

    As ``DesignEvaluator._box_margin``: the zonotope distance on the axis
    grid, then on the grid ``r`` times denser within ±r fine samples of the
    sampled minimum (the first, on ties; no parabola: the distance is only
    piecewise smooth), each distance that of the unscaled set
    (:func:`_window_min`) at every sample.

    Parameters
    ----------
    theta : float64 (n, p)
    phi0, phi : complex128 (n_axis,), (p, n_axis)
        Affine basis of Z_c on the axis grid.
    a0, a : complex128 (n_axis,), (n_gen, n_axis)
        Centre and generators of P Z_eq over the box (``box_terms``) [N s/m].
    feat : tuple
        :func:`margin_features` of ``a`` (computed once by the caller).
    phi0f, phif, a0f, af, featf
        The same on the fine axis grid.
    r : int
        Fine samples per coarse step.

    Returns
    -------
    float64 (n,)
    """
    n = theta.shape[0]
    n_axis = phi0.shape[0]
    n_f = phi0f.shape[0]
    m = max(n_axis, 2 * r + 1, 1)
    out = np.empty(n)
    for blk in prange((n + _BLOCK - 1) // _BLOCK):
        # scratch once per block of designs (an allocation costs about a tenth of a design)
        work = (np.empty((5, m)), np.empty(m, dtype=np.bool_), np.empty(max(a.shape[0], 1)), np.empty(max(a.shape[0], 1)))
        d = np.empty(m)
        for i in range(blk * _BLOCK, min(blk * _BLOCK + _BLOCK, n)):
            best, jb = _window_min(theta, i, phi0, phi, a0, a, feat, 0, n_axis, d, work)
            # the fine window of ±r samples around the coarse minimum
            lo = max(jb * r - r, 0)
            hi = min(jb * r + r, n_f - 1) + 1
            fine, _ = _window_min(theta, i, phi0f, phif, a0f, af, featf, lo, hi, d, work)
            out[i] = min(best, fine)
    return out


def box_generator_terms(gz):
    """θ-independent parts of the zero exclusion's polynomial plane, per box: Σ|g_k|, Σ|Δg_k|, Σ|Δ²g_k|, features.

    Parameters
    ----------
    gz : complex128 (n_box, n_gen, n_path)
        Half-width generators per box, zero-padded [N/m].

    Returns
    -------
    spread, move, sec : float64 (n_box, n_path), (n_box, n_path − 1), (n_box, n_path)
        The sums over generators of |g_k(s_j)|, of |g_k(s_{j+1}) − g_k(s_j)|
        and (at inner samples, 0 at the ends) of the second differences.
    features : tuple
        :func:`margin_features` of each box's generators, stacked (a leading box
        axis), then per box the first sample from which every set is a
        rectangle (int64 (n_box,), n_path if none) and the squared distance
        (:data:`_RECT_NEAR` (w₁ + w₂))² below which the zero exclusion takes
        the general form (n_box, n_path).
    """
    n_box, _, n_path = gz.shape
    spread = np.abs(gz).sum(axis=1)
    move = np.abs(np.diff(gz, axis=-1)).sum(axis=1) if n_path > 1 else np.zeros((n_box, 0))
    sec = np.zeros((n_box, n_path))
    if n_path > 2:
        sec[:, 1:-1] = np.abs(np.diff(gz, 2, axis=-1)).sum(axis=1)
    per_box = [margin_features(g) for g in gz]
    features = tuple(np.ascontiguousarray(np.array([f[q] for f in per_box])) for q in range(9))
    # per box the first sample from which every set is a rectangle (the imaginary axis; n_path: none)
    tail = np.flip(np.logical_and.accumulate(np.flip(features[8], axis=1), axis=1), axis=1)
    first = np.where(tail.any(axis=1), n_path - tail.sum(axis=1), n_path).astype(np.int64)
    # below this squared distance a rectangle's is left to the general form (_RECT_NEAR of w₁ + w₂)
    near2 = (_RECT_NEAR * (features[6] + features[7])) ** 2
    return spread, move, sec, (*features, first, near2)


@by_batch(box=True)
@njit(parallel=True, cache=True, fastmath=False)
def affine_box_stability(theta, phi0, phi, sp, z0, gz, spread, gmove, gsec, features, n_arc, trust_ratio):  # pragma: no cover - compiled
    """Sampled zero exclusion of 1 + L over boxes along the contour, for an affine structure.

    ``BoxWorstCase._box_stability`` on one path (all boxes): per box the
    value sets in the polynomial plane, s Z_c/P + (m s² + b s + k), and in
    the f-plane (the same divided by s Z_c/P); an interval between samples
    is proved free of 0 in either plane as in :func:`~robust_phri.methods.metrics.worst_case.zero_exclusion`.
    The polynomial plane's distances at every sample (:func:`_features_d2`,
    its generators are θ-independent; on the imaginary axis the rectangle's
    closed form of :func:`_rect_window`) and its test of every interval run as
    vector loops; the f-plane set is computed only where that test fails
    (and at the end of the path), and a box is abandoned at its first
    interval that fails in both planes.  One fused pass per design and box,
    hence its length.

    Parameters
    ----------
    theta : float64 (n, p)
    phi0, phi : complex128 (n_path,), (p, n_path)
        Affine basis of Z_c on the path.
    sp : complex128 (n_path,)
        s / P on the path [1/s].
    z0 : complex128 (n_box, n_path)
        m̄ s² + b̄ s + k̄ per box [N/m].
    gz : complex128 (n_box, n_gen, n_path)
        Half-width generators per box, zero-padded [N/m].
    spread, gmove, gsec, features
        :func:`box_generator_terms` of ``gz``.
    n_arc : int
        Index of the path sample j ε.
    trust_ratio : float

    Returns
    -------
    hit, ok : bool (n,)
        0 in a sampled value set; 0 proved outside every value set (and
        every member settled near 1 + L = 1 at the end of the path).
    """
    vsz, a2z, sxz, regz = features[0], features[1], features[2], features[3]
    urz, uiz, w1z, w2z, rfirst, near2 = features[4], features[5], features[6], features[7], features[9], features[10]
    n = theta.shape[0]
    n_path = phi0.shape[0]
    n_box = z0.shape[0]
    n_gen = gz.shape[1]
    p = theta.shape[1]
    hit = np.zeros(n, dtype=np.bool_)
    ok = np.zeros(n, dtype=np.bool_)
    for blk in prange((n + _BLOCK - 1) // _BLOCK):
        # scratch once per block of designs (an allocation costs about a tenth of a design)
        wr = np.empty(n_path)
        wi = np.empty(n_path)
        czr = np.empty(n_path)
        czi = np.empty(n_path)
        cfr = np.empty(n_path)
        cfi = np.empty(n_path)
        gfr = np.empty((n_gen, n_path))
        gfi = np.empty((n_gen, n_path))
        d2 = np.empty(n_path)
        dz = np.empty(n_path)
        outside = np.empty(n_path, dtype=np.bool_)
        safe_z = np.empty(n_path, dtype=np.bool_)
        proved = np.empty(max(n_path - 1, 0), dtype=np.bool_)
        ainv = np.empty(n_path)
        secz = np.empty(n_path)
        fsec = np.empty(n_path)
        gtr = np.empty(max(n_gen, 1))
        gti = np.empty(max(n_gen, 1))
        rect_at = np.empty(n_path, dtype=np.bool_)
        for i in range(blk * _BLOCK, min(blk * _BLOCK + _BLOCK, n)):
            # w = s Z_c/P, the parameters outermost: vector loops over the samples
            for j in range(n_path):
                czr[j] = phi0[j].real
                czi[j] = phi0[j].imag
            for k in range(p):
                th = theta[i, k]
                for j in range(n_path):
                    czr[j] += th * phi[k, j].real
                    czi[j] += th * phi[k, j].imag
            for j in range(n_path):
                wr[j] = czr[j] * sp[j].real - czi[j] * sp[j].imag
                wi[j] = czr[j] * sp[j].imag + czi[j] * sp[j].real
            h_all = False
            ok_all = True
            for b in range(n_box):
                g = gz[b]
                for j in range(n_path):
                    czr[j] = wr[j] + z0[b, j].real
                    czi[j] = wi[j] + z0[b, j].imag
                # the general zonotope's vertices and edges up to the axis, there the rectangle
                # (as the box margin's _rect_window: s² Δm/2 and Δk/2 real, s Δb/2 imaginary)
                r0 = rfirst[b]
                _features_d2(czr[:r0], czi[:r0], 0, g, vsz[b], a2z[b], sxz[b], d2[:r0], outside[:r0])
                any_near = False
                for j in range(r0, n_path):
                    x = czr[j]
                    y = czi[j]
                    e1 = max(abs(x * urz[b, j] + y * uiz[b, j]) - w1z[b, j], 0.0)
                    e2 = max(abs(y * urz[b, j] - x * uiz[b, j]) - w2z[b, j], 0.0)
                    d2[j] = e1 * e1 + e2 * e2
                    outside[j] = (e1 > 0) | (e2 > 0)
                    # near (or in) the set the distance loses digits to cancellation (|c| is then about w₁ + w₂)
                    close = not d2[j] > near2[b, j]
                    rect_at[j] = not close
                    any_near |= close
                for j in range(r0, n_path if any_near else r0):
                    if not rect_at[j]:
                        # near (or in) the set: the general form at that sample (its bits; the hits its)
                        _features_d2(czr[j:j + 1], czi[j:j + 1], j, g, vsz[b], a2z[b], sxz[b], d2[j:j + 1],
                                     outside[j:j + 1])
                any_bad = False
                for j in range(n_path):
                    dz[j] = np.sqrt(d2[j])
                    safe = ((regz[b, j] | ((j >= r0) and rect_at[j])) & (abs(czr[j]) < _SAFE_BIG)
                            & (abs(czi[j]) < _SAFE_BIG) & ((d2[j] >= 1e-240) | ~outside[j]))
                    safe_z[j] = safe
                    any_bad |= not safe
                for j in range(n_path if any_bad else 0):
                    if not safe_z[j]:
                        # the candidates' form where the squares are not safe (and at s = ε, where all are real)
                        for k in range(n_gen):
                            gtr[k] = g[k, j].real
                            gti[k] = g[k, j].imag
                        dz[j] = _zonotope_distance_at(czr[j], czi[j], gtr, gti, n_gen)
                h_b = False
                for j in range(n_path):
                    h_b |= dz[j] <= 0
                h_all = h_all or h_b
                if h_all:
                    break  # decided: some member of a box has a closed-loop pole on the contour
                if not ok_all:
                    continue  # only a hit in a later box can change the verdict
                ok_b = n_path != 2  # two samples: an interval without second differences
                if ok_b and n_path > 2:
                    any_bad = False
                    for j in range(1, n_path - 1):
                        dr = czr[j + 1] - 2.0 * czr[j] + czr[j - 1]
                        di = czi[j + 1] - 2.0 * czi[j] + czi[j - 1]
                        m2 = dr * dr + di * di
                        secz[j] = np.sqrt(m2) + gsec[b, j]
                        any_bad |= ((m2 < 1e-280) | (m2 > 1e280)) & (m2 != 0)  # NaN: as hypot, NaN
                    for j in range(1, n_path - 1 if any_bad else 1):
                        secz[j] = _mag(czr[j + 1] - 2.0 * czr[j] + czr[j - 1],
                                       czi[j + 1] - 2.0 * czi[j] + czi[j - 1]) + gsec[b, j]
                    secz[0] = secz[1]
                    secz[n_path - 1] = secz[n_path - 2]
                    secz[n_arc] = min(secz[n_arc - 1], secz[n_arc + 1])
                jf = n_path - 1  # the first interval the polynomial plane leaves unproved (none: n_path − 1)
                if ok_b:
                    for j in range(n_path - 1):
                        # the polynomial plane's test (it decides nearly every interval) as a vector loop;
                        # where |Δc|² is not safe the scalar loop below repeats it with hypot
                        dr = czr[j + 1] - czr[j]
                        di = czi[j + 1] - czi[j]
                        m2 = dr * dr + di * di
                        move = np.sqrt(m2) + gmove[b, j]
                        proved[j] = ((0.5 * (dz[j] + dz[j + 1] - move) > trust_ratio * max(secz[j], secz[j + 1]))
                                     & (m2 > 1e-280) & (m2 < 1e280))
                    for j in range(n_path - 1):
                        if not proved[j]:
                            proved[j] = (0.5 * (dz[j] + dz[j + 1] - _mag(czr[j + 1] - czr[j], czi[j + 1] - czi[j])
                                                - gmove[b, j]) > trust_ratio * max(secz[j], secz[j + 1]))
                            if not proved[j]:
                                jf = j
                                break
                # the f-plane set from j_f − 2 on (its test reads the samples j − 1 … j + 2 and, next to the
                # kink at j ε, j ε ± 2) and at the end of the path; inline: a call with array arguments
                # costs more than a sample
                for q in range(max(jf - 2, 0), n_path):
                    m2 = wr[q] * wr[q] + wi[q] * wi[q]
                    if m2 > 1e-280 and m2 < 1e280:
                        ir = wr[q] / m2
                        ii = -wi[q] / m2
                    else:
                        inv = 1.0 / complex(wr[q], wi[q])
                        ir = inv.real
                        ii = inv.imag
                    cfr[q] = czr[q] * ir - czi[q] * ii
                    cfi[q] = czr[q] * ii + czi[q] * ir
                    for k in range(n_gen):
                        gr = g[k, q].real
                        gi = g[k, q].imag
                        gfr[k, q] = gr * ir - gi * ii
                        gfi[k, q] = gr * ii + gi * ir
                    ainv[q] = _mag(ir, ii)
                if n_path > 0:
                    # beyond ω_max every member must have settled near 1 + L = 1
                    j = n_path - 1
                    st = _mag(cfr[j] - 1.0, cfi[j])
                    for k in range(n_gen):
                        st += _mag(gfr[k, j], gfi[k, j])
                    ok_b = ok_b and st < 0.5
                if ok_b and jf < n_path - 1:
                    for q in range(max(jf - 1, 1), n_path - 1):
                        v = _mag(cfr[q + 1] - 2.0 * cfr[q] + cfr[q - 1], cfi[q + 1] - 2.0 * cfi[q] + cfi[q - 1])
                        for k in range(n_gen):
                            v += _mag(gfr[k, q + 1] - 2.0 * gfr[k, q] + gfr[k, q - 1],
                                      gfi[k, q + 1] - 2.0 * gfi[k, q] + gfi[k, q - 1])
                        fsec[q] = v
                    for j in range(jf, n_path - 1):
                        if proved[j] or (j > jf and 0.5 * (dz[j] + dz[j + 1] - _mag(czr[j + 1] - czr[j], czi[j + 1] - czi[j])
                                                           - gmove[b, j]) > trust_ratio * max(secz[j], secz[j + 1])):
                            continue
                        move = _mag(cfr[j + 1] - cfr[j], cfi[j + 1] - cfi[j])
                        for k in range(n_gen):
                            move += _mag(gfr[k, j + 1] - gfr[k, j], gfi[k, j + 1] - gfi[k, j])
                        allow = 0.0
                        for q in (j, j + 1):
                            # ends and the arc's kink as in worst_case.zero_exclusion
                            if q == n_arc:
                                f = min(fsec[min(max(n_arc - 1, 1), n_path - 2)], fsec[min(max(n_arc + 1, 1), n_path - 2)])
                            else:
                                f = fsec[min(max(q, 1), n_path - 2)]
                            allow = max(allow, f)
                        if not 0.5 * (dz[j] * ainv[j] + dz[j + 1] * ainv[j + 1] - move) > trust_ratio * allow:
                            ok_b = False
                            break
                ok_all = ok_all and ok_b
            hit[i] = h_all
            ok[i] = ok_all and not h_all
    return hit, ok


@njit(cache=True, fastmath=False)
def zonotope_distances(cr, ci, gr, gi):  # pragma: no cover - compiled
    """The distances of :func:`zonotope_support` alone."""
    return zonotope_support(cr, ci, gr, gi)[0]


@njit(cache=True, fastmath=False)
def zonotope_support(cr, ci, gr, gi):  # pragma: no cover - compiled
    """:func:`robust_phri.methods.metrics.zonotope_distance` of many sets, in numpy's order of operations.

    The candidates of :func:`~robust_phri.methods.metrics.worst_case.zonotope_distance`
    (the generators' normals, then the 2^n sign patterns with the first
    generator's sign slowest, as ``itertools.product``) with the same
    arithmetic: each vertex is c + (0 + s_1 g_1 + … + s_n g_n), summed from
    the left as Python's ``sum`` does; the maximum of the candidates does not
    depend on their order.  Hence the same bits as the numpy form
    (``tests/test_kernel_threads.py``), without its temporaries.

    Parameters
    ----------
    cr, ci : float64 (N,)
        Real and imaginary parts of the centres [-].
    gr, gi : float64 (n_gen, N)
        Of the generators [-].

    Returns
    -------
    d, ur, ui : float64 (N,)
        The distance and its maximising unit direction (0 where d = 0), as
        ``_zonotope_support`` with ``direction``.
    """
    n_gen, n = gr.shape
    out = np.empty(n)
    out_r = np.zeros(n)
    out_i = np.zeros(n)
    for i in range(n):
        best = 0.0
        br = 0.0
        bi = 0.0
        for k in range(n_gen):
            norm = _mag(gr[k, i], gi[k, i])
            if not norm > 0:
                continue
            nr = -gi[k, i] / norm
            ni = gr[k, i] / norm
            dot = nr * cr[i] + ni * ci[i]
            v = abs(dot)
            for m in range(n_gen):
                v = v - abs(nr * gr[m, i] + ni * gi[m, i])
            if v > best:
                best = v
                sgn = -1.0 if dot < 0 else 1.0
                br = sgn * nr
                bi = sgn * ni
        for mask in range(1 << n_gen):
            tr = 0.0
            ti = 0.0
            for k in range(n_gen):
                # bit (n_gen − 1 − k) set: sign −1 for generator k (product order)
                sgn = -1.0 if (mask >> (n_gen - 1 - k)) & 1 else 1.0
                tr = tr + sgn * gr[k, i]
                ti = ti + sgn * gi[k, i]
            vr = cr[i] + tr
            vi = ci[i] + ti
            norm = _mag(vr, vi)
            if not norm > 0:
                continue
            ur = vr / norm
            ui = vi / norm
            v = ur * cr[i] + ui * ci[i]
            for k in range(n_gen):
                v = v - abs(ur * gr[k, i] + ui * gi[k, i])
            if v > best:
                best = v
                br = ur
                bi = ui
        out[i] = best
        out_r[i] = br
        out_i[i] = bi
    return out, out_r, out_i
