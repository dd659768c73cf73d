"""Derivatives of ``tj.simulate``: compile and run time of each RK4 layout.

``tj.simulate`` takes its values from the four inlined RK4 stages and its derivatives
through a ``custom_jvp`` rule that differentiates the stage-loop program (one copy of the
vector field; docs/model.md §7.7). This compares, in one process on the paper case
(float64, the full trajectory):

* values, a forward-mode Jacobian over 4 manoeuvre inputs (``jit(jacfwd)``) and a
  reverse-mode gradient of one wheel's wear (``jit(grad)``),
* for the program with the stages inlined throughout (what ``simulate`` differentiated
  before), with the stage loop throughout, and as shipped (``_simulate_core``),

and checks that the three give the same values and derivatives to rounding.

Run:  python -m benchmarks.derivatives [--dt 0.002]
Exit status: 0 (the derivatives agree to 1e-9 relative), 1 (they do not).
"""

from __future__ import annotations

import argparse
import sys

import jax
import jax.numpy as jnp
import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=2e-3, help="RK4 step [s] (default 0.002)")
    ap.add_argument("--reps", type=int, default=5, help="timed calls per program (default 5)")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    import twqd_jax as tj
    from twqd_jax._simulate import _simulate_core, _simulate_impl

    from .run import median_time, paper_case, timed_compile

    params, man0, table = paper_case()
    dt = jnp.asarray(args.dt)
    n_steps = int(np.ceil(7.0 / args.dt))
    x0 = jnp.asarray([20.0, 700.0, 450.0, -1.5])  # v0, front and rear torque, steering

    variants = {
        "stages inlined": lambda p, m: _simulate_impl(p, m, table, dt, n_steps),
        "stage loop": lambda p, m: _simulate_impl(p, m, table, dt, n_steps, stage_loop=True),
        "shipped (custom_jvp)": lambda p, m: _simulate_core(p, m, table, dt, n_steps,
                                                         np.int32(n_steps)),
    }
    rows, results = [], {}
    for name, sim in variants.items():

        def outputs(x, sim=sim):
            m = tj.Maneuver(x[0], x[3], x[1], x[2], man0.ramp_time)
            tr = sim(params, m)
            return jnp.concatenate([tr.wear[-1] * 1e6, tr.stopping_distance[None]])

        programs = {
            "values": jax.jit(outputs),
            "jacfwd, 4 inputs": jax.jit(jax.jacfwd(outputs)),
            "grad of one wear": jax.jit(jax.grad(lambda x, f=outputs: f(x)[0])),
        }
        for prog, fn in programs.items():
            compiled, t_c = timed_compile(fn, x0)
            t_r = median_time(lambda c=compiled: c(x0), reps=args.reps)
            results[name, prog] = np.asarray(compiled(x0))
            rows.append((name, prog, t_c, t_r))
            print(f"{name:22s} {prog:18s} compile {t_c:6.1f} s   run {t_r * 1e3:8.1f} ms",
                  flush=True)  # fmt: skip
    worst = 0.0
    for prog in ("values", "jacfwd, 4 inputs", "grad of one wear"):
        ref = results["stages inlined", prog]
        for name in variants:
            d = np.max(np.abs(results[name, prog] - ref)) / np.max(np.abs(ref))
            worst = max(worst, float(d))
    print(f"\nlargest relative difference from the inlined program: {worst:.1e}")
    print("\n| program | " + " | ".join(f"{n}: compile / run" for n in variants) + " |")
    print("|---|" + "---|" * len(variants))
    for prog in ("values", "jacfwd, 4 inputs", "grad of one wear"):
        cells = [f"{t_c:.1f} s / {t_r * 1e3:.1f} ms" for n, p, t_c, t_r in rows if p == prog]
        print(f"| {prog} | " + " | ".join(cells) + " |")
    return 0 if worst < 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
