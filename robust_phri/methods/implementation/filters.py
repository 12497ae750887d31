"""The discrete filter value: Y_d(z) = F → v_ref, as b/a, zeros/poles, SOS and state space.

A filter is stored as polynomials in z⁻¹ of equal length (so the same
arrays are the descending-power coefficients in z), and, where the
method knows them, as zeros, poles and gain (better conditioned for
evaluation and for second-order sections).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["DiscreteFilter", "unstable_pole_count"]

#: Above this many taps poles are counted by the argument principle on the unit circle, not np.roots.
ROOTS_MAX_TAPS = 64


@dataclass(frozen=True)
class DiscreteFilter:
    """A discrete controller Y_d(z), input the force F [N], output the velocity reference v_ref [m/s].

    Parameters
    ----------
    method : str
        Discretisation that produced it (``"zoh"``, ``"tustin"``, ...).
    order : int
        Order of the approximation (states or memory taps).
    sample_time : float
        T [s].
    num, den : tuple of float
        b and a in ascending powers of z⁻¹ (equal length), den[0] ≠ 0.
    zpk : tuple or None
        (zeros, poles, gain) in z when known.
    info : tuple of (str, value)
        Method settings for controller.json (band, prewarping frequency, GL weights, ...).
    """

    method: str
    order: int
    sample_time: float
    num: tuple
    den: tuple
    zpk: tuple | None = field(default=None, repr=False)
    info: tuple = field(default=(), repr=False)

    @classmethod
    def from_polynomials(cls, method, order, sample_time, num, den, zpk=None, info=()) -> "DiscreteFilter":
        """Normalise (a[0] = 1) and pad b, a to equal length."""
        num = np.atleast_1d(np.asarray(num, dtype=float)).copy()
        # round-off of an exact zero (the ZOH equivalent of a strictly proper Y has b_0 = 0)
        num[np.abs(num) < 1e-14 * np.max(np.abs(num), initial=0.0)] = 0.0
        num = np.trim_zeros(num, "b")
        den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "b")
        n = max(num.size, den.size)
        b, a = np.zeros(n), np.zeros(n)
        b[: num.size], a[: den.size] = num, den
        b, a = b / a[0], a / a[0]
        return cls(method, int(order), float(sample_time), tuple(b.tolist()), tuple(a.tolist()), zpk, tuple(info))

    @property
    def n_states(self) -> int:
        """States of a minimal direct-form realisation (taps of memory)."""
        return len(self.den) - 1

    def response(self, s) -> np.ndarray:
        """Y_d(e^{sT}) at complex ``s`` [rad/s] (the filter alone, without the hold)."""
        s = np.asarray(s, dtype=complex)
        z = np.exp(s * self.sample_time)
        if self.zpk is not None:
            zeros, poles, k = self.zpk
            out = np.full(z.shape, complex(k))
            for q in zeros:
                out = out * (z - q)
            for p in poles:
                out = out / (z - p)
            return out * z ** (len(poles) - len(zeros))
        zinv = 1.0 / z
        # Horner in z⁻¹ (|z⁻¹| ≤ 1 on the contour): stable for long GL filters
        return np.polyval(self.num[::-1], zinv) / np.polyval(self.den[::-1], zinv)

    def poles(self) -> np.ndarray:
        """Poles in z (np.roots of a; for very long filters prefer :func:`unstable_pole_count`)."""
        if self.zpk is not None:
            return np.asarray(self.zpk[1], dtype=complex)
        return np.roots(self.den) if len(self.den) > 1 else np.zeros(0, complex)

    def sos(self) -> np.ndarray:
        """Second-order sections, shape (n_sections, 6) = (b0, b1, b2, 1, a1, a2) each."""
        from scipy import signal

        if self.zpk is not None:
            zeros, poles, k = self.zpk
            return signal.zpk2sos(np.asarray(zeros), np.asarray(poles), float(np.real(k)))
        if len(self.den) > ROOTS_MAX_TAPS + 1:
            raise ValueError(f"method {self.method!r}: {self.n_states} taps are too many for second-order "
                             "sections; use the direct form (num, den)")
        b = np.asarray(self.num)
        d = int(np.argmax(b != 0)) if np.any(b != 0) else 0
        # scipy's tf2sos drops leading zeros of b (a pure delay z^{-d}): factor them out, shift them back in
        sos = signal.tf2sos(np.concatenate([b[d:], np.zeros(d)]), self.den)
        for _ in range(d):
            free = np.flatnonzero(sos[:, 2] == 0)
            if free.size:
                sos[free[0], :3] = [0.0, sos[free[0], 0], sos[free[0], 1]]
            else:
                sos = np.vstack([sos, [0.0, 1.0, 0.0, 1.0, 0.0, 0.0]])
        return sos

    def sections(self) -> list[tuple[list[float], list[float]]]:
        """(b, a) of each direct-form II transposed section, a[0] = 1: the SOS, or the whole filter when too long."""
        if self.zpk is None and len(self.den) > ROOTS_MAX_TAPS + 1:
            return [(list(self.num), list(self.den))]
        return [(list(map(float, r[:3])), list(map(float, r[3:]))) for r in self.sos()]

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of x[k+1] = A x[k] + B F[k], v_ref[k] = C x[k] + D F[k].

        The cascade of the second-order sections' realisations (better
        conditioned than one realisation of b/a when poles cluster near z = 1).
        """
        from scipy import signal

        a_m, b_m, c_m, d_m = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
        for row in self.sos():
            b = np.trim_zeros(row[:3], "f")
            ai, bi, ci, di = signal.tf2ss(b if b.size else [0.0], row[3:])
            n1, n2 = a_m.shape[0], ai.shape[0]
            a_m = np.block([[a_m, np.zeros((n1, n2))], [bi @ c_m, ai]])
            b_m = np.vstack([b_m, bi @ d_m])
            c_m = np.hstack([di @ c_m, ci])
            d_m = di @ d_m
        return a_m, b_m, c_m, d_m

    def to_dict(self) -> dict:
        """JSON-ready description: b/a, SOS and state space where the size allows."""
        out = {"method": self.method, "order": self.order, "sample_time_s": self.sample_time,
               "num": list(self.num), "den": list(self.den), **dict(self.info)}
        if self.n_states <= ROOTS_MAX_TAPS:
            out["sos"] = self.sos().tolist()
            a, b, c, d = self.state_space()
            out["state_space"] = {"A": a.tolist(), "B": b.tolist(), "C": c.tolist(), "D": d.tolist()}
        return out


def unstable_pole_count(filt: DiscreteFilter, n_min: int = 4096) -> tuple[int, bool]:
    """(poles with |z| > 1, decided) of ``filt``.

    Short filters: np.roots.  Long ones: the winding number of a(e^{jθ})
    (FFT on ≥ 8 × taps points): zeros of z^n a(z) outside the unit circle
    = −wind(a(e^{jθ})).  Not decided when a pole lies on (or within 1e-9
    of) the unit circle.
    """
    if filt.zpk is not None or filt.n_states <= ROOTS_MAX_TAPS:
        mag = np.abs(filt.poles())
        return int(np.sum(mag > 1.0 + 1e-9)), bool(np.all(np.abs(mag - 1.0) > 1e-9))
    n = max(n_min, 8 * len(filt.den))
    val = np.fft.fft(np.asarray(filt.den), n)  # a(z) at z = e^{jθ_k}, θ_k = 2πk/n
    if np.min(np.abs(val)) < 1e-9 * np.max(np.abs(val)):
        return 0, False
    steps = np.angle(np.roll(val, -1) / val)
    wind = int(round(np.sum(steps) / (2 * np.pi)))
    # a(z) = z^{-n} p(z): wind(a) = (zeros of p inside) − n = −(zeros outside)
    return max(-wind, 0), True
