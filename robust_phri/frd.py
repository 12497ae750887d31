"""Measured plants: P(jω) from frequency-response data (FRD), and python-control systems.

A :class:`MeasuredPlant` stands in for :class:`robust_phri.loop.Plant`
wherever the metrics need P(s): it is called with complex ``s`` and states
its open-loop right-half-plane pole count.

Interpolation (explicit): between the measured frequencies, ln|P| and the
unwrapped phase arg P are interpolated linearly in ln f.  Frequencies
outside the measured range are refused (``ValueError`` naming the range):
the data must cover the robustness grid (and with it the indentation radius
ε = 2π f_min) and the transparency-cost grid.

The indentation: FRD is known only on the imaginary axis, but the argument
principle also samples the small quarter circle s = ε e^{jθ} around s = 0.
There P is taken from its low-frequency asymptote, the first-order Taylor
model of a plant analytic at s = 0 with real coefficients:
P(s) ≈ P(0) + P'(0) s with P(0) = Re P(jε), P'(0) = Im P(jε)/ε (exact at
s = jε up to O(ε²), real at s = ε).  Assumptions: P has no pole or zero at
s = 0 and f_min lies well below the loop's dynamics (the plant's response
is flat over the arc); the open-loop RHP pole count cannot be measured and
must be stated (``rhp_poles``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .loop import DelayedTransferFunction, Plant

__all__ = ["MeasuredPlant", "read_frd_csv", "write_frd_csv", "plant_from_control", "read_regular_file",
           "MAX_FRD_BYTES"]

#: Largest FRD file read [bytes] (64 MiB: about a million samples of three 17-digit columns).
MAX_FRD_BYTES = 64 * 2**20


def read_regular_file(path: str | Path, max_bytes: int) -> bytes:
    """The bytes of ``path``, refused (``ValueError``, one line) unless a regular file of at most ``max_bytes``.

    The file is opened without blocking and checked with ``fstat`` on the open
    descriptor, so a FIFO, a device (``/dev/zero``) or a socket is refused
    without reading, and a file that grows meanwhile is cut at the limit.
    """
    import os
    import stat

    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"{path}: not a regular file (a device, FIFO or socket is not read)")
        if st.st_size > max_bytes:
            raise ValueError(f"{path}: {st.st_size} bytes, larger than the limit of {max_bytes} bytes")
        with os.fdopen(fd, "rb", closefd=True) as fh:
            fd = -1
            data = fh.read(max_bytes + 1)
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > max_bytes:
        raise ValueError(f"{path}: larger than the limit of {max_bytes} bytes")
    return data


class MeasuredPlant:
    """P(jω) given at measured frequencies, interpolated (see the module docstring).

    Parameters
    ----------
    f_hz : array_like, shape (n,)
        Measured frequencies [Hz], positive, distinct (sorted here), n ≥ 2.
    response : array_like of complex, shape (n,)
        P(j 2π f) [-], finite and nonzero.
    rhp_poles : int
        Open-loop right-half-plane poles of P (stated by the user).
    source : str
        Where the data came from (for messages).
    """

    #: How P is obtained between and beyond the measured frequencies (one line, for reports).
    INTERPOLATION = ("ln|P| and unwrapped phase linear in ln f between samples; no extrapolation; "
                     "low-frequency asymptote on the indentation around s = 0")

    def __init__(self, f_hz, response, rhp_poles: int, source: str = "") -> None:
        f = np.asarray(f_hz, dtype=float).ravel()
        p = np.asarray(response, dtype=complex).ravel()
        where = f"{source}: " if source else ""
        if f.size != p.size or f.size < 2:
            raise ValueError(f"{where}need at least 2 frequencies with one response each (got {f.size} and {p.size})")
        if not (np.all(np.isfinite(f)) and np.all(f > 0)):
            raise ValueError(f"{where}frequencies must be finite and > 0 Hz")
        if not (np.all(np.isfinite(p)) and np.all(p != 0)):
            raise ValueError(f"{where}the response must be finite and nonzero")
        order = np.argsort(f)
        f, p = f[order], p[order]
        if np.any(np.diff(f) <= 0):
            raise ValueError(f"{where}frequencies must be distinct")
        if isinstance(rhp_poles, bool) or int(rhp_poles) != rhp_poles or rhp_poles < 0:
            raise ValueError(f"{where}rhp_poles must be an integer >= 0 (got {rhp_poles!r})")
        self.f_hz = f
        self.response = p
        self.source = source
        self._rhp = int(rhp_poles)
        self._lf = np.log(f)
        self._lmag = np.log(np.abs(p))
        # unwrapped phase: the data must be dense enough that it turns < π between samples
        self._phase = np.unwrap(np.angle(p))

    @property
    def frequency_range_hz(self) -> tuple[float, float]:
        """Measured range [Hz]."""
        return float(self.f_hz[0]), float(self.f_hz[-1])

    def rhp_poles(self) -> int:
        """Open-loop right-half-plane poles of P (as stated)."""
        return self._rhp

    def on_axis(self, f_hz) -> np.ndarray:
        """P(j 2π f) at frequencies ``f_hz`` [Hz] inside the measured range."""
        f = np.asarray(f_hz, dtype=float)
        lo, hi = self.frequency_range_hz
        # a relative slack for frequencies computed as 2π f / 2π
        bad = ~((f >= lo * (1 - 1e-12)) & (f <= hi * (1 + 1e-12)))
        if np.any(bad):
            x = float(f[bad].flat[0])
            raise ValueError(f"{self.source + ': ' if self.source else ''}P is needed at {x:.6g} Hz, outside the measured "
                             f"range [{lo:.6g}, {hi:.6g}] Hz (no extrapolation)")
        lf = np.log(np.clip(f, lo, hi))
        mag = np.exp(np.interp(lf, self._lf, self._lmag))
        ph = np.interp(lf, self._lf, self._phase)
        return mag * np.exp(1j * ph)

    def __call__(self, s) -> np.ndarray:
        """P(s) at complex ``s`` [rad/s]: interpolated on the axis, low-frequency asymptote off it."""
        s = np.asarray(s, dtype=complex)
        out = np.empty(s.shape, dtype=complex)
        axis = np.abs(s.real) <= 1e-12 * np.abs(s)
        if np.any(axis):
            w = s.imag[axis]
            p = self.on_axis(np.abs(w) / (2 * np.pi))
            out[axis] = np.where(w >= 0, p, np.conj(p))  # real coefficients: P(−jω) = conj P(jω)
        off = ~axis
        if np.any(off):
            eps = np.abs(s[off])
            p_eps = self.on_axis(eps / (2 * np.pi))
            out[off] = p_eps.real + s[off] * p_eps.imag / eps
        return out

    def __repr__(self) -> str:
        lo, hi = self.frequency_range_hz
        return f"MeasuredPlant({self.f_hz.size} points, {lo:g}-{hi:g} Hz, rhp_poles={self._rhp})"


def read_frd_csv(path: str | Path, rhp_poles: int) -> MeasuredPlant:
    """Read FRD from CSV: ``frequency_hz`` and ``real``, ``imag`` or ``magnitude``, ``phase_deg``.

    Lines starting with ``#`` are comments (provenance).  ``magnitude`` is
    the linear gain [-], ``phase_deg`` in degrees.

    Raises
    ------
    ValueError
        Missing columns, or data that :class:`MeasuredPlant` rejects.
    """
    import pandas as pd

    path = Path(path)
    try:
        df = pd.read_csv(path, comment="#")
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot be read as CSV: {exc}") from None
    cols = set(df.columns)
    if "frequency_hz" not in cols:
        raise ValueError(f"{path}: missing column 'frequency_hz' (have: {', '.join(map(str, df.columns))})")
    if {"real", "imag"} <= cols:
        resp = df["real"].to_numpy(float) + 1j * df["imag"].to_numpy(float)
    elif {"magnitude", "phase_deg"} <= cols:
        resp = df["magnitude"].to_numpy(float) * np.exp(1j * np.deg2rad(df["phase_deg"].to_numpy(float)))
    else:
        raise ValueError(f"{path}: needs columns real, imag or magnitude, phase_deg besides frequency_hz")
    return MeasuredPlant(df["frequency_hz"].to_numpy(float), resp, rhp_poles, source=str(path))


def write_frd_csv(path: str | Path, plant, f_hz, comment: str = "") -> Path:
    """Sample ``plant`` at ``f_hz`` [Hz] on the axis and write ``frequency_hz, real, imag`` (17 digits)."""
    f = np.asarray(f_hz, dtype=float)
    p = plant(2j * np.pi * f)
    path = Path(path)
    lines = [f"# {c}" for c in comment.splitlines()] + ["frequency_hz,real,imag"]
    lines += [f"{a:.17g},{b.real:.17g},{b.imag:.17g}" for a, b in zip(f, p)]
    path.write_text("\n".join(lines) + "\n")
    return path


def plant_from_control(sys, delay: float = 0.0, rhp_poles: int | None = None):
    """A plant from a python-control SISO system, with a dead time ``delay`` [s].

    ``TransferFunction`` and ``StateSpace`` give a :class:`Plant` (P = G,
    H = 1; RHP poles counted from the model); ``FrequencyResponseData``
    gives a :class:`MeasuredPlant` (``rhp_poles`` required).
    """
    import control

    if delay < 0:
        raise ValueError(f"delay must be >= 0 s, got {delay!r}")
    if isinstance(sys, control.FrequencyResponseData):
        if rhp_poles is None:
            raise ValueError("a FrequencyResponseData plant needs rhp_poles (the open-loop RHP pole count)")
        omega = np.asarray(sys.omega, dtype=float)
        resp = np.asarray(sys.frdata, dtype=complex).reshape(-1, omega.size)[0] * np.exp(-1j * omega * delay)
        return MeasuredPlant(omega / (2 * np.pi), resp, rhp_poles, source="FrequencyResponseData")
    if isinstance(sys, control.StateSpace):
        sys = control.ss2tf(sys)
    if not isinstance(sys, control.TransferFunction):
        raise TypeError(f"expected a python-control TransferFunction, StateSpace or FrequencyResponseData, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError("the plant must be SISO")
    num = tuple(float(x) for x in np.atleast_1d(sys.num[0][0]))
    den = tuple(float(x) for x in np.atleast_1d(sys.den[0][0]))
    g = DelayedTransferFunction(num, den, float(delay))
    if rhp_poles is not None and rhp_poles != g.rhp_poles():
        raise ValueError(f"rhp_poles = {rhp_poles} contradicts the model's {g.rhp_poles()} RHP poles")
    return Plant(g, DelayedTransferFunction((1.0,), (1.0,)))
