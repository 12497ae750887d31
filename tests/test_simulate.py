"""Virtual experiment (robust_phri.methods.simulation): GL operator accuracy, stability in the time domain,
agreement with a direct ODE integration, metrics, CLI."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

import robust_phri as rp
from robust_phri.applications.cli import main
from robust_phri.methods.metrics import DesignEvaluator
from robust_phri.methods.simulation import (
    METRIC_KEYS,
    METRIC_UNITS,
    gl_frequency_response,
    gl_weights,
    hold_peak_amplitude,
    reference_profile,
    simulate,
)

from conftest import PAPER, paper_dict

#: The paper's S3-table designs (Table II), as in problems/aydin2020.toml [simulation].designs.
DESIGNS = {"ioac": (3.2, 90.0), "foac-0.7": (5.8, 71.0), "foac-0.4": (15.4, 49.0)}


# ------------------------------------------------------------ GL operator
@pytest.mark.parametrize("alpha", [0.4, 0.7, 1.0])
def test_gl_frequency_response_matches_exact_over_band(alpha):
    """The GL operator of the problem (dt = 0.4 ms, 10 s memory) against (jω)^α over 0.1–30 Hz.

    Tolerances over the whole band: |D|/|ω^α| within 2 % and phase within 2.2°.  The errors have two
    sources: the finite memory at the lowest frequencies (1.6 % and 1.03° for α = 0.4 at 0.1 Hz, where
    the memory is one period) and the backward difference's half-sample lag α ω dt/2 at the highest
    (2.16° for α = 1 at 30 Hz); above 0.5 Hz the phase error is that lag within 0.2°.
    """
    dt, memory = 0.0004, 25_000
    f = np.logspace(-1, np.log10(30.0), 120)
    w = 2 * np.pi * f
    d = gl_frequency_response(alpha, dt, memory, w)
    exact = (1j * w) ** alpha
    mag_err = np.abs(np.abs(d) / np.abs(exact) - 1)
    phase_err = np.abs(np.angle(d / exact))
    assert mag_err.max() < 0.02, mag_err.max()
    assert np.rad2deg(phase_err.max()) < 2.2, np.rad2deg(phase_err.max())
    hi = f > 0.5
    assert np.all(phase_err[hi] <= alpha * w[hi] * dt / 2 + np.deg2rad(0.2)), np.rad2deg(phase_err[hi]).max()
    # without truncation the operator is ((1 - e^(-jω dt))/dt)^α exactly
    full = ((1 - np.exp(-1j * w * dt)) / dt) ** alpha
    assert np.allclose(gl_frequency_response(alpha, dt, 10**6, w[f > 1]), full[f > 1], rtol=2e-3)


def test_gl_sum_on_a_sampled_sinusoid():
    """The time-domain GL sum applied to sin(ωt) gives ω^α sin(ωt + απ/2) once the start-up transient has faded."""
    alpha, dt, f0 = 0.4, 0.0004, 2.0
    n = int(8.0 / dt)
    t = np.arange(n) * dt
    y = np.sin(2 * np.pi * f0 * t)
    w = gl_weights(alpha, n)
    d = np.convolve(y, w)[:n] * dt ** (-alpha)
    w0 = 2 * np.pi * f0
    exact = w0**alpha * np.sin(w0 * t + alpha * np.pi / 2)
    last = t > 6.0
    err = np.abs(d[last] - exact[last]).max() / w0**alpha
    assert err < 0.01, err  # 1 % of the amplitude (0.1 % phase lag at 2 Hz, plus the decaying t^(-α) start-up term)


def test_gl_weights_recurrence():
    assert np.allclose(gl_weights(1.0, 4), [1, -1, 0, 0])
    assert np.allclose(gl_weights(0.5, 3), [1, -0.5, -0.125])


# ------------------------------------------------------------ the task
def test_metrics_keys_units_and_series(paper):
    r = simulate(paper, "foac-0.4", {"m_F": 15.4, "b_F": 49.0})
    assert tuple(r.metrics) == METRIC_KEYS == tuple(METRIC_UNITS)
    assert not r.diverged and all(np.isfinite(v) for v in r.metrics.values())
    d = r.data
    assert list(d.columns[:7]) == ["t", "x", "v", "F_int", "F_h", "F_e", "E_int"]
    s = paper.simulation
    assert len(d) == s.n_steps() and d.t.iloc[-1] == pytest.approx(s.ramp_s + s.hold_s)
    # SI units: 55 mm target in metres, hold force = k1 x + k2 (x - 45 mm) = 37.55 N
    assert d.x.iloc[-1] == pytest.approx(0.055, abs=2e-4)
    assert d.F_e.iloc[-1] == pytest.approx(610 * d.x.iloc[-1] + 400 * (d.x.iloc[-1] - 0.045), rel=1e-12)
    assert d.F_h.iloc[-1] == pytest.approx(37.55, abs=0.2)
    assert np.allclose(d.F_int, d.F_h - d.F_e)
    # spring 2 only pushes beyond the engagement depth
    below = d.x < 0.045
    assert np.allclose(d.F_e[below], 610 * np.clip(d.x[below], 0, None))
    # E_int(t) = ∫ F_int v dt; W_h = ∫ F_h v dt ≈ spring energy + E_int
    assert r.metrics["E_int_total"] == pytest.approx(np.trapezoid(d.F_int * d.v, d.t), rel=1e-9)
    spring_energy = 0.5 * 610 * d.x.iloc[-1] ** 2 + 0.5 * 400 * (d.x.iloc[-1] - 0.045) ** 2
    assert r.metrics["W_h"] == pytest.approx(spring_energy + r.metrics["E_int_total"], rel=1e-3)
    ramp = d.t <= s.ramp_s
    assert r.metrics["F_int_ramp_mean"] == pytest.approx(np.abs(d.F_int[ramp]).mean(), rel=1e-3)
    # ramp-phase interaction force ≈ Z_c(0) v_c = b_F · 20 mm/s, plus the start-up transient
    assert 0.9 < r.metrics["F_int_ramp_mean"] < 1.5


def test_hold_peak_amplitude_of_a_sinusoid():
    dt = 0.001
    t = np.arange(5000) * dt
    assert hold_peak_amplitude(3.0 + 0.25 * np.sin(2 * np.pi * 4.0 * t), dt) == pytest.approx(0.25, rel=1e-9)


def test_reference_profile(paper):
    s = paper.simulation
    x, v = reference_profile(s, np.array([0.0, 1.0, 2.75, 3.0, 7.0]))
    assert np.allclose(x, [0, 0.02, 0.055, 0.055, 0.055]) and np.allclose(v, [0.02, 0.02, 0.0, 0.0, 0.0])


def test_paper_ordering_of_interaction_force_and_energy(paper):
    """FOAC 0.4 needs the least interaction force and energy, IOAC the most (paper Sec. IV-D)."""
    m = {sid: simulate(paper, sid, {"m_F": a, "b_F": b}).metrics for sid, (a, b) in DESIGNS.items()}
    for key in ("F_int_ramp_mean", "E_int_total"):
        assert m["foac-0.4"][key] < m["foac-0.7"][key] < m["ioac"][key], key


def _stable_at(paper, sid, theta, k_eq):
    s = paper.simulation
    c = np.array([[s.m_h, s.b_h, k_eq]])
    ev = DesignEvaluator(paper.structure(sid).structure, paper.plant, c, c, paper.robustness.grid, paper.transparency)
    return bool(ev.evaluate(np.atleast_2d(theta))["stable"][0])


def _oscillation(d, t0, t1):
    w = d[(d.t >= t0) & (d.t < t1)].F_int
    return float(w.max() - w.min())


def test_frequency_domain_instability_is_a_growing_oscillation(paper):
    """IOAC (3.4, 37): stable in free motion (S1) and with spring 1 (k_eq = k_h + 610), unstable once spring 2
    engages (k_eq = k_h + 1010, inside S3).  The simulation oscillates with a growing amplitude in the hold
    phase; the paper's IOAC design (3.2, 90), stable at both, settles."""
    s = paper.simulation
    bad, good = np.array([3.4, 37.0]), np.array(DESIGNS["ioac"])
    assert bool(paper.evaluator("ioac").evaluate(bad[None])["stable"][0])
    assert _stable_at(paper, "ioac", bad, s.k_h + 610) and not _stable_at(paper, "ioac", bad, s.k_h + 1010)
    assert _stable_at(paper, "ioac", good, s.k_h + 1010)
    r_bad = simulate(paper, "ioac", dict(zip(("m_F", "b_F"), bad)))
    r_good = simulate(paper, "ioac", dict(zip(("m_F", "b_F"), good)))
    hold0 = s.ramp_s
    # growing: peak-to-peak F_int in the last second of the hold is > 1.5x that of the first second after settling
    early, late = _oscillation(r_bad.data, hold0 + 1, hold0 + 2), _oscillation(r_bad.data, hold0 + 4, hold0 + 5)
    assert late > 1.5 * early > 3.0, (early, late)
    # bounded and decaying for the stable design
    assert _oscillation(r_good.data, hold0 + 4, hold0 + 5) < 1e-3
    assert r_bad.metrics["A_F_int"] > 10 * r_good.metrics["A_F_int"]


def test_divergence_stops_the_run(paper):
    r = simulate(paper, "ioac", {"m_F": 0.5, "b_F": 5.0})
    assert r.diverged and all(np.isnan(v) for v in r.metrics.values())
    assert r.data.x.isna().any() and np.nanmax(np.abs(r.data.x)) <= paper.simulation.diverge_m


# ------------------------------------------------------------ α = 1 against a direct ODE integration
def _ode_reference(problem, m_F, b_F, s):
    """The IOAC loop as a delay ODE (states v_ref, H, G, x), integrated by the method of steps (RK45):
    on [kT, (k+1)T] the delayed input v_ref(t − T) is the dense output of the previous segment."""
    Ag, Bg, Cg, Dg = signal.tf2ss(problem.plant.G.num, problem.plant.G.den)
    Ah, Bh, Ch, Dh = signal.tf2ss(problem.plant.H.num, problem.plant.H.den)
    Bg, Cg, Bh, Ch = Bg.ravel(), Cg.ravel(), Bh.ravel(), Ch.ravel()
    Dg, Dh = float(np.squeeze(Dg)), float(np.squeeze(Dh))
    ng, nh = Ag.shape[0], Ah.shape[0]
    T = problem.plant.G.delay + problem.plant.H.delay
    segs = []

    def u_of(t):
        tau = t - T
        if tau <= 0 or not segs:
            return 0.0
        return float(segs[min(int(tau / T), len(segs) - 1)].sol(tau)[0])

    def f_int(t, y, u):
        zg, x = y[1 + nh:1 + nh + ng], y[-1]
        v = Cg @ zg + Dg * u
        a = Cg @ (Ag @ zg + Bg * u)
        xr, vc = reference_profile(s, t)
        fh = s.spring_force(xr) + s.k_h * (xr - x) + s.b_h * (vc - v) - s.m_h * a
        return float(fh - s.spring_force(x)), float(v)

    def rhs(t, y):
        u = u_of(t)
        fi, v = f_int(t, y, u)
        zh, zg = y[1:1 + nh], y[1 + nh:1 + nh + ng]
        return np.concatenate([[(Ch @ zh + Dh * fi - b_F * y[0]) / m_F], Ah @ zh + Bh * fi, Ag @ zg + Bg * u, [v]])

    y0 = np.zeros(2 + nh + ng)
    k = 0
    while k * T < s.duration_s:
        sol = solve_ivp(rhs, (k * T, min((k + 1) * T, s.duration_s)), y0, method="RK45", rtol=1e-8, atol=1e-11,
                        dense_output=True, max_step=T / 4)
        segs.append(sol)
        y0 = sol.y[:, -1]
        k += 1

    def at(t):
        y = np.array([segs[min(int(ti / T), len(segs) - 1)].sol(ti) for ti in t])
        return y[:, -1], np.array([f_int(ti, yi, u_of(ti))[0] for ti, yi in zip(t, y)])

    return at


def test_alpha_one_gl_matches_direct_ode_integration(paper):
    """IOAC (α = 1, GL = backward Euler) against RK45 on the same delayed loop; first-order convergence in dt."""
    s = dataclasses.replace(paper.simulation, hold_s=1.0)
    m_F, b_F = DESIGNS["ioac"]
    at = _ode_reference(paper, m_F, b_F, s)
    errs = []
    for dt in (0.0004, 0.0001):
        d = simulate(paper, "ioac", {"m_F": m_F, "b_F": b_F}, dataclasses.replace(s, dt=dt)).data
        d = d.iloc[:: int(round(0.01 / dt))]
        x_ode, f_ode = at(d.t.to_numpy())
        errs.append((np.abs(x_ode - d.x).max(), np.abs(f_ode - d.F_int).max()))
    (ex4, ef4), (ex1, ef1) = errs
    # measured: 5.6 µm / 5.5 mN at 0.4 ms, 1.4 µm / 1.4 mN at 0.1 ms (F_int peaks at 2.4 N)
    assert ex4 < 1e-5 and ef4 < 0.01, errs
    assert ex1 < ex4 / 3 and ef1 < ef4 / 3, errs


# ------------------------------------------------------------ problem file and CLI
def test_simulation_table_validation():
    d = paper_dict()
    d["simulation"]["b_h"] = 50.0
    with pytest.raises(rp.ProblemError, match=r"simulation\.b_h: must lie within the S1 bounds \[0, 41\] \(got 50.0\)"):
        rp.parse_problem(d)
    d = paper_dict()
    d["simulation"]["dt"] = 0.001
    with pytest.raises(rp.ProblemError, match=r"simulation\.dt: must divide the plant dead time"):
        rp.parse_problem(d)
    d = paper_dict()
    d["simulation"]["designs"][2]["structure"] = "nope"
    with pytest.raises(rp.ProblemError, match=r"simulation\.designs\[2\]\.structure: unknown structure"):
        rp.parse_problem(d)
    d = paper_dict()
    del d["simulation"]
    paper = rp.parse_problem(d)
    assert paper.simulation is None
    with pytest.raises(rp.ProblemError, match="no \\[simulation\\] table"):
        simulate(paper, "ioac", {"m_F": 3.2, "b_F": 90})


def test_cli_simulate_json_and_out(tmp_path, capsys):
    args = ["simulate", str(PAPER), "--structure", "foac-0.4", "--param", "m_F=15.4", "--param", "b_F=49"]
    assert main(args + ["--json", "--out", str(tmp_path / "sim")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out) == list(METRIC_KEYS) and all(isinstance(v, float) for v in out.values())
    df = pd.read_csv(tmp_path / "sim" / "simulation.csv")
    assert list(df.columns[:7]) == ["t", "x", "v", "F_int", "F_h", "F_e", "E_int"]
    assert df.E_int.iloc[-1] == pytest.approx(out["E_int_total"], rel=1e-12)
    assert main(args[:4] + ["--param", "m_F=15.4"]) == 2  # missing b_F
    assert "b_F" in capsys.readouterr().err
    assert main(["simulate", str(PAPER), "--structure", "ioac", "--param", "m_F=0.5", "--param", "b_F=5", "--json"]) == 1
    cap = capsys.readouterr()
    assert "diverged" in cap.err and all(v is None for v in json.loads(cap.out).values())


def test_other_structures_time_domain_models(paper):
    """msd with k_F = 0 and foac-free-alpha at α = 0.4 reproduce ioac and foac-0.4; a virtual spring holds k_F x."""
    ref_i = simulate(paper, "ioac", {"m_F": 3.2, "b_F": 90.0}).data
    ref_f = simulate(paper, "foac-0.4", {"m_F": 15.4, "b_F": 49.0}).data
    assert np.allclose(simulate(paper, "msd", {"m_F": 3.2, "b_F": 90.0, "k_F": 0.0}).data.F_int, ref_i.F_int, atol=1e-12)
    free = simulate(paper, "foac-free-alpha", {"m_F": 15.4, "b_F": 49.0, "alpha": 0.4}).data
    assert np.allclose(free.F_int, ref_f.F_int, atol=1e-12)
    d = simulate(paper, "msd", {"m_F": 3.2, "b_F": 90.0, "k_F": 50.0}).data
    assert d.F_int.iloc[-1] == pytest.approx(50.0 * d.x.iloc[-1], rel=1e-3)  # v_ref = 0 at rest: F = k_F ∫v
