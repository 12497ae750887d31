"""robust-phri implement: the API's result, the CLI, the written files and the generated Python and C code."""

import json
import shutil
import subprocess

import numpy as np
import pytest
from scipy import signal

from robust_phri.applications.cli import main
from robust_phri.applications.codegen import c_header, python_class, write_implementation
from robust_phri.methods.implementation import implement, realise
from robust_phri.methods.problem.parse import load_problem
from robust_phri.model.structures.foac import FOAC
from robust_phri.model.structures.ioac import IOAC

PROBLEM = "problems/aydin2020.toml"
T = 1 / 125


@pytest.fixture(scope="module")
def problem():
    return load_problem(PROBLEM)


def _load_class(src):
    ns = {}
    exec(compile(src, "controller.py", "exec"), ns)
    return ns["AdmittanceController"]


FILTERS = {
    "ioac-zoh": lambda: realise(IOAC(), {"m_F": 3.2, "b_F": 90.0}, "zoh", T),
    "foac-oustaloup": lambda: realise(FOAC(0.4), {"m_F": 15.4, "b_F": 49.0}, "oustaloup", T, 4,
                                      (2 * np.pi * 1e-4, 2 * np.pi * 50)),
    "foac-grunwald": lambda: realise(FOAC(0.7), {"m_F": 5.8, "b_F": 71.0}, "grunwald", T, 300),
}


@pytest.mark.parametrize("key", sorted(FILTERS))
def test_python_class_equals_lfilter(key):
    f = FILTERS[key]()
    cls = _load_class(python_class(f))
    force = np.random.default_rng(3).normal(scale=10.0, size=400)
    c = cls()
    out = np.array([c.step(x) for x in force])
    # SOS filters against scipy's sosfilt (their b/a can be ill-conditioned), long GL against lfilter
    ref = signal.sosfilt(f.sos(), force) if f.n_states <= 64 else signal.lfilter(f.num, f.den, force)
    np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(ref)))
    c.reset()
    assert c.step(force[0]) == out[0]


@pytest.mark.parametrize("key", sorted(FILTERS))
def test_c_header_equals_python_class(tmp_path, key):
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no C compiler (cc, gcc or clang) on PATH")
    f = FILTERS[key]()
    (tmp_path / "controller.h").write_text(c_header(f))
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "controller.h"\n'
        "int main(void) { rphri_state s; rphri_reset(&s); double x;\n"
        '  while (scanf("%lf", &x) == 1) printf("%.17g\\n", rphri_step(&s, x)); return 0; }\n')
    exe = tmp_path / "ctrl"
    subprocess.run([cc, "-std=c99", "-O2", "-ffp-contract=off", "-o", str(exe), str(tmp_path / "main.c")],
                   check=True, capture_output=True)
    force = np.random.default_rng(5).normal(scale=10.0, size=300)
    res = subprocess.run([str(exe)], input="\n".join(f"{x:.17g}" for x in force), capture_output=True,
                         text=True, check=True)
    c_out = np.array([float(v) for v in res.stdout.split()])
    ctrl = _load_class(python_class(f))()
    py_out = np.array([ctrl.step(x) for x in force])
    np.testing.assert_allclose(c_out, py_out, rtol=1e-12, atol=1e-12 * np.max(np.abs(py_out)))


def test_sos_and_state_space_of_oustaloup_give_its_response():
    f = FILTERS["foac-oustaloup"]()
    w = np.geomspace(1e-3, 0.99 * np.pi / T, 50)
    _, h = signal.sosfreqz(f.sos(), worN=w * T)
    # poles within 2e-5 of z = 1 (band edge 1e-4 Hz at 125 Hz): coefficient rounding gives ~1e-7 relative
    np.testing.assert_allclose(h, f.response(1j * w), rtol=1e-6)
    a, b, c, d = f.state_space()
    z = np.exp(1j * w * T)
    h_ss = np.array([(c @ np.linalg.solve(zz * np.eye(a.shape[0]) - a, b) + d)[0, 0] for zz in z])
    np.testing.assert_allclose(h_ss, f.response(1j * w), rtol=1e-6)


def test_implement_writes_outputs(problem, tmp_path):
    res = implement(problem, "ioac", {"m_F": 3.2, "b_F": 90.0}, method="tustin")
    assert res.within and res.filter.method == "tustin"
    paths = write_implementation(res, tmp_path)
    assert {p.name for p in paths} == {"controller.json", "frequency_response.csv", "bode.png",
                                       "controller.py", "controller.h"}
    data = json.loads((tmp_path / "controller.json").read_text())
    assert data["rate_hz"] == 125.0 and data["filter"]["sos"] and data["verification"]["delta_rho"] is not None
    gl = implement(problem, "foac-0.7", {"m_F": 5.8, "b_F": 71.0}, method="grunwald", order=50).filter.to_dict()
    assert len(gl["gl_weights"]) == 51 and gl["gl_weights"][0] == 1.0 and "sos" in gl
    fr = np.loadtxt(tmp_path / "frequency_response.csv", delimiter=",", skiprows=1)
    assert fr[0, 1] == pytest.approx(fr[0, 3], rel=1e-3)  # ideal = implemented at low frequency


def test_implement_auto_picks_cheapest_within(problem):
    res = implement(problem, "foac-0.4", {"m_F": 15.4, "b_F": 49.0})
    assert res.within and res.tried
    states = [t[2] for t in res.tried]
    assert states == sorted(states) and res.filter.n_states == states[-1]
    assert all(not (t[5] and abs(t[3]) <= 0.005 and abs(t[4]) <= 0.1) for t in res.tried[:-1])


def test_cli_implement_json_and_unstable_exit(capsys):
    assert main(["implement", PROBLEM, "--structure", "ioac", "--param", "m_F=3.2", "--param", "b_F=90",
                 "--method", "tustin", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["method"] == "tustin" and data["within_tolerances"]
    # explicit Euler at 10 Hz: the filter itself is unstable (pole 1 - b T/m = -1.8)
    assert main(["implement", PROBLEM, "--structure", "ioac", "--param", "m_F=3.2", "--param", "b_F=90",
                 "--method", "euler", "--rate-hz", "10"]) == 1
    assert "unstable" in capsys.readouterr().err
    # explicit Euler at 125 Hz: stable, |ΔC| = 0.149 > 0.1: said on stderr, exit 0 (the user's choice)
    assert main(["implement", PROBLEM, "--structure", "ioac", "--param", "m_F=3.2", "--param", "b_F=90",
                 "--method", "euler"]) == 0
    assert "outside the tolerances" in capsys.readouterr().err


@pytest.mark.parametrize("args,flag", [(["--rate-hz", "-1"], "--rate-hz"), (["--rate-hz", "nan"], "--rate-hz"),
                                       (["--order", "0"], "--order"), (["--method", "magic"], "--method")])
def test_cli_implement_bad_input(capsys, args, flag):
    assert main(["implement", PROBLEM, "--structure", "ioac", "--param", "m_F=3.2", "--param", "b_F=90",
                 *args]) == 2
    err = capsys.readouterr().err.strip()
    assert flag in err and len(err.splitlines()) == 1


def test_api_bad_input(problem):
    with pytest.raises(ValueError, match="rate_hz"):
        implement(problem, "ioac", {"m_F": 3.2, "b_F": 90.0}, rate_hz=0.0)
    with pytest.raises(ValueError, match="params"):
        implement(problem, "ioac", {"m_F": 3.2})


@pytest.mark.parametrize("path,params", [("problems/aydin2020_frd.toml", {"m_F": 3.2, "b_F": 90.0}),
                                         ("problems/exo_unstable.toml", {"m_F": 6.2, "b_F": 305.0})])
def test_frd_and_unstable_plants_tend_to_the_ideal(path, params):
    # a frequency-response plant and one with an open-loop RHP pole: the default hold = "zoh" adds T/2,
    # and Δρ, ΔC fall with the rate
    p = load_problem(path)
    gaps = []
    for rate in (125.0, 2000.0):
        r = implement(p, "ioac", params, rate_hz=rate, method="tustin")
        assert r.verification.ideal["stable"] and r.verification.stable
        gaps.append(abs(r.verification.delta_rho))
    assert gaps[1] < gaps[0] / 8 and gaps[1] < 0.003
