"""``auto``: the cheapest realisation whose implemented loop stays within the tolerances.

Candidates (method, order) are tried by increasing number of states
(taps); the first that is stable in every stability scenario with
|Δρ| ≤ rho_tolerance and |ΔC| ≤ cost_tolerance is chosen.  When none is,
the best (smallest max(|Δρ|/tol_ρ, |ΔC|/tol_C) among the stable ones, else
the first) is returned with ``within = False``.
"""

from __future__ import annotations

import numpy as np

from .realise import realise
from .verify import verify

__all__ = ["candidates", "choose"]

#: Orders tried: Oustaloup N (2N + 1 states; refined 2N + 3), CFE n, GL memory in seconds.
OUSTALOUP_ORDERS = (1, 2, 3, 4, 5, 6, 8)
CFE_ORDERS = (1, 2, 3, 4, 6, 8)
GL_MEMORY_S = (1.0, 5.0, 10.0)


def candidates(alpha: float, rate_hz: float) -> list[tuple[int, str, int]]:
    """(states, method, order) to try, cheapest first."""
    if alpha == 1.0:
        out = [(1, m, 1) for m in ("euler", "tustin", "zoh", "backward_euler")]
    else:
        out = [(2 * n + 1, "oustaloup", n) for n in OUSTALOUP_ORDERS]
        if 0.0 < alpha < 1.0:
            out += [(2 * n + 3, "oustaloup_refined", n) for n in OUSTALOUP_ORDERS]
        out += [(n, "cfe", n) for n in CFE_ORDERS]
        out += [(int(round(s * rate_hz)), "grunwald", int(round(s * rate_hz))) for s in GL_MEMORY_S]
    return sorted(out, key=lambda c: c[0])


def _score(v, rho_tol: float, cost_tol: float) -> float:
    if not v.stable or not np.isfinite(v.delta_rho):
        return np.inf
    return max(abs(v.delta_rho) / rho_tol, abs(v.delta_cost) / cost_tol)


def choose(problem, structure_name: str, params, settings, band_rad_s):
    """(filter, verification, within, tried) of the cheapest acceptable realisation.

    ``tried`` lists (method, order, states, verification) of every candidate evaluated.
    """
    st = problem.structure(structure_name).structure
    alpha = st.time_domain_form(params)[0]
    T = settings.sample_time
    tried, ideal = [], None
    for states, method, order in candidates(alpha, settings.rate_hz):
        filt = realise(st, params, method, T, order, band_rad_s)
        v = verify(problem, structure_name, params, filt, settings.delay_samples, settings.hold, ideal)
        ideal = v.ideal
        tried.append((method, order, states, filt, v))
        if v.within(settings.rho_tolerance, settings.cost_tolerance):
            return filt, v, True, tried
    scores = [_score(t[4], settings.rho_tolerance, settings.cost_tolerance) for t in tried]
    best = tried[int(np.argmin(scores))] if np.isfinite(min(scores)) else tried[0]
    return best[3], best[4], False, tried
