"""Differential run of the box mode (issue 16): the metrics of fixed designs in this tree against another tree's.

Run:  python tests/benchmarks/diff_box.py OUT.npz            (evaluate with the tree on sys.path / PYTHONPATH)
      python tests/benchmarks/diff_box.py --compare OLD.npz NEW.npz

For every problem of ``problems/`` and every structure, ``worst_case = "box"``,
evaluates 1100 random in-bound designs and adversarial ones (negative, 0,
1e-300 … 1e150, NaN in one or all parameters but α) in one batch (the general
path, its kernels parallel) and 24 of them one by one (the fused small-batch
path), and stores every metric.  ``--compare`` prints the largest relative change of ρ
(``min_return_difference``, where both are finite) and every row whose
verdicts (``stable``, ``marginal``, ``rhp_poles``, ``stable_<group>``,
ρ being NaN or infinite) or C differ, with its design.  Not collected by pytest.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ADVERSARIAL = (-1.0, 0.0, 1e-300, 1e-150, 1e-30, 1e30, 1e150, np.nan)


def designs(structure, n: int = 1100, seed: int = 11) -> np.ndarray:
    """Random in-bound designs, then the adversarial values in every parameter and in each one alone."""
    lo = np.array([p.lower for p in structure.parameters])
    hi = np.array([p.upper for p in structure.parameters])
    rng = np.random.default_rng(seed)
    theta = lo + (hi - lo) * rng.random((n, lo.size))
    rows = [theta]
    # α has a domain the structures check (a one-line error, not metrics): it stays in bounds
    free = [k for k, p in enumerate(structure.parameters) if p.name != "alpha"]
    for v in ADVERSARIAL:
        t = theta[:1].copy()
        t[:, free] = v
        rows.append(t)
        for k in free:
            t = theta[:3].copy()
            t[:, k] = v
            rows.append(t)
    return np.vstack(rows)


def evaluate(out: Path) -> None:
    import robust_phri as rp

    store = {}
    # the problems of the tree being evaluated (the script may be run from a copy)
    for path in sorted((Path(rp.__file__).resolve().parents[1] / "problems").glob("*.toml")):
        try:
            pb = rp.load_problem(path).with_worst_case("box")
        except Exception as exc:  # a problem the box mode does not take (e.g. no corners)
            print(f"{path.name}: skipped ({exc})")
            continue
        for sid in pb.structures:
            ev = pb.evaluator(sid)
            theta = designs(pb.structure(sid))
            batch = ev.evaluate(theta)
            pick = np.r_[0:12, theta.shape[0] - 12 : theta.shape[0]]
            single = [pb.evaluator(sid).evaluate(theta[j][None]) for j in pick]
            key = f"{path.stem}/{sid}"
            store[key + "/theta"] = theta
            for name, v in batch.items():
                store[f"{key}/batch/{name}"] = np.asarray(v)
                store[f"{key}/single/{name}"] = np.concatenate([np.asarray(s[name]) for s in single])
            store[key + "/single/theta"] = theta[pick]
            print(f"{key}: {theta.shape[0]} designs")
    np.savez(out, **store)


def compare(old_path: Path, new_path: Path) -> int:
    old, new = np.load(old_path), np.load(new_path)
    worst, where, changes = 0.0, "", []
    for name in sorted(old.files):
        if "/batch/" not in name and "/single/" not in name or name.endswith("/theta"):
            continue
        a, b = old[name], new[name]
        key, mode, metric = name.rsplit("/", 2)
        theta = old[key + ("/theta" if mode == "batch" else "/single/theta")]
        if metric.startswith(("min_return_difference", "vector_margin")):  # ρ (per plant: "@<plant>")
            both = np.isfinite(a) & np.isfinite(b)
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = np.where(both, np.abs(b - a) / np.maximum(np.abs(a), np.finfo(float).tiny), 0.0)
            if rel.max(initial=0.0) > worst:
                j = int(np.argmax(rel))
                worst, where = float(rel[j]), f"{name} row {j} theta={theta[j].tolist()} old={a[j]!r} new={b[j]!r}"
            odd = np.flatnonzero((np.isnan(a) != np.isnan(b)) | (np.isinf(a) != np.isinf(b)))
            changes += [f"{name} row {j}: {a[j]!r} -> {b[j]!r}, theta={theta[j].tolist()}" for j in odd]
        else:
            diff = np.flatnonzero(~((a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f" else a == b))
            changes += [f"{name} row {j}: {a[j]!r} -> {b[j]!r}, theta={theta[j].tolist()}" for j in diff]
    print(f"largest relative change of rho: {worst:.3e} ({where})")
    print(f"verdict changes: {len(changes)}")
    for c in changes:
        print("  " + c)
    return 0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", nargs="?")
    ap.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"))
    args = ap.parse_args()
    if args.compare:
        sys.exit(compare(Path(args.compare[0]), Path(args.compare[1])))
    evaluate(Path(args.out))


if __name__ == "__main__":
    main()
