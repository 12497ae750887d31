"""Discrete implementation of a design (issue 17): filters, responses, verification of the loop."""

import numpy as np
import pytest
from scipy import signal

from robust_phri.methods.implementation import implement, realise, verify
from robust_phri.methods.implementation.cfe import cfe_filter
from robust_phri.methods.implementation.controller import ImplementedController, hold_response
from robust_phri.methods.implementation.filters import unstable_pole_count
from robust_phri.methods.implementation.grunwald import gl_weights, grunwald_filter
from robust_phri.methods.implementation.integer import integer_filter
from robust_phri.methods.implementation.oustaloup import oustaloup_zpk
from robust_phri.methods.problem.parse import load_problem
from robust_phri.model.structures.foac import FOAC
from robust_phri.model.structures.ioac import IOAC

T = 1 / 125
TABLE2 = [("ioac", {"m_F": 3.2, "b_F": 90.0}), ("foac-0.7", {"m_F": 5.8, "b_F": 71.0}),
          ("foac-0.4", {"m_F": 15.4, "b_F": 49.0})]


@pytest.fixture(scope="module")
def problem():
    return load_problem("problems/aydin2020.toml")


@pytest.mark.parametrize("method,scipy_name", [("zoh", "zoh"), ("tustin", "bilinear"),
                                               ("backward_euler", "backward_diff")])
@pytest.mark.parametrize("k_F", [0.0, 50.0])
def test_integer_coefficients_equal_cont2discrete(method, scipy_name, k_F):
    num, den = ([1.0], [3.2, 90.0]) if k_F == 0 else ([1.0, 0.0], [3.2, 90.0, k_F])
    bd, ad, _ = signal.cont2discrete((num, den), T, method=scipy_name)
    f = integer_filter(method, T, 3.2, 90.0, k_F)
    bd, ad = np.squeeze(bd), np.squeeze(ad)
    np.testing.assert_allclose(f.num, bd / ad[0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(f.den, ad / ad[0], rtol=1e-12, atol=1e-15)


def test_euler_is_the_robot_update():
    m, b = 3.2, 90.0
    f = integer_filter("euler", T, m, b)
    rng = np.random.default_rng(1)
    force = rng.normal(size=50)
    v, out = 0.0, []
    for F in force:
        v = v + T / m * (F - b * v)
        out.append(v)
    np.testing.assert_allclose(signal.lfilter(f.num, f.den, force), out, rtol=1e-12)


def test_sos_and_state_space_give_the_filter_response():
    f = integer_filter("zoh", T, 3.2, 90.0, 50.0)
    w = np.linspace(0.1, np.pi / T * 0.99, 40)
    ref = f.response(1j * w)
    _, h = signal.sosfreqz(f.sos(), worN=w * T)
    np.testing.assert_allclose(h, ref, rtol=1e-10)
    a, b, c, d = f.state_space()
    z = np.exp(1j * w * T)
    h_ss = np.array([(c @ np.linalg.solve(zz * np.eye(a.shape[0]) - a, b) + d)[0, 0] for zz in z])
    np.testing.assert_allclose(h_ss, ref, rtol=1e-10)


def test_hold_is_unity_at_dc_and_half_period_delay_below_nyquist():
    w = np.array([1e-6, 1.0, 10.0])
    h = hold_response(1j * w, T)
    np.testing.assert_allclose(np.abs(h[0]), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.angle(h), -w * T / 2, rtol=1e-9)


def test_oustaloup_within_stated_error_over_band():
    # order 4 on 4 decades, a decade inside the band edges: |gain error| < 0.3 dB, phase error < 4.5 degrees
    # (the phase error there comes from the band's truncation and does not fall with N; < 1.5 deg mid-band)
    band = (2 * np.pi * 0.01, 2 * np.pi * 100.0)
    for alpha in (0.4, 0.7):
        zs, ps, k = oustaloup_zpk(alpha, 4, band)
        w = np.geomspace(band[0] * 10, band[1] / 10, 200)
        s = 1j * w
        approx = k * np.prod([(s - q) / (s - p) for q, p in zip(zs, ps)], axis=0)
        ratio = approx / s**alpha
        assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 0.3
        phase = np.abs(np.degrees(np.angle(ratio)))
        assert np.max(phase) < 4.5 and np.max(phase[80:120]) < 1.5


def test_grunwald_response_equals_closed_form():
    alpha, m, b, L = 0.7, 5.8, 71.0, 300
    f = grunwald_filter(T, alpha, m, b, L)
    w = np.geomspace(0.01, np.pi / T, 30)
    jw = np.arange(L + 1)
    closed = 1.0 / (m / T**alpha * (gl_weights(alpha, L)[None, :] * np.exp(-1j * np.outer(w, jw) * T)).sum(1) + b)
    np.testing.assert_allclose(f.response(1j * w), closed, rtol=1e-10)
    w_bin = [(-1) ** j * __import__("scipy").special.binom(alpha, j) for j in range(6)]
    np.testing.assert_allclose(gl_weights(alpha, 5), w_bin, rtol=1e-12)


def test_cfe_tends_to_tustin_power_law():
    # the CFE of ((1 - x)/(1 + x))^alpha: exact Tustin s^alpha near Nyquist as the order grows
    w = np.array([0.3, 0.6, 0.9]) * np.pi / T
    z = np.exp(1j * w * T)
    exact = 1.0 / (5.8 * ((2 / T) * (1 - 1 / z) / (1 + 1 / z)) ** 0.7 + 71.0)
    errs = [np.max(np.abs(cfe_filter(T, 0.7, 5.8, 71.0, n).response(1j * w) / exact - 1)) for n in (2, 4, 6)]
    assert errs[2] < errs[1] < errs[0] and errs[2] < 5e-3


@pytest.mark.parametrize("alpha,phase_deg", [(0.4, 4.5), (0.7, 8.0)])
def test_cfe_al_alaoui_within_stated_error_of_power_law(alpha, phase_deg):
    # order 7 at T = 8 ms over 1-10 Hz: |gain error| < 0.1 dB of (jw)^alpha, phase error < 4.5 deg (alpha 0.4),
    # 8 deg (alpha 0.7); the phase error is the Al-Alaoui operator's own ((8/7T)(1 - x)/(1 + x/7))^alpha lag
    # (the convergent is within 3 % of that operator, least close at 1 Hz: its error grows towards the branch
    # point at 0 Hz), which grows towards Nyquist
    from robust_phri.methods.implementation.cfe import cfe_coefficients

    f = np.geomspace(1.0, 10.0, 200)
    w = 2 * np.pi * f
    x = np.exp(-1j * w * T)
    p, q = cfe_coefficients(alpha, 7, "al_alaoui")
    approx = (8 / (7 * T)) ** alpha * np.polyval(p[::-1], x) / np.polyval(q[::-1], x)
    ratio = approx / (1j * w) ** alpha
    assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 0.1
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < phase_deg
    operator = ((8 / (7 * T)) * (1 - x) / (1 + x / 7)) ** alpha
    assert np.max(np.abs(approx / operator - 1)) < 0.03
    # the filter of the method: Y_d = 1/(m_F s_d^alpha + b_F) with s_d^alpha the convergent
    filt = realise(FOAC(alpha), {"m_F": 5.8, "b_F": 71.0}, "cfe_al_alaoui", T, 7)
    assert filt.method == "cfe_al_alaoui" and filt.n_states == 7
    np.testing.assert_allclose(filt.response(1j * w), 1 / (5.8 * approx + 71.0), rtol=1e-9)
    # Tustin's CFE (method cfe) is the same code with g = 2/T, r = 1
    np.testing.assert_allclose(cfe_coefficients(alpha, 5, "tustin")[0],
                               cfe_filter(T, alpha, 1.0, 0.0, 5).den, rtol=1e-12)  # den = g^alpha P, a[0] = 1


def test_unstable_pole_count_long_filter_by_winding():
    f = grunwald_filter(T, 0.4, 15.4, 49.0, 150)
    assert unstable_pole_count(f) == (0, True)
    # reversed coefficients: every zero mirrored outside the unit circle
    g = type(f).from_polynomials("x", 150, T, [1.0], f.den[::-1][np.flatnonzero(f.den[::-1])[0]:])
    n, ok = unstable_pole_count(g)
    roots = np.roots(g.den)
    assert ok and n == int(np.sum(np.abs(roots) > 1))


def test_implemented_controller_alias_count():
    f = integer_filter("euler", 0.1, 1.0, 30.0)  # pole at 1 - 3 = -2: unstable
    c = ImplementedController(f)
    n = c.rhp_impedance_zeros(np.zeros((1, 0)), radii=(0.0, 100.0))
    # s = (ln 2 + j(π + 2πk))/0.1, |s| < 100: k = -2..1
    assert n[0] == 4


def test_verification_ideal_and_tustin_close(problem):
    st = problem.structure("ioac").structure
    f = realise(st, TABLE2[0][1], "tustin", T)
    v = verify(problem, "ioac", TABLE2[0][1], f, hold="in_plant")
    assert v.ideal["stable"] and v.stable
    assert abs(v.delta_rho) < 0.005 and abs(v.delta_cost) < 0.01
    assert set(v.implemented) >= {"stable_S1", "stable_S2", "stable_S3"}
    ref = problem.evaluator("ioac").evaluate(np.array([[3.2, 90.0]]))
    assert v.ideal["vector_margin"] == ref["vector_margin"][0]  # the ideal is robust-phri evaluate's design


def test_crude_implementation_reported_unstable(problem):
    # explicit Euler at 10 Hz: filter pole at 1 - b T/m = -1.8, the loop diverges
    st = problem.structure("ioac").structure
    f = realise(st, TABLE2[0][1], "euler", 0.1)
    assert unstable_pole_count(f)[0] == 1
    v = verify(problem, "ioac", TABLE2[0][1], f)
    assert not v.stable and np.isnan(v.delta_rho)


@pytest.mark.parametrize("name,params", TABLE2[1:])
def test_fractional_convergence_on_table2(problem, name, params):
    # Oustaloup: order, rate and band (a decade lower per step) grow together; GL: the rate at 10 s memory
    st = problem.structure(name).structure
    ideal, gaps = None, []
    for order, rate, f_low in ((3, 125, 1e-3), (5, 250, 1e-4), (8, 1000, 1e-5)):
        f = realise(st, params, "oustaloup", 1 / rate, order, (2 * np.pi * f_low, 2 * np.pi * 0.4 * rate))
        v = verify(problem, name, params, f, hold="in_plant", ideal=ideal)
        ideal = v.ideal
        assert v.stable
        gaps.append((abs(v.delta_rho), abs(v.delta_cost)))
    assert gaps[2][0] < gaps[1][0] < gaps[0][0] and gaps[2][1] < gaps[1][1] < gaps[0][1]
    assert gaps[2][0] < 0.001 and gaps[2][1] < 0.01
    gl = [verify(problem, name, params, realise(st, params, "grunwald", 1 / rate, 10 * rate),
                 hold="in_plant", ideal=ideal) for rate in (125, 500)]
    assert abs(gl[1].delta_rho) < abs(gl[0].delta_rho) / 2 and abs(gl[1].delta_cost) < 0.03


@pytest.mark.parametrize("kw,field", [({"sample_time": -1.0}, "rate_hz"), ({"sample_time": float("nan")}, "rate_hz"),
                                      ({"order": 0}, "order"), ({"method": "magic"}, "method")])
def test_bad_input_one_line(kw, field):
    args = {"sample_time": T, "order": None, "method": "tustin"} | kw
    with pytest.raises(ValueError, match=field):
        realise(IOAC(), {"m_F": 3.2, "b_F": 90.0}, args["method"], args["sample_time"], args["order"])
    with pytest.raises(ValueError, match="method"):
        realise(FOAC(0.5), {"m_F": 3.2, "b_F": 90.0}, "tustin", T)


def test_problem_file_implementation_table(problem):
    imp = problem.implementation
    assert imp.rate_hz == 125.0 and imp.hold == "in_plant" and imp.delay_samples == 0
    assert imp.sample_time == pytest.approx(0.008) and imp.band_hz == (0.0001, 50.0)


@pytest.mark.parametrize("key,value", [("rate_hz", 0.0), ("rate_hz", float("nan")), ("order", 0),
                                       ("method", "magic"), ("hold", "foh"), ("band_hz", [5.0, 1.0]), ("nope", 1)])
def test_implementation_table_bad_input(key, value):
    import tomllib

    from robust_phri.methods.problem.parse import parse_problem
    from robust_phri.methods.problem.value import ProblemError

    with open("problems/aydin2020.toml", "rb") as fh:
        data = tomllib.load(fh)
    data.pop("report")
    data["implementation"][key] = value
    with pytest.raises(ProblemError, match=f"implementation.{key}") as exc:
        parse_problem(data, "p.toml")
    assert "\n" not in str(exc.value)


def _corner_stable(problem, filt, corner, hold="zoh"):
    from robust_phri.methods.metrics.evaluator import DesignEvaluator

    c = np.array([corner], dtype=float)
    ev = DesignEvaluator(ImplementedController(filt, 0, hold), problem.plant, c, c, problem.robustness.grid,
                         problem.transparency, use_kernel=False)
    return bool(ev.evaluate(np.zeros((1, 0)))["stable"][0])


def test_destabilising_rate_confirmed_in_time_domain(problem):
    # IOAC 3.2/90 by Tustin at 12.5 Hz with the hold: unstable on the stiff contact (0, 0, 1210) though the
    # ideal design is stable there, stable on (0, 0, 1010); the simulation's time loop (a 10 N, 0.1 s pulse
    # at that corner) agrees on both
    from robust_phri.methods.simulation import corner_response

    r = implement(problem, "ioac", TABLE2[0][1], method="tustin", rate_hz=12.5, hold="zoh")
    ideal = problem.evaluator("ioac").stable_at(np.array([[3.2, 90.0]]), [[0.0, 0.0, 1210.0]])
    assert ideal[0]
    dt = 0.0004
    pulse = np.where(np.arange(int(3.0 / dt)) * dt < 0.1, 10.0, 0.0)
    assert not _corner_stable(problem, r.filter, (0.0, 0.0, 1210.0))
    assert corner_response(problem, r, pulse, dt, (0.0, 0.0, 1210.0)).diverged
    assert _corner_stable(problem, r.filter, (0.0, 0.0, 1010.0))
    assert not corner_response(problem, r, pulse, dt, (0.0, 0.0, 1010.0)).diverged


def test_sine_through_filter_matches_its_response():
    f = realise(FOAC(0.7), {"m_F": 5.8, "b_F": 71.0}, "oustaloup", T, 4,
                (2 * np.pi * 1e-2, 2 * np.pi * 50))
    for f_hz in (1.0, 10.0, 40.0):
        k = np.arange(int(40 / (f_hz * T)) + 2000)
        y = signal.sosfilt(f.sos(), np.sin(2 * np.pi * f_hz * k * T))
        h = f.response(np.array([2j * np.pi * f_hz]))[0]
        tail = k[-1000:]
        ref = np.abs(h) * np.sin(2 * np.pi * f_hz * tail * T + np.angle(h))
        # the transient of the slowest pole (band edge 0.01 Hz, time constant ~16 s) is left at ~1e-5
        np.testing.assert_allclose(y[-1000:], ref, atol=1e-4 * np.abs(h))


def test_euler_with_spring_is_the_robot_update():
    m, b, k = 3.2, 90.0, 50.0
    f = integer_filter("euler", T, m, b, k)
    force = np.random.default_rng(2).normal(size=60)
    v = x = 0.0
    out = []
    for F in force:
        v = v + T / m * (F - b * v - k * x)
        x = x + T * v
        out.append(v)
    np.testing.assert_allclose(signal.lfilter(f.num, f.den, force), out, rtol=1e-10, atol=1e-14)


def test_msd_auto_skips_euler_outside_cost_tolerance(problem):
    r = implement(problem, "msd", {"m_F": 3.2, "b_F": 90.0, "k_F": 50.0})
    assert [t[0] for t in r.tried] == ["euler", "tustin"] and r.filter.method == "tustin" and r.within


@pytest.mark.parametrize("method", ["backward_euler", "euler", "zoh"])
def test_ioac_table2_converges_with_rate(problem, method):
    st, params = problem.structure("ioac").structure, TABLE2[0][1]
    ideal, gaps = None, []
    for rate in (125, 1000):
        v = verify(problem, "ioac", params, realise(st, params, method, 1 / rate), hold="in_plant", ideal=ideal)
        ideal = v.ideal
        gaps.append((abs(v.delta_rho), abs(v.delta_cost)))
    assert gaps[1][0] < gaps[0][0] / 5 and gaps[1][1] < gaps[0][1] / 5 + 1e-3


def test_refined_oustaloup_within_stated_error_up_to_band_edges():
    # order 4 on 4 decades, over the whole band: |gain error| < 0.6 dB, phase error < 3.5 degrees
    # (the plain filter: 2 dB and 31 degrees at the edges); mid band < 0.05 dB
    from robust_phri.methods.implementation.oustaloup import refined_oustaloup_zpk

    band = (2 * np.pi * 0.01, 2 * np.pi * 100.0)
    for alpha in (0.4, 0.7):
        zs, ps, k = refined_oustaloup_zpk(alpha, 4, band)
        w = np.geomspace(*band, 201)
        s = 1j * w
        ratio = k * np.prod([(s - q) / (s - p) for q, p in zip(zs, ps)], axis=0) / s**alpha
        gain_db = np.abs(20 * np.log10(np.abs(ratio)))
        assert np.max(gain_db) < 0.6 and np.max(gain_db[80:120]) < 0.05
        assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 3.5


@pytest.mark.parametrize("name,params", TABLE2[1:])
def test_refined_oustaloup_at_125_hz_on_table2(problem, name, params):
    # the problem's own rate and band (1e-4 to 50 Hz): order 4 keeps rho and C of the Table II design
    r = implement(problem, name, params, method="oustaloup_refined", order=4)
    assert r.verification.stable and abs(r.verification.delta_rho) < 0.001 and abs(r.verification.delta_cost) < 0.005
