"""Write problems/gantry_frd.csv, the "measured" frequency response of the invented gantry of gantry_frd.toml.

Run from the repository root: ``python tests/make_gantry_frd.py`` (rewrites the CSV; the result is
deterministic).  The data is NOT a measurement: it is the rational model below, sampled as a swept-sine
identification would be (log-spaced, 100 points per decade over 0.01-1000 Hz), with
robust_phri.model.frd.write_frd_csv.  ``tests/robot_reference.py`` checks designs against this same model.

Model P(s) = G(s) H(s) e^(-T s):
  G  velocity loop of a belt-driven linear axis: second-order 8 Hz, zeta = 0.7, times the belt's
     anti-resonance / resonance pair (zeros at 28 Hz, zeta 0.05; poles at 35 Hz, zeta 0.04), the shape a
     collocated flexible drive shows;
  H  first-order 100 Hz low-pass of the force sensor;
  T  2.5 ms dead time (EtherCAT cycle + filter group delay).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: the sampled model (frequencies in Hz, damping ratios, delay in s)
MODEL = {"f_v": 8.0, "zeta_v": 0.7, "f_z": 28.0, "zeta_z": 0.05, "f_p": 35.0, "zeta_p": 0.04,
         "f_h": 100.0, "delay": 0.0025}
#: sample frequencies [Hz]: 100 per decade over 0.01-1000 Hz (501 points)
FREQUENCIES_HZ = np.logspace(-2, 3, 501)
CSV = Path(__file__).resolve().parent.parent / "problems" / "gantry_frd.csv"


def rational_model(model: dict = MODEL) -> tuple[np.ndarray, np.ndarray, float]:
    """(num, den, delay) of P = G H e^(-T s), polynomials highest power first, unit DC gain."""
    wv, wz, wp, wh = (2 * math.pi * model[k] for k in ("f_v", "f_z", "f_p", "f_h"))
    num = np.polymul([wv * wv], np.polymul(np.array([1.0, 2 * model["zeta_z"] * wz, wz * wz]) * (wp * wp) / (wz * wz), [wh]))
    den = np.polymul([1.0, 2 * model["zeta_v"] * wv, wv * wv],
                     np.polymul([1.0, 2 * model["zeta_p"] * wp, wp * wp], [1.0, wh]))
    return num, den, float(model["delay"])


def plant(s):
    """P(s) of :data:`MODEL` at complex ``s`` [rad/s]."""
    num, den, delay = rational_model()
    s = np.asarray(s, dtype=complex)
    return np.polyval(num, s) / np.polyval(den, s) * np.exp(-delay * s)


def main(path: str | Path = CSV) -> Path:
    """Write the CSV (default: problems/gantry_frd.csv) and return its path."""
    from robust_phri.model.frd import write_frd_csv

    comment = ("Invented belt-driven gantry, sampled (not measured) by tests/make_gantry_frd.py:\n"
               "P = G H e^(-Ts), see that script.  Columns: frequency [Hz], real and imaginary part of P [-].")
    return write_frd_csv(path, plant, FREQUENCIES_HZ, comment)


if __name__ == "__main__":
    print(main())
