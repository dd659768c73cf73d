"""The benchmark suite and its speed targets: ``python -m benchmarks [--quick]``.

Runs every figure, prints a table and writes ``benchmarks/RESULTS.md``. Like is compared
with like:

* **one scenario** — a work–precision table of the paper's case (float64, the full
  trajectory): ``tj.simulate`` (fixed-step RK4) at several steps, the Numba port of the
  same right-hand side and RK4 loop (:mod:`benchmarks.numba_port`) at the same steps, SciPy
  RK45 and LSODA on the NumPy port (:mod:`benchmarks.reference_numpy`) and diffrax Tsit5
  (optional peer) at several tolerances; the error of each against ``tj.simulate`` at
  0.25 ms, and the accuracy-matched ratios (fastest run within 0.1% of each method);
* **sweeps, as a user gets them** — ``tj.simulate``, ``tj.sweep`` (the narrow design of
  earlier benchmarks and a wide one) and ``twqd sweep`` timed in a fresh Python process
  with a clean environment (no XLA flags or device settings of the benchmark's own), with
  the share of scenarios within 0.1% of a 0.25 ms float64 run on a subsample;
* Jacobians and gradients of reconstruction residuals, their memory, and ``twqd
  reconstruct`` cold and warm (fresh processes).

Timing method: JAX figures as the public call is used (first call, compile included,
reported separately; then the median of several calls, each ended with
``jax.block_until_ready``); ``.lower(...).compile()`` where a compile is timed by itself.
Numba: the kernels' first call (compile) reported separately, then the median of 5 runs.
NumPy/SciPy: the median of several runs (no compile). The machine is shared; compare
ratios measured in one run.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # float64 figures; float32 ones ask for it

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import twqd_jax as tj  # noqa: E402
from twqd_jax import GATE_DONE, friction_table, initial_state  # noqa: E402
from twqd_jax import _integrate  # noqa: E402
from twqd_jax._simulate import _as_dtype, _simulate_core, _simulate_jit  # noqa: E402

from . import reference_numpy as ref  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
PAPER = dict(v0=20.0, steering_wheel_angle=-1.5, brake_torque_front=700.0,
             brake_torque_rear=450.0)  # fmt: skip
DT = 1e-3
DURATION = 6.0  # s: fixed horizon of the gradient, Jacobian and memory figures
N_STEPS = int(round(DURATION / DT))
REPS = 5
NA = "not available"

# work–precision (one scenario, float64, full trajectory)
REF_DT = 0.25e-3  # s, the reference run of tj.simulate
WP_STEPS = (0.5e-3, 1e-3, 2e-3, 4e-3, 5e-3, 8e-3, 10e-3)
WP_STEPS_QUICK = (1e-3, 2e-3, 4e-3, 5e-3, 10e-3)
WP_RTOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
WP_RTOLS_QUICK = (1e-6, 1e-7, 1e-8)
ATOL_PER_RTOL = 1e-2  # adaptive solvers: atol = rtol × this
ACCURACY = 1e-3  # "within 0.1%"
AGREE = 1e-9  # the Numba port and tj.simulate at the same step: same scheme, rounding only

# sweep designs: the narrow one of earlier benchmarks and a wide one
DESIGNS = {
    "narrow": dict(bounds={"v0": (15.0, 20.0), "steering_wheel_angle": (-1.5, -1.0)},
                   method="uniform", seed=0,
                   text="v0 15–20 m/s, steering −1.5…−1 rad, uniform random"),
    "wide": dict(bounds={"v0": (12.0, 32.0), "steering_wheel_angle": (-2.0, 2.0)},
                 method="lhs", seed=0, text="v0 12–32 m/s, steering −2…2 rad, Latin hypercube"),
}  # fmt: skip
SWEEP_N = 10_000
SWEEP_N_QUICK = 500
SWEEP_REPS = 3  # warm calls of each user sweep; the median is the throughput
SUBSAMPLE = 200
SUBSAMPLE_QUICK = 100

# the targets (text, threshold); evaluated in evaluate_targets
TARGETS = {
    "t1": "one scenario (paper case, float64, full trajectory): ≥ 40× faster than SciPy RK45 "
          "at equal accuracy (fastest run of each within 0.1%) and within 3× of the Numba "
          "port at the same step",
    "t2": "sweeps as a user gets them (fresh process, float32, 10 000 scenarios): ≥ 3 000 "
          "scen/s narrow design, ≥ 2 000 scen/s wide design, ≥ 99% of scenarios within 0.1% "
          "of a 0.25 ms run",
    "t3": "twqd reconstruct on the example: < 6 s cold, < 0.7 s warm",
    "t4": "residual Jacobian for 4 unknowns ≤ 3× one forward run",
    "t5": "reverse-mode gradient ≤ 4× one forward run",
}  # fmt: skip


# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------
def median_time(fn, reps=REPS, warmup=True):
    """Median wall time [s] of ``fn()`` over ``reps`` runs, each blocked until ready."""
    if warmup:
        jax.block_until_ready(fn())
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def first_and_median(fn, reps):
    """(first-call seconds, median of ``reps`` further calls, last result) of ``fn()``."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
    return first, statistics.median(ts), out


def timed_compile(jitted, *args, **kwargs):
    """(compiled, seconds) of ``jitted.lower(*args).compile()`` (trace + lower + compile)."""
    t0 = time.perf_counter()
    compiled = jitted.lower(*args, **kwargs).compile()
    return compiled, time.perf_counter() - t0


def paper_case(dtype=jnp.float64):
    params = _as_dtype(tj.default_params(dtype=dtype), dtype)
    man = _as_dtype(tj.Maneuver(**PAPER), dtype)
    return params, man, friction_table(params)


def _short(e, n=160):
    return f"{type(e).__name__}: {str(e).strip().splitlines()[-1] if str(e).strip() else ''}"[:n]


class Stages:
    """Wall time of each section of the suite (printed as it starts; kept for the report)."""

    def __init__(self):
        self.times, self._name, self._t = [], None, 0.0

    def start(self, name):
        self.stop()
        self._name, self._t = name, time.perf_counter()
        print(f"{name} ...", flush=True)

    def stop(self):
        if self._name is not None:
            self.times.append((self._name, time.perf_counter() - self._t))
            print(f"  [{self._name}: {self.times[-1][1]:.0f} s]", flush=True)
        self._name = None


class Table:
    """Rows of (section, figure, value, unit, note)."""

    def __init__(self):
        self.rows = []

    def add(self, section, figure, value, unit="", note=""):
        self.rows.append((section, figure, value, unit, note))
        print(f"  {section:10s} {figure:58s} {_fmt(value):>12s} {unit:10s} {note}", flush=True)

    def get(self, section, figure):
        for s, f, v, _, _ in self.rows:
            if s == section and f == figure:
                return v
        return None


def _fmt(v):
    if v is None:
        return NA
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return f"{v:,}"
    av = abs(v)
    if av == 0:
        return "0"
    if av >= 100:
        return f"{v:,.0f}"
    if av >= 1:
        return f"{v:.2f}"
    return f"{v:.3g}"


def _fmt_err(e):
    return "—" if e is None or not math.isfinite(e) else f"{e:.1e}"


# ---------------------------------------------------------------------------------------
# errors against the reference run: scalars and the deposit profile along each mark
# ---------------------------------------------------------------------------------------
def profile_of_trajectory(traj):
    """What the error is measured on, from a :class:`~twqd_jax.Trajectory`."""
    return dict(distance=float(traj.stopping_distance), stop_time=float(traj.stop_time),
                wear=np.asarray(traj.wear[-1], float), path=np.asarray(traj.path_length, float),
                deposit=np.asarray(traj.deposit, float))  # fmt: skip


def _resample(path, deposit, grid):
    """Deposit [kg/m] of one wheel resampled linearly at the path positions ``grid`` [m]
    (rows where the path does not advance, after the stop, are dropped)."""
    keep = np.concatenate([[True], np.diff(path) > 0])
    return np.interp(grid, path[keep], deposit[keep])


def _latch_ode_field(params, man):
    """The model's vector field for adaptive peers (diffrax): the latched rates with the
    latch as its ODE ℓ' = ℓ/τ_g · log σ(·), the limit dt → 0 of the step's update."""
    table = friction_table(params)
    veh = params.vehicle

    def vector_field(t, state, args):
        d, _ = tj.apply_latch(*tj.derivatives(state, t, man, params, table), state.gate)
        speed = jnp.sqrt(state.u**2 + state.v**2 + 1e-6)
        rate = state.gate / 0.01 * jax.nn.log_sigmoid((speed - veh.v_stop) / veh.v_gate)
        return d.replace(gate=rate)

    return vector_field


def errors(reference, run):
    """Relative errors of ``run`` against ``reference``: stopping distance, stop time, the
    largest over the wheels of total wear, and the deposit profile (per wheel, the L∞
    difference between the run's deposit at its own samples of the wheel's path, 0 … 99%
    of the reference's mark, and the fine reference interpolated there, over the
    reference's peak; the largest over the wheels); ``max`` is the largest of the four.
    The run is compared at its own samples: resampling a coarse run linearly onto a common
    grid would add an O((v·dt)²) interpolation error (≈ 1e-3 at 5 ms) that is not an error
    of the integration."""
    e = dict(
        distance=abs(run["distance"] - reference["distance"]) / abs(reference["distance"]),
        stop_time=abs(run["stop_time"] - reference["stop_time"]) / abs(reference["stop_time"]),
        wear=float(np.max(np.abs(run["wear"] - reference["wear"]) / np.abs(reference["wear"]))),
    )
    dep = 0.0
    for w in range(4):
        s_run = np.asarray(run["path"][:, w])
        keep = s_run <= 0.99 * reference["path"][-1, w]
        grid = s_run[keep]
        a = _resample(reference["path"][:, w], reference["deposit"][:, w], grid)
        b = np.asarray(run["deposit"][:, w])[keep]
        dep = max(dep, float(np.max(np.abs(b - a)) / np.max(np.abs(a))))
    e["deposit"] = dep
    e["max"] = max(e.values()) if all(math.isfinite(v) for v in e.values()) else math.inf
    return e


def _deposit_numpy(model, ts, ys):
    """Latched deposit per metre (n, 4) [kg/m] at the states ``ys`` (n, N) of an adaptive
    run, from the NumPy port: the latched wear rate d(wear)/dt over √(|V_i|² + v_ε²)."""
    veh = model.veh
    xs = np.array([veh.a, veh.a, -veh.b, -veh.b])
    yw = np.array([0.5 * veh.t_f, -0.5 * veh.t_f, 0.5 * veh.t_r, -0.5 * veh.t_r])
    out = np.empty((len(ts), 4))
    S = ref.SLICES
    for k, (t, y) in enumerate(zip(ts, ys)):
        d = ref.rhs(t, y, model)
        u, v, r = y[S["u"]], y[S["v"]], y[S["r"]]
        ws = np.sqrt((u - yw * r) ** 2 + (v + xs * r) ** 2 + ref.SPEED_EPS**2)
        out[k] = d[S["wear"]] / np.sqrt(ws**2 + model.rub.v_eps_deposit**2)
    return out


def _ivp_profile(sol, deposit):
    S = ref.SLICES
    y = sol.y[:, -1]
    return dict(distance=float(y[S["distance"]]), stop_time=float(y[S["moving_time"]]),
                wear=y[S["wear"]].copy(), path=sol.y[S["path"]].T.copy(),
                deposit=deposit)  # fmt: skip


def _solve_ivp(f, y0, duration, method, rtol):
    """``solve_ivp`` as a user calls it: the latch as an ODE state, a terminal event at
    ℓ = 1e-6 (from then on the vehicle is frozen), output at the solver's own steps."""
    from scipy.integrate import solve_ivp

    def stopped(t, y):
        return y[ref.SLICES["gate"]] - ref.GATE_EVENT

    stopped.terminal = True
    stopped.direction = -1
    sol = solve_ivp(f, (0.0, duration), y0, method=method, rtol=rtol,
                    atol=rtol * ATOL_PER_RTOL, events=stopped)  # fmt: skip
    if sol.status < 0:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return sol


# ---------------------------------------------------------------------------------------
# 1. one scenario: the work–precision table
# ---------------------------------------------------------------------------------------
class WorkPrecision:
    """Rows of the work–precision table: method, setting, time [s] (median, as the user
    runs it), first call [s] (compile included, where there is one), work (steps or RHS
    evaluations), errors (see :func:`errors`) and a note."""

    def __init__(self, reference, ref_note):
        self.reference = reference
        self.ref_note = ref_note
        self.rows = []

    def add(self, method, setting, t, first=None, work="", errs=None, note=""):
        row = dict(method=method, setting=setting, time=t, first=first, work=work, errs=errs,
                   note=note)  # fmt: skip
        self.rows.append(row)
        e = "—" if errs is None else _fmt_err(errs["max"])
        ts = NA if t is None else f"{t * 1e3:9.2f} ms"
        print(f"  wp         {method:34s} {setting:16s} {ts:>12s}  err {e}  {note}", flush=True)
        return row

    def of(self, method):
        return [r for r in self.rows if r["method"] == method]

    def fastest_within(self, method, tol=ACCURACY):
        """The fastest row of ``method`` whose largest error is within ``tol``, or None."""
        ok = [r for r in self.of(method) if r["errs"] is not None and r["time"] is not None
              and r["errs"]["max"] <= tol]  # fmt: skip
        return min(ok, key=lambda r: r["time"]) if ok else None

    def at(self, method, setting):
        for r in self.of(method):
            if r["setting"] == setting:
                return r
        return None


RK4_JAX = "twqd_jax RK4 (tj.simulate)"
RK4_NUMBA = "Numba RK4 (benchmarks/numba_port.py)"
RK45_NUMPY = "SciPy RK45, NumPy RHS"
LSODA_NUMPY = "SciPy LSODA, NumPy RHS"
RK45_NUMBA = "SciPy RK45, Numba RHS"
TSIT5 = "diffrax Tsit5 (PID)"


def _step_label(dt):
    return f"dt {dt * 1e3:g} ms"


def _steps_integrated(traj):
    """(steps tj.simulate integrated, steps of the horizon): the steps until the latch
    closed, rounded up to the loop's blocks (``_integrate.BLOCK`` steps; the blocks after
    the stop are skipped)."""
    n_total = int(traj.t.shape[0]) - 1
    moving = int(np.sum(np.asarray(traj.moving) > GATE_DONE))
    block = int(getattr(_integrate, "BLOCK", 1))
    return min(n_total, block * math.ceil(moving / block)), n_total


def bench_reference(quick):
    """tj.simulate of the paper case at REF_DT: the reference of every error."""
    params = tj.default_params(dtype=jnp.float64)
    man = tj.Maneuver(**PAPER)
    horizon = tj.default_duration(params, man)
    t0 = time.perf_counter()
    traj = jax.block_until_ready(tj.simulate(params, man, dt=REF_DT))
    first = time.perf_counter() - t0
    note = (f"tj.simulate at {REF_DT * 1e3:g} ms, float64, default horizon {horizon:g} s "
            f"(first call {first:.1f} s); stop at {float(traj.stop_time):.3f} s, "
            f"{float(traj.stopping_distance):.3f} m")  # fmt: skip
    return WorkPrecision(profile_of_trajectory(traj), note), params, man, horizon


def bench_rk4_jax(wp, params, man, steps, reps):
    """tj.simulate (the public call, default horizon) at each step."""
    out = {}
    for dt in steps:
        first, t, traj = first_and_median(lambda: tj.simulate(params, man, dt=dt), reps)
        n_run, n_total = _steps_integrated(traj)
        wp.add(RK4_JAX, _step_label(dt), t, first, f"{n_run:,} of {n_total:,} steps",
               errors(wp.reference, profile_of_trajectory(traj)))  # fmt: skip
        out[dt] = dict(time=t, first=first, traj=traj, n_run=n_run, n_total=n_total)
    return out


def bench_simulate(tab, quick, params, man, horizon, jax_runs):
    """Per-step figures of tj.simulate at 1 ms, the recompilation check and (full mode)
    the compile time by itself."""
    r = jax_runs.get(DT)
    if r is None:
        return {}
    tab.add("simulate", f"tj.simulate, paper case, 1 ms, default horizon {horizon:g} s",
            r["time"] * 1e3, "ms", f"full Trajectory; median of calls; first call incl. compile "
            f"{r['first']:.1f} s")  # fmt: skip
    tab.add("simulate", "steps integrated (the blocks after the stop are skipped)", r["n_run"],
            "", f"of {r['n_total']:,}; stop at {float(r['traj'].stop_time):.3f} s")  # fmt: skip
    tab.add("simulate", "per RK4 step", r["time"] / r["n_run"] * 1e6, "µs",
            "run / steps integrated")  # fmt: skip
    tab.add("simulate", "per right-hand-side evaluation", r["time"] / r["n_run"] / 4 * 1e6, "µs")
    # recompilation: only values change (same horizon, so the same static step count)
    try:
        before = _simulate_jit._cache_size()
        tj.simulate(tj.default_params(mu_scale=0.9, m=1600.0, dtype=jnp.float64),
                    tj.Maneuver(18.0, -1.0, 650.0, 400.0), duration=horizon)  # fmt: skip
        recompiled = _simulate_jit._cache_size() != before
        tab.add("simulate", "recompiled when only values change", recompiled)
    except Exception as e:
        recompiled = None
        tab.add("simulate", "recompiled when only values change", NA, "", _short(e))
    out = dict(t_run=r["time"], first=r["first"], recompiled=recompiled)
    if not quick:
        p, m, table = paper_case()
        n = int(math.ceil(horizon / DT - 1e-9))
        _, t_compile = timed_compile(_simulate_jit, p, m, table, jnp.asarray(DT),
                                     n_steps=tj.steps_bucket(n), limit=np.int32(n))  # fmt: skip
        tab.add("simulate", f"compile by itself (lower + compile), {n} steps", t_compile, "s")
        out["t_compile"] = t_compile
    return out


def bench_numba(tab, wp, params, man, horizon, steps, jax_runs):
    """The Numba port: compile, agreement with tj.simulate and with the NumPy port's
    right-hand side, then the port at every step of the table."""
    out = dict(ok=False, numpy_rhs_ok=None, numpy_rhs_note="")
    if importlib.util.find_spec("numba") is None:
        tab.add("numba", "Numba port", NA, "", "numba not installed (pip install numba; the "
                "bench extra)")  # fmt: skip
        return out
    try:
        from . import numba_port as nb

        t_compile = nb.compile_kernels()
        nm = nb.NumbaModel.from_jax(params, man)
    except Exception as e:  # the port is behind the model (a parameter it reads is gone)
        tab.add("numba", "Numba port", NA, "", f"does not build on the model in the tree: "
                f"{_short(e)}")  # fmt: skip
        return out
    tab.add("numba", "compile (first call of the kernels)", t_compile, "s")
    out.update(nm=nm, compile=t_compile)
    # agreement with tj.simulate at the same step (same scheme: rounding only)
    r = jax_runs.get(DT)
    if r is not None:
        run = nm.integrate_rk4(dt=DT, duration=horizon)
        jp = profile_of_trajectory(r["traj"])
        same = dict(distance=abs(run.stopping_distance - jp["distance"]) / jp["distance"],
                    stop_time=abs(run.stop_time - jp["stop_time"]) / jp["stop_time"],
                    wear=float(np.max(np.abs(run.wear - jp["wear"]) / jp["wear"])),
                    deposit=float(np.max(np.abs(run.deposit - jp["deposit"]))
                                  / np.max(np.abs(jp["deposit"]))))  # fmt: skip
        worst = max(same.values())
        out["ok"] = worst <= AGREE
        out["agreement"] = worst
        tab.add("numba", "agreement with tj.simulate, paper case, 1 ms (largest rel. difference)",
                worst, "", ("PASS" if out["ok"] else "FAIL") + f" (≤ {AGREE:g}): distance "
                f"{same['distance']:.1e}, stop time {same['stop_time']:.1e}, wear "
                f"{same['wear']:.1e}, deposit row by row {same['deposit']:.1e}; steps "
                f"{run.n_steps:,}")  # fmt: skip
    # the NumPy port's right-hand side against this one
    try:
        d = nb.check_rhs(ref.NumpyModel.from_jax(params, man))
        out["numpy_rhs_ok"] = d <= AGREE
        out["numpy_rhs_note"] = f"NumPy and Numba right-hand sides differ by {d:.1e}"
        tab.add("numba", "right-hand side vs the NumPy port (64 random states)", d, "",
                "PASS" if d <= AGREE else "FAIL: one of the two ports is behind the model")
    except Exception as e:
        out["numpy_rhs_ok"] = False
        out["numpy_rhs_note"] = f"the NumPy port's right-hand side fails: {_short(e)}"
        tab.add("numba", "right-hand side vs the NumPy port", NA, "",
                out["numpy_rhs_note"] + " (benchmarks/reference_numpy.py is behind the model)")
    note = "" if out["ok"] else "the port disagrees with tj.simulate (see the numba rows)"
    for dt in steps:
        run = nm.integrate_rk4(dt=dt, duration=horizon)
        t = median_time(lambda: nm.integrate_rk4(dt=dt, duration=horizon), warmup=False)
        prof = dict(distance=run.stopping_distance, stop_time=run.stop_time, wear=run.wear,
                    path=run.path_length, deposit=run.deposit)  # fmt: skip
        row = wp.add(RK4_NUMBA, _step_label(dt), t, None, f"{run.n_steps:,} steps",
                     errors(wp.reference, prof), note)  # fmt: skip
        row["n_steps"] = run.n_steps
        if dt == DT:
            t_bare = median_time(lambda: nm.integrate_rk4(dt=dt, duration=horizon, record=False),
                                 warmup=False)  # fmt: skip
            tab.add("numba", "Numba RK4, paper case, 1 ms, full trajectory", t * 1e3, "ms",
                    f"median of {REPS}; {run.n_steps:,} steps (ends at the stop)")
            tab.add("numba", "per RK4 step (the single-scenario limit here)", t / run.n_steps * 1e6,
                    "µs", f"final state only: {t_bare / run.n_steps * 1e6:.2f} µs")  # fmt: skip
            out["per_step"] = t / run.n_steps
            if r is not None:
                tab.add("numba", "tj.simulate / Numba, 1 ms", r["time"] / t, "×",
                        "same step, same trajectory")  # fmt: skip
    return out


def ports_note(numba_info):
    """Why the ports' errors are not the engine's, or "" when the Numba port agrees with
    tj.simulate (it then vouches for the NumPy port too, if their right-hand sides agree)."""
    if numba_info.get("ok"):
        return ""
    if numba_info.get("numpy_rhs_ok") and "agreement" in numba_info:
        return (f"the NumPy and Numba ports agree with each other but differ from tj.simulate "
                f"by {numba_info['agreement']:.1e} (not the same model: one side is behind)")
    return "not verified against tj.simulate"


def bench_rhs_cost(tab, params, man, numba_info):
    """One right-hand-side evaluation of each port (what the SciPy rows pay per RHS)."""
    model = ref.NumpyModel.from_jax(params, man)
    y = ref.initial_state(model)
    try:
        ref.rhs(0.2, y, model, True)
        n = 200
        t0 = time.perf_counter()
        for _ in range(n):
            ref.rhs(0.2, y, model, True)
        t = (time.perf_counter() - t0) / n
        tab.add("peers", "NumPy port: one right-hand-side evaluation", t * 1e6, "µs",
                "reference_numpy.rhs, what SciPy calls")  # fmt: skip
    except Exception as e:
        tab.add("peers", "NumPy port: one right-hand-side evaluation", NA, "", _short(e))
    nm = numba_info.get("nm")
    if nm is not None:
        nm.ivp_rhs(0.2, y)
        n = 20_000
        t0 = time.perf_counter()
        for _ in range(n):
            nm.ivp_rhs(0.2, y)
        t = (time.perf_counter() - t0) / n
        tab.add("peers", "Numba port: one right-hand-side evaluation from Python", t * 1e6, "µs",
                "incl. the call from Python, as SciPy makes it")  # fmt: skip


def bench_scipy(wp, params, man, horizon, rtols, reps, numba_info):
    """SciPy RK45 and LSODA on the NumPy port's right-hand side (the peer of the target),
    and RK45 on the Numba port's (what a compiled right-hand side gives SciPy)."""
    if importlib.util.find_spec("scipy") is None:
        wp.add(RK45_NUMPY, "", None, note="scipy not installed")
        return
    model = ref.NumpyModel.from_jax(params, man)
    y0 = ref.initial_state(model)
    numpy_ok = numba_info.get("numpy_rhs_ok")
    peers = []
    if numpy_ok is False and not numba_info.get("ok"):
        numpy_ok = None  # neither port verified against the other: try the NumPy one
    mismatch = ports_note(numba_info)
    if numpy_ok is False:
        why = numba_info["numpy_rhs_note"]
        for name in (RK45_NUMPY, LSODA_NUMPY):
            wp.add(name, "", None, note=f"not run: {why} (benchmarks/reference_numpy.py is "
                   "behind the model in the tree)")  # fmt: skip
    else:
        f_np = lambda t, y: ref.rhs(t, y, model, True)  # noqa: E731
        dep_np = lambda ts, ys: _deposit_numpy(model, ts, ys)  # noqa: E731
        peers += [(RK45_NUMPY, "RK45", f_np, dep_np), (LSODA_NUMPY, "LSODA", f_np, dep_np)]
    nm = numba_info.get("nm")
    if nm is not None:
        dep_nb = lambda ts, ys: np.array([nm.rhs(t, y)[1] for t, y in zip(ts, ys)])  # noqa: E731
        peers.append((RK45_NUMBA, "RK45", nm.ivp_rhs, dep_nb))
    else:
        wp.add(RK45_NUMBA, "", None, note="not run: no Numba port")
    for name, method, f, deposit in peers:
        for rtol in rtols:
            setting = f"rtol {rtol:.0e}"
            try:
                sols, ts = [], []
                for _ in range(reps):
                    t0 = time.perf_counter()
                    sols.append(_solve_ivp(f, y0, horizon, method, rtol))
                    ts.append(time.perf_counter() - t0)
                sol = sols[-1]
                errs = errors(wp.reference, _ivp_profile(sol, deposit(sol.t, sol.y.T)))
                work = f"{sol.t.size - 1:,} steps, {sol.nfev:,} RHS"
                if getattr(sol, "njev", 0):
                    work += f" + {sol.njev} Jacobians"
                note = f"atol {rtol * ATOL_PER_RTOL:.0e}; median of {reps}"
                wp.add(name, setting, statistics.median(ts), None, work, errs,
                       note + (f"; {mismatch}" if mismatch else ""))  # fmt: skip
            except Exception as e:
                wp.add(name, setting, None, note=f"failed: {_short(e)}")
                if isinstance(e, (AttributeError, NameError, TypeError)):
                    break  # the port itself is broken: the other tolerances fail alike


def _tsit5_runner(params, man, horizon):
    """A jitted diffrax Tsit5 run of the paper case returning the trajectory at every
    accepted step (the latch as its ODE, as for SciPy) and the deposit at each; rtol is an
    argument, so one compile serves every tolerance."""
    import diffrax

    vector_field = _latch_ode_field(params, man)

    s0 = initial_state(params, man.v0)
    term = diffrax.ODETerm(vector_field)
    max_steps = 20_000

    def run(rtol):
        sol = diffrax.diffeqsolve(
            term, diffrax.Tsit5(), 0.0, horizon, 1e-3, s0, saveat=diffrax.SaveAt(steps=True),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=rtol * ATOL_PER_RTOL),
            max_steps=max_steps,
        )  # fmt: skip
        ts, ys = sol.ts, sol.ys
        valid = jnp.isfinite(ts)
        ts0 = jnp.where(valid, ts, 0.0)
        ys0 = jax.tree_util.tree_map(
            lambda x: jnp.where(valid.reshape((-1,) + (1,) * (x.ndim - 1)), x, 0.0), ys)

        def deposit(state, t):
            _, aux = tj.apply_latch(*tj.derivatives(state, t, man, params, friction_table(params)),
                                    state.gate)  # fmt: skip
            return aux["deposit"]

        dep = jax.vmap(deposit)(ys0, ts0)
        return ts, ys, dep, sol.stats["num_steps"]

    return jax.jit(run)


def bench_diffrax(wp, params, man, horizon, rtols, reps):
    if importlib.util.find_spec("diffrax") is None:
        wp.add(TSIT5, "", None, note="diffrax not installed (optional peer)")
        return
    try:
        run = _tsit5_runner(params, man, horizon)
        compiled, tc = timed_compile(run, jnp.asarray(1e-6))
    except Exception as e:  # an optional peer must not stop the suite
        wp.add(TSIT5, "", None, note=f"failed: {_short(e)}")
        return
    for rtol in rtols:
        r = jnp.asarray(rtol)
        try:
            t = median_time(lambda: compiled(r), reps=reps)
            ts, ys, dep, n = jax.device_get(compiled(r))
            valid = np.isfinite(ts)
            last = int(np.nonzero(valid)[0][-1])
            prof = dict(distance=float(ys.distance[last]), stop_time=float(ys.moving_time[last]),
                        wear=np.asarray(ys.wear[last]), path=np.asarray(ys.path[valid]),
                        deposit=np.asarray(dep[valid]))  # fmt: skip
            wp.add(TSIT5, f"rtol {rtol:.0e}", t, tc, f"{int(n):,} steps",
                   errors(wp.reference, prof),
                   f"atol {rtol * ATOL_PER_RTOL:.0e}; one compile for every rtol "
                   f"({tc:.1f} s)")  # fmt: skip
        except Exception as e:
            wp.add(TSIT5, f"rtol {rtol:.0e}", None, note=f"failed: {_short(e)}")


def bench_slow_peers(tab, params, man, jax_runs):
    """Full mode: the plain NumPy RK4 loop and diffrax with a fixed RK4 tableau, at 1 ms."""
    r = jax_runs.get(DT)
    if r is None:
        return
    t_sim = r["time"]
    horizon = float(r["traj"].t[-1])
    try:
        model = ref.NumpyModel.from_jax(params, man)
        t0 = time.perf_counter()
        res = ref.integrate_rk4(model, dt=DT, duration=horizon)
        t = time.perf_counter() - t0
        d_err = abs(res.stopping_distance - float(r["traj"].stopping_distance))
        tab.add("peers", "NumPy Python RK4 loop, 1 ms (one run)", t, "s",
                f"{res.n_rhs:,} RHS evals (no early exit); Δdistance "
                f"{d_err / float(r['traj'].stopping_distance):.1e} vs tj.simulate")  # fmt: skip
        tab.add("peers", "  tj.simulate speed-up over the NumPy RK4 loop", t / t_sim, "×")
    except Exception as e:
        tab.add("peers", "NumPy Python RK4 loop, 1 ms", NA, "", f"failed: {_short(e)}")
    if importlib.util.find_spec("diffrax") is None:
        return
    import diffrax

    vector_field = _latch_ode_field(params, man)

    class RK4(diffrax.AbstractERK):
        tableau = diffrax.ButcherTableau(
            c=np.array([0.5, 0.5, 1.0]),
            b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
            b_error=np.zeros(4),
            a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
        )
        interpolation_cls = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

        def order(self, terms):
            return 4

    s0 = initial_state(params, man.v0)
    n = int(math.ceil(horizon / DT))

    def run_fixed(y0):
        return diffrax.diffeqsolve(diffrax.ODETerm(vector_field), RK4(), 0.0, horizon, DT, y0,
                                   saveat=diffrax.SaveAt(t1=True), max_steps=n + 10).ys  # fmt: skip

    try:
        compiled, tc = timed_compile(jax.jit(run_fixed), s0)
        t = median_time(lambda: compiled(s0))
        tab.add("peers", "diffrax fixed RK4 tableau, 1 ms, final state only", t * 1e3, "ms",
                f"compile {tc:.1f} s; {t / t_sim:.2f}× tj.simulate (which stores the "
                "trajectory)")  # fmt: skip
    except Exception as e:
        tab.add("peers", "diffrax fixed RK4 tableau", NA, "", f"failed: {_short(e)}")


def accuracy_matched(tab, wp):
    """The accuracy-matched ratios: the fastest run within 0.1% of each method."""
    ours = wp.fastest_within(RK4_JAX)
    out = dict(ours=ours)
    if ours is None:
        tab.add("one scenario", "fastest tj.simulate step within 0.1%", NA, "",
                "no step of the table is within 0.1% of the reference")  # fmt: skip
        return out
    tab.add("one scenario", "fastest tj.simulate step within 0.1%", ours["time"] * 1e3, "ms",
            f"{ours['setting']}; largest error {ours['errs']['max']:.1e}")  # fmt: skip
    for name, key in ((RK45_NUMPY, "rk45"), (LSODA_NUMPY, "lsoda"), (RK45_NUMBA, "rk45_numba"),
                      (TSIT5, "tsit5")):  # fmt: skip
        best = wp.fastest_within(name)
        if best is None:
            tried = [r for r in wp.of(name) if r["errs"] is not None]
            why = ("no run of the table within 0.1%" if tried else
                   (wp.of(name)[0]["note"] if wp.of(name) else "not run"))  # fmt: skip
            tab.add("one scenario", f"{name}: fastest within 0.1% / ours", NA, "", why[:160])
            continue
        ratio = best["time"] / ours["time"]
        out[key] = dict(row=best, ratio=ratio)
        tab.add("one scenario", f"{name}: fastest within 0.1% / ours", ratio, "×",
                f"{best['setting']}, {best['time'] * 1e3:.1f} ms, error {best['errs']['max']:.1e}")
    nb = wp.at(RK4_NUMBA, ours["setting"])
    if nb is not None and nb["time"]:
        out["numba"] = dict(row=nb, ratio=ours["time"] / nb["time"])
        tab.add("one scenario", f"ours / Numba RK4 at the same step ({ours['setting']})",
                ours["time"] / nb["time"], "×", f"Numba {nb['time'] * 1e3:.2f} ms"
                + ("" if not nb["note"] else f"; {nb['note']}"))  # fmt: skip
    return out


# ---------------------------------------------------------------------------------------
# 2. sweeps: in this process (full mode) and as a user gets them (a fresh process)
# ---------------------------------------------------------------------------------------
def make_design(name, n):
    d = DESIGNS[name]
    return tj.random_design(d["bounds"], n, d["method"], d["seed"])


def subsample_index(n, k):
    """``k`` scenarios of ``n``, evenly spaced (the designs are random: no structure)."""
    return np.unique(np.linspace(0, n - 1, min(k, n)).round().astype(int))


def sweep_throughput(batches, dtypes, reps, design="narrow"):
    """{(dtype, n): (first-call s, median s, scenarios/s, devices)} of tj.sweep here."""
    out = {}
    for dname in dtypes:
        params = tj.default_params(dtype=jnp.dtype(dname))
        for n in batches:
            man = make_design(design, n)
            seen = {}

            def run():
                res = tj.sweep(params, man, batch_size=min(n, 1024), outputs=("total_wear",))
                seen["devices"] = res.n_devices
                return res.summary.total_wear

            first, t, _ = first_and_median(run, reps)
            out[(dname, n)] = (first, t, n / t, seen["devices"])
    return out


def bench_sweep_in_process(tab, quick):
    """Full mode: the narrow design by batch size in this process (float64 enabled; the
    devices twqd_jax arranged at import), default horizon."""
    reps = 3
    res = sweep_throughput((1, 100, 1000), ("float32", "float64"), reps)
    for (dname, n), (first, t, thr, ndev) in res.items():
        tab.add("sweep", f"in process, narrow, {dname}, batch {n:,}", thr, "scen/s",
                f"{ndev} device(s); median of {reps} {t:.2f} s; first call incl. compile "
                f"{first:.1f} s")  # fmt: skip
    return res


# The user's process: nothing of the benchmark's own (no x64, no XLA flags, no device
# settings); only twqd_jax's public API, as in the README.
USER_SCRIPT = r"""
import json, statistics, sys, time
t0 = time.perf_counter()
import jax
import numpy as np
import twqd_jax as tj
cfg = json.loads(sys.argv[1])
out = dict(import_s=time.perf_counter() - t0, devices=jax.device_count(),
           platform=jax.devices()[0].platform, x64=bool(jax.config.jax_enable_x64))
params = tj.default_params()
out["dtype"] = str(np.dtype(params.vehicle.m.dtype))

def timed(fn):
    t = time.perf_counter()
    r = jax.block_until_ready(fn())
    return time.perf_counter() - t, r

man = tj.Maneuver(**cfg["paper"])
first, traj = timed(lambda: tj.simulate(params, man))
runs = [timed(lambda: tj.simulate(params, man))[0] for _ in range(cfg["reps"])]
out["simulate"] = dict(first=first, median=statistics.median(runs),
                       steps=int(traj.t.shape[0]) - 1, dt=float(traj.t[1] - traj.t[0]),
                       stop_time=float(traj.stop_time), distance=float(traj.stopping_distance))
out["sweeps"] = {}
for name, d in cfg["designs"].items():
    design = tj.random_design(d["bounds"], d["n"], d["method"], d["seed"])
    first, res = timed(lambda: tj.sweep(params, design))
    warm = [timed(lambda: tj.sweep(params, design))[0] for _ in range(cfg["sweep_reps"])]
    s, idx = res.summary, d["sub"]
    out["sweeps"][name] = dict(
        n=d["n"], first=first, warm=statistics.median(warm), duration=res.duration, dt=res.dt,
        n_devices=res.n_devices, spun=int(np.sum(s.spun)), stopped=int(np.sum(s.stopped)),
        finite=int(np.sum(s.finite)),
        sub=dict(stopping_distance=np.asarray(s.stopping_distance)[idx].tolist(),
                 stop_time=np.asarray(s.stop_time)[idx].tolist(),
                 total_wear=np.asarray(s.total_wear)[idx].tolist(),
                 finite=np.asarray(s.finite)[idx].tolist()))
print("RESULT" + json.dumps(out))
"""


def clean_env():
    """The environment of a user's shell: this one without XLA/JAX settings, without the
    benchmark's PYTHONPATH and without twqd_jax's own cache variables."""
    drop = ("XLA_", "JAX_", "TWQD_", "TF_CPP_", "PYTHONPATH")
    return {k: v for k, v in os.environ.items() if not k.startswith(drop)}


def bench_user(tab, quick):
    """tj.simulate and tj.sweep (narrow and wide designs) in a fresh process with a clean
    environment; the share of scenarios within 0.1% of a float64 run at 0.25 ms (on a
    subsample, run here); and ``twqd sweep`` on the wide design."""
    n = SWEEP_N_QUICK if quick else SWEEP_N
    k = SUBSAMPLE_QUICK if quick else SUBSAMPLE
    designs = {}
    for name, d in DESIGNS.items():
        designs[name] = dict(bounds=d["bounds"], n=n, method=d["method"], seed=d["seed"],
                             sub=subsample_index(n, k).tolist())  # fmt: skip
    # the warm sweep timed 3 times, the median kept: one call on the shared cores read
    # 2 437 scen/s where alternated fresh processes read 3 069-3 550 (2026-12-25)
    cfg = dict(paper=PAPER, reps=3 if quick else REPS, sweep_reps=SWEEP_REPS,
               designs=designs)  # fmt: skip
    out = {}
    try:
        p = subprocess.run([sys.executable, "-c", USER_SCRIPT, json.dumps(cfg)], env=clean_env(),
                           capture_output=True, text=True, timeout=3600, cwd=ROOT)  # fmt: skip
        line = [x for x in p.stdout.splitlines() if x.startswith("RESULT")]
        if not line:
            raise RuntimeError(p.stderr.strip()[-300:])
        user = json.loads(line[0][6:])
    except Exception as e:
        tab.add("user", "fresh process (tj.simulate, tj.sweep)", NA, "", f"failed: {_short(e)}")
        return out
    seen = (f"the process saw {user['devices']} × {user['platform']} device(s), "
            f"x64 {'on' if user['x64'] else 'off'} (default dtype {user['dtype']})")
    out["seen"] = seen
    tab.add("user", "devices the fresh process saw", int(user["devices"]), "",
            f"{user['platform']}; x64 {'on' if user['x64'] else 'off'}; default dtype "
            f"{user['dtype']}; import twqd_jax {user['import_s']:.1f} s")  # fmt: skip
    sim = user["simulate"]
    tab.add("user", f"tj.simulate(default_params(), paper case), {user['dtype']}",
            sim["median"] * 1e3, "ms", f"median of {cfg['reps']}; first call incl. compile "
            f"{sim['first']:.1f} s; {sim['steps']:,} steps of {sim['dt'] * 1e3:.3g} ms (the "
            f"default step); stop at "
            f"{sim['stop_time']:.3f} s, {sim['distance']:.3f} m")  # fmt: skip
    out["simulate"] = sim
    for name, s in user["sweeps"].items():
        thr = s["n"] / s["warm"]
        within, n_sub, worst = _share_within(name, n, designs[name]["sub"], s["sub"])
        s.update(throughput=thr, within=within, n_sub=n_sub, worst=worst)
        out[name] = s
        tab.add("user", f"tj.sweep, {name} design, {s['n']:,} scenarios, {user['dtype']}", thr,
                "scen/s", f"{DESIGNS[name]['text']}; warm call {s['warm']:.2f} s (median of "
                f"{SWEEP_REPS}); first call "
                f"incl. compile {s['first']:.1f} s ({s['n'] / s['first']:.0f} scen/s); "
                f"default step {s['dt'] * 1e3:g} ms, horizon {s['duration']:g} s; "
                f"{s['n_devices']} device(s); {s['spun']} spun, "
                f"{s['n'] - s['stopped']} not stopped, "
                f"{s['n'] - s['finite']} non-finite")  # fmt: skip
        tab.add("user", f"  {name}: share within 0.1% of a 0.25 ms float64 run",
                None if within is None else 100.0 * within, "%",
                f"the user's results ({user['dtype']}, {s['dt'] * 1e3:g} ms) on a subsample of "
                f"{n_sub}; error = largest relative error of stopping distance, stop time and "
                f"each wheel's total wear; worst {_fmt_err(worst)}")  # fmt: skip
    out["cli"] = _bench_cli(tab, quick, 200 if quick else n)
    return out


def _share_within(name, n, idx, got):
    """(share of the subsample within ACCURACY, size, worst error) of the user's results
    (default dtype and step) against tj.sweep at REF_DT in float64, run here."""
    try:
        design = make_design(name, n)
        sub = tj.Maneuver(**{f: np.asarray(getattr(design, f))[idx] for f in tj.MANEUVER_FIELDS})
        res = tj.sweep(tj.default_params(dtype=jnp.float64), sub, dt=REF_DT,
                       outputs=("total_wear", "stopping_distance", "stop_time"))  # fmt: skip
    except Exception as e:
        print(f"  reference sweep failed: {_short(e)}", flush=True)
        return None, len(idx), None
    s = res.summary
    rel = lambda a, b: np.abs(np.asarray(a, float) - b) / np.abs(b)  # noqa: E731
    err = np.maximum.reduce([
        rel(got["stopping_distance"], s.stopping_distance),
        rel(got["stop_time"], s.stop_time),
        np.max(rel(got["total_wear"], s.total_wear), axis=1),
    ])  # fmt: skip
    ok = np.isfinite(err) & np.asarray(got["finite"]) & s.finite
    err = np.where(ok, err, np.inf)
    return float(np.mean(err <= ACCURACY)), len(idx), float(np.max(err))


def _bench_cli(tab, quick, n):
    """``twqd sweep`` on the wide design in a fresh process (clean environment)."""
    d = DESIGNS["wide"]
    exe = Path(sys.executable).with_name("twqd")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "twqd_jax.cli"]
    out_dir = tempfile.mkdtemp(prefix="twqd-bench-sweep-")
    (lo_v, hi_v), (lo_s, hi_s) = d["bounds"]["v0"], d["bounds"]["steering_wheel_angle"]
    args = ["sweep", f"--v0={lo_v:g}:{hi_v:g}", f"--steer={lo_s:g}:{hi_s:g}",
            "--random", str(n), "--method", d["method"], "--seed", str(d["seed"]),
            "--out", out_dir, "--quiet"]  # fmt: skip
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd + args, capture_output=True, text=True, timeout=3600, cwd=ROOT,
                           env=clean_env())  # fmt: skip
    except Exception as e:
        tab.add("user", "twqd sweep, wide design", NA, "", f"failed: {_short(e)}")
        return None
    wall = time.perf_counter() - t0
    m = re.search(r"(\d+) scenarios in ([\d.]+) s \(([\d.]+) per s\)", p.stderr)
    if p.returncode != 0 or not m:
        tab.add("user", "twqd sweep, wide design", NA, "",
                f"failed (rc {p.returncode}): {p.stderr.strip()[-120:]}")  # fmt: skip
        return None
    thr = float(m.group(3))
    tab.add("user", f"twqd sweep, wide design, {n:,} scenarios (one call, compile included)",
            thr, "scen/s", f"`twqd {' '.join(args[:-3])} …`: its own sweep time "
            f"{float(m.group(2)):.1f} s; the whole command (imports, CSV, plots) "
            f"{wall:.1f} s")  # fmt: skip
    return dict(throughput=thr, wall=wall, sweep_s=float(m.group(2)))


# ---------------------------------------------------------------------------------------
# 3. Jacobians and gradients of reconstruction residuals, peak memory of a batch gradient
# ---------------------------------------------------------------------------------------
def _residual_fn(n_unknowns):
    """Residuals of the marks (deposit per wheel every 50 steps, stopping distance) against
    synthetic observations of the paper's case, as a function of 3 or 4 unknowns."""
    params, man0, table = paper_case()
    dt = jnp.asarray(DT, jnp.float64)

    def traj_of(theta):
        if n_unknowns == 4:
            v0, steer, tf, tr = theta[0], theta[1], theta[2], theta[3]
        else:
            v0, tf, tr = theta[0], theta[1], theta[2]
            steer = man0.steering_wheel_angle
        man = tj.Maneuver(v0, steer, tf, tr, man0.ramp_time)
        # tj.simulate's jitted core: values from the inlined stages, derivatives through
        # its custom_jvp rule (the stage loop; docs/model.md §7.7)
        return _simulate_core(params, man, table, dt, N_STEPS, np.int32(N_STEPS))

    def features(traj):
        return jnp.concatenate([traj.deposit[::50].ravel() * 1e6, traj.stopping_distance[None]])

    theta_true = jnp.asarray([20.0, -1.5, 700.0, 450.0] if n_unknowns == 4 else [20.0, 700.0, 450.0])
    obs = features(traj_of(theta_true))
    theta = theta_true * 1.03

    def residual(th):
        return features(traj_of(th)) - obs

    return residual, theta


RECON_UNKNOWNS = {
    3: (("v0", "brake_torque_front", "brake_torque_rear"), (22.0, 800.0, 500.0)),
    4: (("v0", "steering_wheel_angle", "brake_torque_front", "brake_torque_rear"),
        (22.0, 0.05, 800.0, 500.0)),
}  # fmt: skip


def bench_reconstruction_jacobian(tab, quick):
    """The reconstruction's own residuals (inverse.Problem on the shipped example, 408
    readings, the solver's early-exit time loop): forward run and forward-mode Jacobian.
    The ratio is taken against the faster of the two forward variants (RK4 stages inline,
    or in the inner stage loop the solver compiles)."""
    try:
        import inverse
        from inverse import Problem
    except ImportError:
        tab.add("jacobian", "reconstruction residual Jacobian", NA, "", "inverse not importable")
        return {}
    obs = inverse.load_marks(inverse.EXAMPLE_MARKS)
    out = {}
    for k in (4,) if quick else (3, 4):
        names, truth = RECON_UNKNOWNS[k]
        # the k unknowns alone: with the default priors the problem would also fit their
        # nuisances (mu_scale, m, wear law, ...), so theta must not be just these k
        prob = Problem(obs, tj.default_params(), unknowns=names, default_priors=False)
        theta = jnp.asarray(truth, jnp.float64)
        fwd_loop, tc_l = timed_compile(jax.jit(prob.residuals), theta)
        fwd_inline, tc_i = timed_compile(jax.jit(lambda th: prob.residuals(th, stage_loop=False)),
                                         theta)  # fmt: skip
        jac, tc_j = timed_compile(jax.jit(prob.jacobian), theta)
        t_l = median_time(lambda: fwd_loop(theta))
        t_i = median_time(lambda: fwd_inline(theta))
        t_j = median_time(lambda: jac(theta))
        t_f = min(t_l, t_i)
        tab.add("jacobian", f"reconstruction residuals, {k} unknowns: forward, stages inline",
                t_i * 1e3, "ms", f"compile {tc_i:.1f} s; {prob.m} readings, {prob.n_steps} "
                f"steps of {prob.dt * 1e3:g} ms at most (the loop ends at the stop)")  # fmt: skip
        tab.add("jacobian", f"reconstruction residuals, {k} unknowns: forward, stage loop",
                t_l * 1e3, "ms", f"compile {tc_l:.1f} s (the solver's variant)")  # fmt: skip
        tab.add("jacobian", f"reconstruction residual Jacobian (jacfwd), {k} unknowns / forward",
                t_j / t_f, "×", f"{t_j * 1e3:.0f} ms; compile {tc_j:.1f} s; against the faster "
                f"forward variant (vs the stage-loop forward: {t_j / t_l:.2f}×)")  # fmt: skip
        out[k] = t_j / t_f
    # what `twqd reconstruct` differentiates: the 3 caller's unknowns and the nuisances of
    # the default priors, at their means (information; the target is for 4 unknowns)
    names, truth = RECON_UNKNOWNS[3]
    prob = Problem(obs, tj.default_params(), unknowns=names)
    theta = jnp.asarray(list(truth) + [pr.mean for pr in prob.priors], jnp.float64)
    fwd, _ = timed_compile(jax.jit(prob.residuals), theta)
    jac, tc_j = timed_compile(jax.jit(prob.jacobian), theta)
    t_f, t_j = median_time(lambda: fwd(theta)), median_time(lambda: jac(theta))
    tab.add("jacobian", f"reconstruction residual Jacobian (jacfwd), {len(prob.names)} unknowns "
            "(3 + the default priors' nuisances) / forward", t_j / t_f, "×",
            f"{t_j * 1e3:.0f} ms against {t_f * 1e3:.1f} ms; compile {tc_j:.1f} s; the "
            "Jacobian `twqd reconstruct` evaluates once per LM iteration and start")  # fmt: skip
    return out


def bench_jacobian(tab, quick, reverse=True):
    """The simulate-based residual (fixed 6 s horizon, full Trajectory): its forward run,
    forward-mode Jacobian and the reverse-mode gradient of its squared norm."""
    note = ("own residual (deposit along the marks + stopping distance vs synthetic "
            "observations, through simulate); the reconstruction's own residuals are the "
            "'reconstruction residual' rows")  # fmt: skip
    out = {"jac": {}, "grad": None}
    if quick and not reverse:
        tab.add("jacobian", "simulate-based residual: Jacobian and reverse-mode gradient", NA, "",
                "skipped: --quick without --reverse (the gradient's compile takes about a "
                "minute on 2 shared cores)")  # fmt: skip
        return out
    for k in (4,) if quick else (3, 4):
        residual, theta = _residual_fn(k)
        fwd, tc_f = timed_compile(jax.jit(residual), theta)
        jac, tc_j = timed_compile(jax.jit(jax.jacfwd(residual)), theta)
        t_f = median_time(lambda: fwd(theta))
        t_j = median_time(lambda: jac(theta))
        n_res = int(fwd(theta).size)
        tab.add("jacobian", f"forward residual run ({k} unknowns, {n_res} residuals)", t_f * 1e3,
                "ms", f"compile {tc_f:.1f} s")  # fmt: skip
        tab.add("jacobian", f"jacfwd residual Jacobian, {k} unknowns / forward", t_j / t_f, "×",
                f"{t_j * 1e3:.0f} ms; compile {tc_j:.1f} s; {note}")
        out["jac"][k] = t_j / t_f
        if k == 4:
            loss = lambda th: 0.5 * jnp.sum(residual(th) ** 2)  # noqa: E731
            g, tc_g = timed_compile(jax.jit(jax.grad(loss)), theta)
            t_g = median_time(lambda: g(theta))
            out["grad"] = t_g / t_f
            tab.add("jacobian", "reverse-mode loss gradient, 4 unknowns / forward", t_g / t_f, "×",
                    f"{t_g * 1e3:.0f} ms; compile {tc_g:.1f} s; gradient of ½‖residual‖² "
                    "through tj.simulate's reverse-mode loop")  # fmt: skip
    return out


def _batch_loss(checkpoint: str, n_steps=N_STEPS):
    """Loss over a batch of scenarios from the engine's reverse-mode time loop
    (:func:`twqd_jax.run_steps`, state carry only) with ``checkpoint`` as given."""
    params, man0, table = paper_case()
    dt = jnp.asarray(DT, jnp.float64)

    def one(v0, mu_scale):
        p = params.replace(road=params.road.replace(mu_scale=mu_scale))
        tab_ = table.replace(scale=mu_scale)
        man = man0.replace(v0=v0)

        # the engine's own reverse-mode loop, with the chosen checkpointing
        final, _, _, _ = tj.run_steps(
            tj.model_step(man, p, tab_), tj.initial_state(p, v0), n_steps, dt,
            moving=tj.still_moving, reverse=True, checkpoint=checkpoint,
        )  # fmt: skip
        return jnp.sum(final.wear) * 1e6 + final.distance

    def loss(v0s, mus):
        return jnp.sum(jax.vmap(one)(v0s, mus))

    return loss


def bench_memory(tab, quick):
    n = 100
    v0s = jnp.linspace(15.0, 20.0, n)
    mus = jnp.ones(n)
    out = {}
    for mode, label in (("none", "no checkpoint"), ("step", "jax.checkpoint on each step"),
                        ("nested", "nested checkpointing (each step and each block of 50)")):  # fmt: skip
        g = jax.jit(jax.grad(_batch_loss(mode), argnums=(0, 1)))
        t0 = time.perf_counter()
        compiled = g.lower(v0s, mus).compile()
        tc = time.perf_counter() - t0
        ma = compiled.memory_analysis()
        if ma is None:
            tab.add("memory", f"gradient over batch 100, {label}", NA, "", "no memory_analysis")
            continue
        temp = ma.temp_size_in_bytes + ma.output_size_in_bytes + ma.argument_size_in_bytes
        out[mode] = temp / n
        tab.add("memory", f"grad over batch 100, {label}: peak", temp / 2**20, "MiB",
                f"{temp / n / 2**20:.2f} MiB/scenario; XLA memory_analysis (temp+args+out); "
                f"compile {tc:.1f} s")  # fmt: skip
        if not quick:
            t = median_time(lambda: compiled(v0s, mus), reps=REPS)
            tab.add("memory", f"  run time, {label}", t, "s")
    return out


# ---------------------------------------------------------------------------------------
# 4. twqd reconstruct
# ---------------------------------------------------------------------------------------
def _reconstruct_example():
    try:
        import inverse
    except ImportError:
        return None
    path = getattr(inverse, "EXAMPLE_MARKS", None)
    return Path(path) if path is not None and Path(path).exists() else None


def bench_reconstruct(tab, quick):
    try:
        import inverse

        have_rec = callable(getattr(inverse, "reconstruct", None))
    except ImportError:
        have_rec = False
    have_cli = importlib.util.find_spec("twqd_jax.cli.reconstruct") is not None
    example = _reconstruct_example()
    if not (have_cli and have_rec) or example is None:
        why = ", ".join(w for w, ok in (("twqd_jax.cli.reconstruct", have_cli), ("inverse.reconstruct", have_rec),
                        ("a bundled example case", example is not None)) if not ok)  # fmt: skip
        tab.add("reconstruct", "twqd reconstruct, cold (fresh process)", NA, "", f"missing: {why}")
        tab.add("reconstruct", "twqd reconstruct, warm (second call in process)", NA, "")
        return {}
    # cold: fresh process; warm: the CLI's main() twice in one process, time the second
    # cold = process start to the end of the first main(), imports included (the clock
    # starts before twqd_jax is imported); warm = a second main() in the same process
    code = ("import time,sys; t=time.perf_counter(); from twqd_jax.cli import main; "
            "a=sys.argv[1:]; main(a); t1=time.perf_counter()-t; "
            "t=time.perf_counter(); main(a); print('TIMES', t1, time.perf_counter()-t)")  # fmt: skip
    out_dir = tempfile.mkdtemp(prefix="twqd-bench-rec-")
    args = ["reconstruct", str(example), "--out", out_dir, "--quiet"]
    # cold means compile included: an empty compilation cache for this process
    env = dict(os.environ, TWQD_CACHE_DIR=tempfile.mkdtemp(prefix="twqd-bench-cache-"))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                       cwd=ROOT, timeout=600, env=env)  # fmt: skip
    wall = time.perf_counter() - t0
    line = [x for x in p.stdout.splitlines() if x.startswith("TIMES")]
    if p.returncode != 0 or not line:
        tab.add("reconstruct", "twqd reconstruct, cold (fresh process)", NA, "",
                f"failed (rc {p.returncode}): {p.stderr.strip()[-100:]}")
        return {}
    _, first, second = line[0].split()
    tab.add("reconstruct", "twqd reconstruct, cold (fresh process: imports + first main())",
            float(first), "s", f"{example.name}; the whole subprocess, both calls and "
            f"interpreter start-up, took {wall:.1f} s")  # fmt: skip
    tab.add("reconstruct", "twqd reconstruct, warm (second main() in process)", float(second), "s",
            "fit + report + fit.png")  # fmt: skip
    return {"cold": float(first), "warm": float(second)}




# ---------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------
def _versions():
    out = {"python": platform.python_version(), "jax": jax.__version__, "jaxlib": None,
           "numpy": np.__version__}  # fmt: skip
    for mod in ("jaxlib", "scipy", "numba", "diffrax", "equinox"):
        try:
            out[mod] = __import__(mod).__version__
        except Exception:
            out[mod] = "not installed"
    return out


def _cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _engine_state():
    """The commit measured and the engine files changed on top of it (read-only git)."""
    try:
        def git(*args):
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  timeout=10).stdout  # fmt: skip

        head = git("rev-parse", "--short", "HEAD").strip()
        status = git("status", "--porcelain", "--", "twqd_jax", "inverse",
                     "benchmarks/reference_numpy.py", "benchmarks/numba_port.py")  # fmt: skip
    except Exception:
        return "unknown (git not available)"
    changed = [ln[3:] for ln in status.splitlines() if ln.strip()]
    if not head:
        return "unknown (not a git checkout)"
    if not changed:
        return f"commit {head}, no uncommitted changes to the engine"
    return (f"commit {head} **plus uncommitted changes** to {', '.join(changed)} (the engine was "
            "being reworked while this ran)")


def _ge(measured, target):
    """(ok, gap text) of a 'measured ≥ target' figure."""
    if measured is None or not math.isfinite(measured):
        return None, ""
    if measured >= target:
        return True, f"margin {measured / target:.2f}×"
    return False, f"{target / measured:.2f}× short"


def _le(measured, target):
    """(ok, gap text) of a 'measured ≤ target' figure."""
    if measured is None or not math.isfinite(measured):
        return None, ""
    if measured <= target:
        return True, f"margin {target / measured:.2f}×"
    return False, f"{measured / target:.2f}× over"


def _combine(parts):
    """(result, measured, gap) of several (label, measured text, ok, gap) sub-targets."""
    oks = [ok for _, _, ok, _ in parts]
    res = "MISS" if False in oks else ("n/a" if None in oks else "PASS")
    measured = "; ".join(f"{label}: {m}" for label, m, _, _ in parts)
    gap = "; ".join(f"{label} {g}" for label, _, ok, g in parts if g)
    return res, measured, gap


def evaluate_targets(acc, numba_info, user, jac, jac_rec, rec, quick, reverse):
    rows = []

    def row(key, parts):
        res, measured, gap = _combine(parts)
        rows.append((key, TARGETS[key], measured, res, gap))

    # t1: one scenario, accuracy-matched
    ours = acc.get("ours")
    parts = []
    if ours is None:
        parts.append(("tj.simulate", "no step within 0.1%", None, ""))
    else:
        rk45 = acc.get("rk45")
        mismatch = ports_note(numba_info)
        if rk45:
            ok, gap = _ge(rk45["ratio"], 40.0)
            if mismatch:
                ok, gap = None, f"not comparable yet: {mismatch}"
            parts.append(("vs SciPy RK45", f"{rk45['ratio']:.1f}× ({ours['setting']}, "
                          f"{ours['time'] * 1e3:.1f} ms, vs RK45 {rk45['row']['setting']}, "
                          f"{rk45['row']['time'] * 1e3:.0f} ms)", ok, gap))  # fmt: skip
        else:
            alt = acc.get("rk45_numba")
            why = numba_info.get("numpy_rhs_note") or "no RK45 run within 0.1%"
            parts.append(("vs SciPy RK45", f"{NA} ({why})"
                          + (f"; on the Numba RHS RK45 is {alt['ratio']:.2f}× ours"
                             if alt else ""), None, ""))  # fmt: skip
        nb = acc.get("numba")
        if nb:
            ok, gap = _le(nb["ratio"], 3.0)
            if mismatch:
                ok, gap = None, "not comparable yet (as above)" if rk45 else mismatch
            parts.append(("vs Numba", f"{nb['ratio']:.2f}× the Numba port at {ours['setting']} "
                          f"({nb['row']['time'] * 1e3:.2f} ms)", ok, gap))  # fmt: skip
        else:
            parts.append(("vs Numba", NA, None, ""))
    row("t1", parts)

    # t2: sweeps as a user gets them
    parts = []
    for name, target in (("narrow", 3000.0), ("wide", 2000.0)):
        s = user.get(name)
        if not s:
            parts.append((name, NA, None, ""))
            continue
        ok, gap = _ge(s["throughput"], target)
        parts.append((name, f"{s['throughput']:.0f} scen/s ({s['n']:,} scenarios"
                      + (", quick mode: not 10 000" if s["n"] < SWEEP_N else "") + ")", ok, gap))
    for name in ("narrow", "wide"):
        s = user.get(name)
        w = None if not s else s.get("within")
        if w is None:
            parts.append((f"{name} within 0.1%", NA, None, ""))
            continue
        ok, gap = _ge(100.0 * w, 99.0)
        parts.append((f"{name} within 0.1%", f"{100 * w:.1f}% of {s['n_sub']}",
                      ok, "" if ok else f"{99.0 - 100 * w:.1f} points short"))  # fmt: skip
    if user.get("seen"):
        parts.append(("process", user["seen"], True, ""))
    row("t2", parts)

    # t3: twqd reconstruct
    if rec:
        ok_c, gap_c = _le(rec["cold"], 6.0)
        ok_w, gap_w = _le(rec["warm"], 0.7)
        row("t3", [("cold", f"{rec['cold']:.1f} s", ok_c, gap_c),
                   ("warm", f"{rec['warm']:.2f} s", ok_w, gap_w)])  # fmt: skip
    else:
        row("t3", [("twqd reconstruct", NA, None, "")])

    # t4: the reconstruction's residual Jacobian (4 unknowns) against the faster forward
    r4 = jac_rec.get(4)
    if r4 is not None:
        ok, gap = _le(r4, 3.0)
        sim4 = jac.get("jac", {}).get(4)
        extra = "" if sim4 is None else f" (simulate-based residual {sim4:.2f}×)"
        row("t4", [("reconstruction residual", f"jacfwd {r4:.2f}× forward{extra}", ok, gap)])
    else:
        row("t4", [("reconstruction residual", NA, None, "")])

    # t5: reverse-mode gradient
    g = jac.get("grad")
    if g is not None:
        ok, gap = _le(g, 4.0)
        row("t5", [("gradient of ½‖residual‖², 4 unknowns", f"{g:.2f}× forward", ok, gap)])
    else:
        why = "skipped in --quick (add --reverse)" if quick and not reverse else NA
        row("t5", [("reverse-mode gradient", why, None, "")])
    return rows


def _wp_table(wp):
    lines = [
        "| method | setting | time [ms] | first call [s] | work | distance | stop time | wear | "
        "deposit | largest | within 0.1% | note |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in wp.rows:
        e = r["errs"] or {}
        within = "" if not e else ("yes" if e["max"] <= ACCURACY else "no")
        t = NA if r["time"] is None else f"{r['time'] * 1e3:.2f}"
        first = "" if r["first"] is None else f"{r['first']:.1f}"
        lines.append(
            f"| {r['method']} | {r['setting']} | {t} | {first} | {r['work']} | "
            + " | ".join(_fmt_err(e.get(k)) for k in ("distance", "stop_time", "wear", "deposit",
                                                       "max"))
            + f" | {within} | {r['note']} |"
        )  # fmt: skip
    return lines


def write_results(tab, targets, wp, quick, elapsed, path=RESULTS, reverse=True, clock=None):
    v = _versions()
    steps = WP_STEPS_QUICK if quick else WP_STEPS
    rtols = WP_RTOLS_QUICK if quick else WP_RTOLS
    n_sweep = SWEEP_N_QUICK if quick else SWEEP_N
    lines = [
        "# Benchmark results",
        "",
        f"Written by `python -m benchmarks{' --quick' if quick else ''}"
        f"{' --reverse' if quick and reverse else ''}` on "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} in {elapsed:.0f} s.",
        "",
        f"- mode: **{'quick' if quick else 'full'}**"
        + ((f" (work–precision at {len(steps)} steps and {len(rtols)} tolerances; sweeps of "
            f"{n_sweep:,} scenarios, not 10 000, subsample of {SUBSAMPLE_QUICK}; Jacobian for 4 "
            "unknowns only; no in-process sweep rows, no slow peers"
            + ("" if reverse else "; no reverse-mode gradient or memory figures") + ")")
           if quick else ""),
        f"- engine measured: {_engine_state()}",
        f"- machine: {platform.machine()}, {_cpu_model()}, {os.cpu_count()} CPU cores, "
        f"{platform.system()} {platform.release()}",
        "- **shared machine**: other engineers' tests ran concurrently on the same cores, so "
        "absolute timings are noisy (±20% and more); the ratios below were measured in this one "
        "run and are the figures to compare.",
        "- load average (1, 5, 15 min) when the report was written: "
        + ", ".join(f"{x:.1f}" for x in os.getloadavg()) + f" on {os.cpu_count()} cores",
        f"- JAX devices in the benchmark's process: {jax.device_count()} × "
        f"{jax.devices()[0].platform} (float64 enabled there; the `user` rows ran in a fresh "
        "process with none of the benchmark's settings)",
        "- versions: " + ", ".join(f"{k} {x}" for k, x in v.items()),
        *([("- suite time by section: " + ", ".join(f"{n} {t:.0f} s" for n, t in clock.times))]
          if clock else []),
        "",
        "## Targets",
        "",
        "| # | target | measured | result | gap |",
        "|---|---|---|---|---|",
    ]
    for key, text, measured, res, gap in targets:
        lines.append(f"| {key[1]} | {text} | {measured} | {res} | {gap} |")
    lines += [
        "",
        "## One scenario: work–precision",
        "",
        "The paper's case `Maneuver(20.0, -1.5, 700.0, 450.0)`, float64, the full trajectory "
        "of every run. Reference: " + wp.ref_note + ". Errors are relative to the reference: "
        "stopping distance, stop time, the largest over the wheels of total wear, and the "
        "deposit profile (each wheel's mark deposit at the run's own samples of its path "
        "against the reference interpolated there, L∞ difference over the reference's peak, "
        "the largest over the wheels); *largest* is the largest of the four, and *within 0.1%* "
        "asks it to be ≤ 1e-3. Time: the median wall time of the call as a user makes it "
        "(`tj.simulate(params, man, dt=dt)`, compiled; its first call, compile included, in "
        "its own column; the Numba kernels compile once, see the `numba` rows). Adaptive "
        f"solvers: atol = rtol × {ATOL_PER_RTOL:g}, output at their own steps, the stop latch "
        "integrated as an ODE with a terminal event at ℓ = 1e-6 (SciPy) or to the horizon "
        "(diffrax); their deposit is computed from the state at each output step, outside the "
        "timed call. *NumPy RHS*: `benchmarks/reference_numpy.py`; *Numba RHS*: the Numba "
        "port's right-hand side called from SciPy.",
        "",
        *_wp_table(wp),
        "",
        "## Figures",
        "",
        "| section | figure | value | unit | note |",
        "|---|---|---|---|---|",
    ]
    for s, f, val, unit, note in tab.rows:
        lines.append(f"| {s} | {f.strip()} | {_fmt(val)} | {unit} | {note} |")
    lines += ["", _analysis()]
    path.write_text("\n".join(lines) + "\n")
    print(f"wrote {path}")


def _analysis():
    path = Path(__file__).resolve().parent / "analysis.md"
    return path.read_text() if path.exists() else ""


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="fewer steps and tolerances, sweeps of 500 scenarios; ~3 minutes")
    ap.add_argument("--reverse", action="store_true",
                    help="with --quick: also the reverse-mode gradient and peak-memory figures "
                         "(their compiles take minutes on 2 cores; always on in full mode)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="where to write RESULTS.md")
    args = ap.parse_args(argv)
    quick = args.quick
    reverse = args.reverse or not quick
    steps = WP_STEPS_QUICK if quick else WP_STEPS
    rtols = WP_RTOLS_QUICK if quick else WP_RTOLS
    reps = 3 if quick else REPS
    t0 = time.perf_counter()
    tab = Table()
    clock = Stages()

    def guard(section, fn, default=None):
        """Run one section; a failure (the engine changing under the suite) becomes a
        row of the report instead of ending the run."""
        try:
            return fn()
        except Exception as e:
            traceback.print_exc()
            tab.add(section, f"{section}: section failed", NA, "", _short(e, 240))
            return default

    clock.start("one scenario: reference run")
    ref_run = guard("one scenario", lambda: bench_reference(quick))
    acc, numba_info = {}, {}
    if ref_run is None:
        wp = WorkPrecision(None, "the reference run failed (see the figures)")
    else:
        wp, params, man, horizon = ref_run
        clock.start("one scenario: tj.simulate at each step")
        jax_runs = guard("one scenario", lambda: bench_rk4_jax(wp, params, man, steps, reps), {})
        guard("simulate", lambda: bench_simulate(tab, quick, params, man, horizon, jax_runs))
        clock.start("one scenario: Numba port")
        numba_info = guard("numba", lambda: bench_numba(tab, wp, params, man, horizon, steps,
                                                        jax_runs), {})  # fmt: skip
        clock.start("one scenario: SciPy")
        guard("peers", lambda: bench_rhs_cost(tab, params, man, numba_info))
        guard("peers", lambda: bench_scipy(wp, params, man, horizon, rtols,
                                           2 if quick else REPS, numba_info))  # fmt: skip
        clock.start("one scenario: diffrax")
        guard("peers", lambda: bench_diffrax(wp, params, man, horizon, rtols, reps))
        if not quick:
            clock.start("one scenario: slow peers")
            guard("peers", lambda: bench_slow_peers(tab, params, man, jax_runs))
        acc = guard("one scenario", lambda: accuracy_matched(tab, wp), {})
    clock.start("sweeps as a user gets them (fresh processes) and their accuracy")
    user = guard("user", lambda: bench_user(tab, quick), {})
    if not quick:
        clock.start("sweeps in this process")
        guard("sweep", lambda: bench_sweep_in_process(tab, quick))
    clock.start("jacobians")
    jac = guard("jacobian", lambda: bench_jacobian(tab, quick, reverse), {})
    jac_rec = guard("jacobian", lambda: bench_reconstruction_jacobian(tab, quick), {})
    if reverse:
        clock.start("memory")
        guard("memory", lambda: bench_memory(tab, quick))
    else:
        tab.add("memory", "grad over batch 100, peak (3 checkpoint variants)", NA, "",
                "skipped: --quick without --reverse (each compile ≈ 50 s here)")
    clock.start("twqd reconstruct")
    rec = guard("reconstruct", lambda: bench_reconstruct(tab, quick), {})
    clock.stop()
    targets = evaluate_targets(acc, numba_info, user, jac, jac_rec, rec, quick, reverse)
    elapsed = time.perf_counter() - t0
    print()
    for key, text, measured, res, gap in targets:
        print(f"{res:5s} {key}: {text}\n       measured: {measured}\n       {gap}")
    write_results(tab, targets, wp, quick, elapsed, args.out, reverse, clock)
    return 0


if __name__ == "__main__":
    sys.exit(main())
