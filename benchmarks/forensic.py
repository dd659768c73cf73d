"""Forensic validation: the reconstruction on marks the fitted model did not make.

Runs :func:`inverse._validation.validation_case` cases (truth at 0.5 ms, mass, friction
and wear law drawn from the default priors, CG and tire stiffness off by up to 10%, a
random pedal ramp, 5% noise correlated along the marks) and reports against the targets
of docs/model.md §8.15: the 95% interval of v0 covers the truth in ≥ 90% of the cases,
the median |v0 error| is below 3%, impact cases with an impact-speed prior (sd 2 m/s)
are within 5%, and an impact case fitted as a stop gets the misfit warning.

Run:  python -m benchmarks.forensic [--rest N] [--impact N] [--seed0 S]
Exit status: 0 every target met, 1 a target missed.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rest", type=int, default=40, help="cases that end at rest (default 40)")
    ap.add_argument("--impact", type=int, default=10, help="impact cases (default 10)")
    ap.add_argument("--seed0", type=int, default=0, help="first seed (default 0)")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    import twqd_jax as tj

    from inverse._validation import check_case

    params = tj.default_params()
    rows = []
    t0 = time.perf_counter()
    plan = [(args.seed0 + i, False) for i in range(args.rest)]
    plan += [(args.seed0 + 500 + i, True) for i in range(args.impact)]
    for seed, impact in plan:
        r = check_case(seed, params, impact=impact)
        rows.append(r)
        print(f"[{time.perf_counter() - t0:7.1f} s] case {seed}{' impact' if impact else ''}: "
              f"v0 {r['v0']:.2f} m/s, estimate {r['est']:.2f} ± {r['std']:.2f} "
              f"[{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}] ({100 * r['err']:+.2f}%), "
              f"{'covered' if r['covered'] else 'NOT covered'}"
              f"{'' if r['explained'] else ', misfit warned'}", flush=True)  # fmt: skip
    rest = [r for r in rows if not r["impact"]]
    imp = [r for r in rows if r["impact"]]
    ok = True
    if rest:
        cov = np.mean([r["covered"] for r in rest])
        med = np.median([abs(r["err"]) for r in rest])
        ok &= cov >= 0.9 and med < 0.03
        print(f"rest cases: coverage of the 95% interval {cov:.0%} (target >= 90%), "
              f"median |v0 error| {100 * med:.2f}% (target < 3%)")  # fmt: skip
    if imp:
        within = np.mean([abs(r["err"]) < 0.05 for r in imp])
        ok &= within == 1.0
        print(f"impact cases with an impact-speed prior (sd 2 m/s): {within:.0%} within 5% "
              f"(target 100%); coverage {np.mean([r['covered'] for r in imp]):.0%}")  # fmt: skip
        warned = check_case(args.seed0 + 500, params, impact=True, fit_rest=True)
        ok &= not warned["explained"]
        print(f"impact case fitted as a stop: misfit warning {'given' if not warned['explained'] else 'MISSING'}")
    print("all targets met" if ok else "a target is MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
