"""From a design (structure, parameters) to a discrete filter by a named method and order."""

from __future__ import annotations

import math

import numpy as np

from .cfe import cfe_filter
from .filters import DiscreteFilter
from .grunwald import grunwald_filter
from .integer import INTEGER_METHODS, integer_filter
from .oustaloup import oustaloup_filter

__all__ = ["FRACTIONAL_METHODS", "DEFAULT_ORDERS", "realise"]

FRACTIONAL_METHODS = ("oustaloup", "oustaloup_refined", "grunwald", "cfe", "cfe_al_alaoui")
#: Order when none is given: Oustaloup N, GL memory L [taps], CFE n.
DEFAULT_ORDERS = {"oustaloup": 4, "oustaloup_refined": 4, "grunwald": 1250, "cfe": 5, "cfe_al_alaoui": 5}


def realise(structure, params, method: str, sample_time: float, order: int | None = None,
            band_rad_s: tuple[float, float] | None = None) -> DiscreteFilter:
    """The discrete filter of ``structure`` at ``params`` by ``method``.

    Parameters
    ----------
    structure : Structure
        Needs a time-domain form Z_c = m_F s^α + b_F (+ k_F/s).
    params : mapping of str to float
    method : str
        Integer order (α = 1): ``zoh``, ``tustin``, ``backward_euler``,
        ``euler``; any α: ``oustaloup``, ``grunwald`` (α = 1 with L = 1 is
        backward Euler); 0 < α < 1: ``oustaloup_refined``, ``cfe`` (Tustin),
        ``cfe_al_alaoui``.
    sample_time : float
        T [s].
    order : int, optional
        (Refined) Oustaloup N, GL memory L, CFE n (default :data:`DEFAULT_ORDERS`).
    band_rad_s : (float, float), optional
        Band of Oustaloup [rad/s] (required for it).

    Raises
    ------
    ValueError
        One line naming the field and value.
    """
    if not (isinstance(sample_time, (int, float)) and math.isfinite(sample_time) and sample_time > 0):
        raise ValueError(f"rate_hz: must be a finite number > 0 (got sample time {sample_time!r})")
    alpha, m_F, b_F, k_F = structure.time_domain_form(params)
    if not all(math.isfinite(x) for x in (alpha, m_F, b_F, k_F)):
        raise ValueError(f"params: must be finite (got {dict(params)!r})")
    if order is not None and (isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1):
        raise ValueError(f"order: must be an integer >= 1 (got {order!r})")
    if method in INTEGER_METHODS:
        if alpha != 1.0:
            raise ValueError(f"method: {method!r} is for integer order (alpha = 1), got alpha = {alpha:g}")
        return integer_filter(method, sample_time, m_F, b_F, k_F)
    if method not in FRACTIONAL_METHODS:
        raise ValueError(f"method: unknown method {method!r} (known: {', '.join(INTEGER_METHODS + FRACTIONAL_METHODS)})")
    if k_F != 0.0:
        raise ValueError(f"method: {method!r} supports Z_c = m_F s^alpha + b_F only (got k_F = {k_F:g})")
    n = int(order if order is not None else DEFAULT_ORDERS[method])
    if method == "grunwald":
        return grunwald_filter(sample_time, alpha, m_F, b_F, n)
    if method in ("cfe", "cfe_al_alaoui"):
        if alpha == 1.0:
            raise ValueError(f"method: {method!r} is for fractional order (alpha = 1 is a first-order filter exactly)")
        return cfe_filter(sample_time, alpha, m_F, b_F, n, "tustin" if method == "cfe" else "al_alaoui")
    if band_rad_s is None:
        raise ValueError("band_hz: Oustaloup needs a band")
    if method == "oustaloup_refined" and not 0.0 < alpha < 1.0:
        raise ValueError(f"method: 'oustaloup_refined' needs 0 < alpha < 1 (got alpha = {alpha:g})")
    return oustaloup_filter(sample_time, alpha, m_F, b_F, n, band_rad_s, refined=method == "oustaloup_refined")
