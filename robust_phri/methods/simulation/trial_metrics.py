"""The metrics of one simulated trial: ramp-phase forces, energies and hold-phase amplitudes."""

from __future__ import annotations

import numpy as np

from ..problem.simulation import SimulationSettings

__all__ = ["METRIC_UNITS", "METRIC_KEYS", "hold_peak_amplitude", "trial_metrics"]

#: Metric name → unit, in the order of :attr:`SimulationResult.metrics`.
METRIC_UNITS = {
    "F_int_ramp_mean": "N",   # (1/t_ramp) ∫_ramp |F_int| dt
    "F_h_ramp_mean": "N",     # (1/t_ramp) ∫_ramp |F_h| dt
    "E_int_total": "J",       # ∫_trial F_int v dt
    "W_h": "J",               # ∫_trial F_h v dt
    "A_F_int": "N",           # FFT peak amplitude of F_int in the hold phase
    "A_F_h": "N",             # same, F_h
    "A_P": "m",               # same, position x
}
METRIC_KEYS = tuple(METRIC_UNITS)


def hold_peak_amplitude(y: np.ndarray, dt: float) -> float:
    """Peak single-sided FFT amplitude of ``y`` without its mean: max_k 2|Y_k|/N, k ≥ 1 [unit of y].

    A sinusoid of amplitude A at a bin frequency gives A (rectangular window,
    no zero padding); the paper does not state its FFT settings.
    """
    y = np.asarray(y, dtype=float)
    if y.size < 2 or not np.all(np.isfinite(y)):
        return float("nan")
    spec = np.abs(np.fft.rfft(y - y.mean())) * 2.0 / y.size
    return float(spec[1:].max())


def trial_metrics(t, x, v, fint, fh, e_int, settings: SimulationSettings, valid: bool) -> dict:
    """Metric name → value (:data:`METRIC_UNITS`) of a trial; NaN for every metric of a diverged (not ``valid``) one."""
    if not valid:
        return {k: float("nan") for k in METRIC_KEYS}
    dt = settings.dt
    ramp = t <= settings.ramp_s + 1e-12
    hold = t > settings.ramp_s + 1e-12

    def mean_abs(y, m):
        tt = t[m]
        return float(np.trapezoid(np.abs(y[m]), tt) / (tt[-1] - tt[0]))

    return {
        "F_int_ramp_mean": mean_abs(fint, ramp),
        "F_h_ramp_mean": mean_abs(fh, ramp),
        "E_int_total": float(e_int[-1]),
        "W_h": float(np.trapezoid(fh * v, t)),
        "A_F_int": hold_peak_amplitude(fint[hold], dt),
        "A_F_h": hold_peak_amplitude(fh[hold], dt),
        "A_P": hold_peak_amplitude(x[hold], dt),
    }
