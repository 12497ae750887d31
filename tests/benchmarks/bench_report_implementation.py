"""What the report's section "Implementation" adds to a whole run (issue 17).

    PYTHONPATH=. python tests/benchmarks/bench_report_implementation.py [OUT]

runs ``robust-phri run problems/aydin2020.toml --out OUT`` (default a temporary folder, never reports/) with
timers around the section's three parts: the figure's sweeps (``implementation_figure``), its drawing
(``draw_implementation``) and the table (``implementation_table``); prints the run's wall time and theirs.
"""

import sys
import tempfile
import time

import robust_phri.applications.report.implementation as impl
from robust_phri.applications.cli import main

TIMES: dict[str, float] = {}


def timed(name, fn):
    def run(*args, **kw):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kw)
        finally:
            TIMES[name] = TIMES.get(name, 0.0) + time.perf_counter() - t0
    return run


def main_() -> None:
    out = sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="bench_report_implementation_")
    impl.implementation_figure = timed("figure sweeps", impl.implementation_figure)
    impl.implementation_table = timed("table", impl.implementation_table)
    impl.draw_implementation = timed("figure drawing", impl.draw_implementation)
    t0 = time.perf_counter()
    rc = main(["run", "problems/aydin2020.toml", "--out", out, "--quiet"])
    total = time.perf_counter() - t0
    print(f"exit {rc}; run {total:.1f} s; section Implementation {sum(TIMES.values()):.2f} s: "
          + ", ".join(f"{k} {v:.2f} s" for k, v in TIMES.items()))


if __name__ == "__main__":
    main_()
