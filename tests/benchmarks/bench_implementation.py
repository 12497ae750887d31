"""Δρ, ΔC and stability of the paper's Table II designs implemented at 125–1000 Hz (issue 17).

    PYTHONPATH=. python tests/benchmarks/bench_implementation.py

prints one row per (design, method, order, rate): states, Δρ, ΔC, stable in every stability scenario.
The problem's [implementation] (hold = "in_plant", band 1e-4–50 Hz) is used; at other rates the
Oustaloup band's top is 0.4 × rate.
"""

import time

from robust_phri.methods.implementation import implement
from robust_phri.methods.problem.parse import load_problem

DESIGNS = [("ioac", {"m_F": 3.2, "b_F": 90.0}), ("foac-0.7", {"m_F": 5.8, "b_F": 71.0}),
           ("foac-0.4", {"m_F": 15.4, "b_F": 49.0})]


def main() -> None:
    p = load_problem("problems/aydin2020.toml")
    print(f"{'design':<10} {'method':<15} {'order':>6} {'rate':>6} {'states':>6} {'d_rho':>9} {'d_C':>9} stable")
    for name, params in DESIGNS:
        rows = ([("euler", None), ("backward_euler", None), ("zoh", None), ("tustin", None), ("auto", None)]
                if name == "ioac" else
                [("oustaloup", 2), ("oustaloup", 4), ("cfe", 5), ("grunwald", 1250), ("oustaloup_refined", 4),
                 ("cfe_al_alaoui", 5),
                 ("auto", None)])
        for rate in (125, 250, 500, 1000):
            for method, order in rows if rate == 125 else rows[1:2] + rows[3:4]:
                band = (1e-4, 0.4 * rate)
                o = order if method != "grunwald" else 10 * rate
                t = time.time()
                r = implement(p, name, params, rate_hz=rate, method=method, order=o, band_hz=band)
                v = r.verification
                print(f"{name:<10} {r.filter.method + (' (auto)' if method == 'auto' else ''):<15} "
                      f"{r.filter.order:>6} {rate:>6} {r.filter.n_states:>6} {v.delta_rho:>9.5f} "
                      f"{v.delta_cost:>9.4f} {v.stable}   [{time.time() - t:.2f} s]")


if __name__ == "__main__":
    main()
