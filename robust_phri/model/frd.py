"""Measured plants: P(jω) from frequency-response data (FRD), and python-control systems.

A :class:`MeasuredPlant` stands in for :class:`robust_phri.model.loop.Plant`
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

from .loop import PLANT_RESPONSE_LIMITS, DelayedTransferFunction, Plant

__all__ = ["MeasuredPlant", "read_frd_csv", "write_frd_csv", "plant_from_control", "read_regular_file",
           "MAX_FRD_BYTES"]

#: Largest FRD file read [bytes] (64 MiB: about a million samples of three 17-digit columns).
MAX_FRD_BYTES = 64 * 2**20
#: Largest phase turn between neighbouring samples [deg]: the phase is interpolated (and, from
#: real/imag data, unwrapped) between samples, which is ambiguous as a turn nears 180°.
MAX_PHASE_STEP_DEG = 150.0
#: Largest relative difference |P_ri - P_mp| / |P_ri| of a file that gives both real/imag and
#: magnitude/phase_deg (both must describe the same response; the real/imag values are used).
CONSISTENCY_RTOL = 1e-6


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

        lo, hi = PLANT_RESPONSE_LIMITS
        mag = np.abs(p)
        bad = ~((mag >= lo) & (mag <= hi))
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{where}row {i + 1}: |P| = {mag[i]:.3g} is outside [{lo:g}, {hi:g}] (the limits of a "
                             "transfer-function plant)")
        order = np.argsort(f, kind="stable")
        f, p = f[order], p[order]
        if np.any(np.diff(f) <= 0):
            raise ValueError(f"{where}frequencies must be distinct")
        # a stated phase_deg may be wrapped or not: either way its turn between neighbours, modulo 360 deg,
        # is the unwrapped step; a turn of more than 180 deg would be taken the other way round
        phase = np.unwrap(np.angle(p))
        step = np.degrees(np.abs(np.diff(phase)))
        if np.any(step > MAX_PHASE_STEP_DEG):
            i = int(np.argmax(step > MAX_PHASE_STEP_DEG))
            rows = order[[i, i + 1]] + 1
            raise ValueError(f"{where}the phase turns by {step[i]:.4g} deg between rows {rows[0]} and {rows[1]} "
                             f"({f[i]:.6g} and {f[i + 1]:.6g} Hz), more than {MAX_PHASE_STEP_DEG:g} deg: the turn is "
                             "ambiguous; give denser data")
        if isinstance(rhp_poles, bool) or int(rhp_poles) != rhp_poles or rhp_poles < 0:
            raise ValueError(f"{where}rhp_poles must be an integer >= 0 (got {rhp_poles!r})")
        self.f_hz = f
        self.response = p
        self.source = source
        self._rhp = int(rhp_poles)
        self._lf = np.log(f)
        self._lmag = np.log(np.abs(p))
        # unwrapped phase: the data are dense enough that it turns < MAX_PHASE_STEP_DEG between samples
        self._phase = phase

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
    import io

    import pandas as pd

    path = Path(path)
    data = read_regular_file(path, MAX_FRD_BYTES)
    try:
        df = pd.read_csv(io.BytesIO(data), comment="#", dtype=str, keep_default_na=False, skip_blank_lines=True)
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        # messages name the file and the position, never its content
        import re

        at = re.search(r"line (\d+)", str(exc))
        raise ValueError(f"{path}: cannot be read as CSV" + (f" (line {at.group(1)})" if at else "")) from None
    cols = set(df.columns)
    if "frequency_hz" not in cols:
        raise ValueError(f"{path}: missing column 'frequency_hz' (the header needs frequency_hz and real, imag "
                         "or magnitude, phase_deg)")

    def column(name: str) -> np.ndarray:
        x = pd.to_numeric(df[name].str.strip(), errors="coerce").to_numpy(float)
        bad = ~np.isfinite(x)
        if np.any(bad):
            raise ValueError(f"{path}: row {int(np.flatnonzero(bad)[0]) + 1} of the data, column {name!r}: "
                             "not a finite number")
        return x

    has_ri, has_mp = {"real", "imag"} <= cols, {"magnitude", "phase_deg"} <= cols
    if not (has_ri or has_mp):
        raise ValueError(f"{path}: needs columns real, imag or magnitude, phase_deg besides frequency_hz")
    f = column("frequency_hz")
    if has_mp:
        mag, phase = column("magnitude"), np.deg2rad(column("phase_deg"))
        resp = mag * np.exp(1j * phase)
    if has_ri:
        ri = column("real") + 1j * column("imag")
        if has_mp:
            diff = np.abs(ri - resp) > CONSISTENCY_RTOL * np.abs(ri)
            if np.any(diff):
                i = int(np.flatnonzero(diff)[0])
                raise ValueError(f"{path}: row {i + 1} of the data: real, imag and magnitude, phase_deg describe "
                                 f"different responses (relative difference above {CONSISTENCY_RTOL:g}); give one pair")
        resp = ri
    return MeasuredPlant(f, resp, rhp_poles, source=str(path))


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
    gives a :class:`MeasuredPlant` (``rhp_poles`` required).  Needs the
    ``robust_phri[control]`` extra.
    """
    try:
        import control
    except ImportError:  # pragma: no cover - depends on the optional extra
        raise ImportError("plant_from_control needs python-control: pip install 'robust_phri[control]'") from None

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
