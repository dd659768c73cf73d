"""Our versions of the paper's figures, with its quoted values marked (docs/model.md §9).

* Fig. 4 — simplified (Persson-type) kinetic friction vs Savkoor's law at 0.3 MPa.
* Fig. 9 — yaw rate and speed of the validation manoeuvre (25 km/h, −1 rad, 600/400 N m).
* Figs. 10–17 — wear of each tire and the four wear differences against time for the
  speed, brake, steering and road sweeps of the paper's case table (docs/model.md §9).
* A tornado chart: the change of the total wear (four tires) and of the stopping
  distance at the paper's reference case for ±10% of each input, from real runs, with
  the linearised elasticities beside them (labelled).

Every figure is a PNG with labelled axes and units; wear is in mg. Runs that spin are
drawn dotted and say so in the legend (the paper's trends are read on runs that do not).
The scenario runs go through :func:`~twqd_jax.sweep` with full series: one batched call
for the manoeuvre sweeps and one, with batched road leaves, for the road sweep.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

from ._design import stack_params
from ._friction import persson_components, savkoor_friction
from ._maneuver import MANEUVER_FIELDS, REFERENCE_MANEUVER, Maneuver
from ._params import ROADS, default_params
from ._simulate import DEFAULT_DT
from ._sensitivity import tornado_table
from ._sweep import sweep
from ._units import KG_TO_MG
from ._wear import DIFFERENCES, WHEELS, differences

# the paper's panels: (a) right front, (b) left front, (c) right rear, (d) left rear
PANEL_WHEELS = (
    ("FR", "right-front"),
    ("FL", "left-front"),
    ("RR", "right-rear"),
    ("RL", "left-rear"),
)
DIFF_TITLES = {
    "front_axle": "front axle  W_FL − W_FR",
    "rear_axle": "rear axle  W_RL − W_RR",
    "right_side": "right side  W_FR − W_RR",
    "left_side": "left side  W_FL − W_RL",
}

# the paper's case table (docs/model.md §9) (steering-wheel angles; N m per wheel; dry asphalt unless noted)
VALIDATION = Maneuver(25.0 / 3.6, -1.0, 600.0, 400.0)
SWEEPS = {
    "speed": [(f"{v:g} m/s", Maneuver(v, -1.5, 700.0, 450.0)) for v in (15.0, 20.0, 25.0)],
    "brake": [
        (f"{f:g}/{r:g} N m", Maneuver(20.0, -1.5, f, r))
        for f, r in ((600.0, 350.0), (700.0, 450.0), (800.0, 550.0))
    ],
    "steer": [(f"{s:g} rad", Maneuver(20.0, s, 700.0, 450.0)) for s in (-1.0, -1.5, -2.0)],
}
ROAD_CASE = Maneuver(20.0, -1.5, 800.0, 550.0)
FIGURE_NUMBERS = {"speed": (10, 11), "brake": (12, 13), "steer": (14, 15), "road": (16, 17)}

# The paper's quoted values [mg] (docs/model.md §9, and the Fig. 13 values of the paper's text).
# Per figure: panel key -> list of (case label or None for "case not stated", value).
PAPER_WEAR = {
    10: {
        w: [
            (c, v)
            for c, v in zip(
                ("15 m/s", "20 m/s", "25 m/s"),
                (0.08, 0.12, 0.25) if w in ("FR", "FL") else (0.02, 0.035, 0.08),
            )
        ]
        for w in ("FR", "FL", "RR", "RL")
    },
    12: {"FR": [(None, 0.16)], "FL": [(None, 0.17)], "RR": [(None, 0.07)], "RL": [(None, 0.06)]},
    14: {},
    16: {"FR": [(None, 0.2)], "FL": [(None, 0.2)]},
}
PAPER_DIFF = {
    11: {
        "front_axle": [("25 m/s", 0.006)],
        "rear_axle": [("25 m/s", 0.03)],
        "right_side": [("25 m/s", 0.102)],
        "left_side": [("25 m/s", 0.108)],
    },
    13: {
        "front_axle": [(None, 0.0008)],
        "rear_axle": [(None, 0.09)],
        "right_side": [(None, 0.08)],
        "left_side": [(None, 0.08)],
    },
    15: {},
    17: {"rear_axle": [(None, 0.06)], "right_side": [(None, 0.08)], "left_side": [(None, 0.08)]},
}
COLORS = ("tab:blue", "tab:orange", "tab:green")
TORNADO_WRT_FAST = (
    "v0",
    "steering_wheel_angle",
    "brake_torque_front",
    "brake_torque_rear",
    "road.mu_scale",
    "rubber.wear_b",
)
TORNADO_WRT = TORNADO_WRT_FAST + ("road.h_rms", "road.hurst", "rubber.E0", "vehicle.i_s")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 10, "legend.fontsize": 8})
    return plt


def _stack_maneuvers(ms):
    return Maneuver(
        **{f: np.asarray([float(getattr(m, f)) for m in ms]) for f in MANEUVER_FIELDS}
    )


def run_cases(params=None, *, dt=DEFAULT_DT, progress=False, road_params=None):
    """Run every scenario of the paper's case table (docs/model.md §9) with full series.

    Args:
        params: dry-asphalt :class:`~twqd_jax.Params` of the manoeuvre sweeps (default
            :func:`~twqd_jax.default_params`).
        dt: RK4 step [s].
        road_params: list of (label, Params) for the road sweep, in ``params``' friction
            model (all the scenarios run as one sweep); default the three presets.

    Returns:
        dict: ``"validation"`` → (labels, SweepResult), and the same for ``"speed"``,
        ``"brake"``, ``"steer"``, ``"road"``.
    """
    params = default_params() if params is None else params
    mans = [VALIDATION] + [m for cases in SWEEPS.values() for _, m in cases]
    if road_params is None:
        road_params = [(r.replace("_", " "), default_params(r, params.road.model)) for r in ROADS]
    # one sweep of every scenario, the road cases on their own parameters: one compiled
    # program where a sweep on shared parameters and one on stacked parameters were two
    n = len(mans)
    stacked = stack_params([params] * n + [p for _, p in road_params])
    man = _stack_maneuvers(mans + [ROAD_CASE] * len(road_params))
    res = sweep(stacked, man, dt=dt, full_series=True, progress=progress)
    out = {"validation": (["validation"], _subset(res, [0]))}
    i = 1
    for name, cases in SWEEPS.items():
        out[name] = ([lab for lab, _ in cases], _subset(res, list(range(i, i + len(cases)))))
        i += len(cases)
    out["road"] = ([lab for lab, _ in road_params], _subset(res, list(range(n, len(res)))))
    return out


def _subset(res, idx):
    import dataclasses

    import jax

    take = lambda x: None if x is None else np.asarray(x)[idx]  # noqa: E731
    return dataclasses.replace(
        res,
        inputs={k: np.asarray(v)[idx] for k, v in res.inputs.items()},
        summary=jax.tree_util.tree_map(take, res.summary),
        series=jax.tree_util.tree_map(take, res.series),
    )


def _t_end(res):
    st = np.asarray(res.summary.stop_time, dtype=float)
    return float(np.nanmax(st)) * 1.05 + 0.2


def _label(lab, res, i):
    return lab + ("  (spins)" if bool(res.summary.spun[i]) else "")


def _mark(ax, quoted, labels, *, symmetric=False):
    for case, value in quoted:
        color = COLORS[labels.index(case)] if case in labels else "k"
        text = f"paper {value:g} mg" + (f" ({case})" if case else " (case not stated)")
        for sgn in (1, -1) if symmetric else (1,):
            ax.axhline(
                sgn * value,
                color=color,
                ls="--",
                lw=1.0,
                alpha=0.8,
                label=text if sgn == 1 else None,
            )


def _finish_time_panels(plt, fig, axes, res, suptitle, path):
    """Common tail of the 2 × 2 time-series figures: x labels and range, title, save."""
    for ax in axes[1]:
        ax.set_xlabel("time since brake/steer onset [s]")
    axes[0, 0].set_xlim(0, _t_end(res))
    fig.suptitle(suptitle)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def fig_wear(path, labels, res, number, title):
    """Four panels of cumulative wear [mg] against time [s], one line per case."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    t = np.asarray(res.series.t[0])
    quoted = PAPER_WEAR.get(number, {})
    for ax, (w, name), letter in zip(axes.flat, PANEL_WHEELS, "abcd"):
        j = WHEELS.index(w)
        for i, lab in enumerate(labels):
            ls = ":" if bool(res.summary.spun[i]) else "-"
            ax.plot(
                t,
                np.asarray(res.series.wear[i, :, j]) * KG_TO_MG,
                color=COLORS[i],
                ls=ls,
                label=_label(lab, res, i),
            )
        _mark(ax, quoted.get(w, []), labels)
        ax.set_title(f"({letter}) {name} tire ({w})")
        ax.set_ylabel("wear quantity [mg]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left")
    _finish_time_panels(
        plt, fig, axes, res, f"Fig. {number} (ours): {title} — wear of each tire", path
    )


def fig_diff(path, labels, res, number, title):
    """Four panels of the signed wear differences [mg] against time [s]."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    t = np.asarray(res.series.t[0])
    quoted = PAPER_DIFF.get(number, {})
    diffs = differences(np.asarray(res.series.wear))
    for ax, d, letter in zip(axes.flat, DIFFERENCES, "abcd"):
        for i, lab in enumerate(labels):
            ls = ":" if bool(res.summary.spun[i]) else "-"
            ax.plot(
                t,
                np.asarray(diffs[d][i]) * KG_TO_MG,
                color=COLORS[i],
                ls=ls,
                label=_label(lab, res, i),
            )
        _mark(ax, quoted.get(d, []), labels, symmetric=True)
        ax.set_title(f"({letter}) {DIFF_TITLES[d]}")
        ax.set_ylabel("wear difference [mg]")
        ax.axhline(0.0, color="0.5", lw=0.5)
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
    _finish_time_panels(
        plt, fig, axes, res,
        f"Fig. {number} (ours): {title} — wear differences (paper: biggest |ΔW|)", path,
    )  # fmt: skip


def fig4(path, params=None, *, n_speeds=60):
    """Simplified kinetic friction vs Savkoor at σ0 = 0.3 MPa, with the relative difference."""
    plt = _plt()
    params = default_params() if params is None else params
    v = np.logspace(-2, math.log10(30.0), n_speeds)
    fig, (ax, ax2) = plt.subplots(
        2, 1, figsize=(8, 7), sharex=True, gridspec_kw={"height_ratios": [2, 1]}
    )
    worst = {}
    for road, color in zip(("dry_asphalt", "wet_asphalt"), ("tab:red", "tab:blue")):
        p = default_params(road)
        comp = persson_components(v, p.road, p.rubber)
        mu_p = np.asarray(comp["mu"])
        mu_s = np.asarray(savkoor_friction(v, p.road))
        name = road.replace("_", " ")
        ax.plot(v, mu_p, color=color, label=f"simplified model, {name}")
        ax.plot(v, mu_s, color=color, ls="--", label=f"Savkoor, {name}")
        if road == "dry_asphalt":
            ax.plot(
                v,
                np.asarray(comp["mu_hys"]),
                color=color,
                ls=":",
                lw=1,
                label="  hysteresis part (dry)",
            )
        rel = (mu_p - mu_s) / mu_s * 100.0
        worst[road] = float(np.max(np.abs(rel)))
        ax2.plot(v, rel, color=color, label=f"{name}: max |Δ| = {worst[road]:.1f}%")
    ax2.axhspan(-3, 3, color="0.85", label="paper: < 3%")
    ax.set_ylabel("kinetic friction coefficient μ_k [-]")
    ax.set_title("Fig. 4 (ours): simplified kinetic friction vs Savkoor, σ0 = 0.3 MPa")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ax2.set_xscale("log")
    ax2.set_xlabel("sliding speed [m/s]")
    ax2.set_ylabel("(simplified − Savkoor) / Savkoor [%]")
    ax2.grid(alpha=0.3, which="both")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return worst


def fig9(path, res):
    """Yaw rate [rad/s] and speed [km/h] of the validation manoeuvre, paper peak marked."""
    plt = _plt()
    s = res.series
    t = np.asarray(s.t[0])
    r = np.asarray(s.yaw_rate[0])
    speed = np.hypot(np.asarray(s.u[0]), np.asarray(s.v[0])) * 3.6
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    a1.plot(t, r, label=f"model (peak {float(res.summary.peak_yaw_rate[0]):.3f} rad/s)")
    a1.axhline(-0.08, color="k", ls="--", lw=1, label="paper: peak ≈ 0.08 rad/s (right turn)")
    a1.set_xlabel("time since onset [s]")
    a1.set_ylabel("yaw rate [rad/s]  (negative: right turn)")
    a1.set_title("(a) yaw rate")
    a2.plot(t, speed, label="model")
    a2.set_xlabel("time since onset [s]")
    a2.set_ylabel("speed [km/h]")
    a2.set_title("(b) braking speed")
    t_end = _t_end(res)
    for a in (a1, a2):
        a.set_xlim(0, t_end)
        a.grid(alpha=0.3)
        a.legend()
    fig.suptitle("Fig. 9 (ours): validation manoeuvre 25 km/h, −1 rad, 600/400 N m, dry asphalt")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def tornado(path, params=None, *, wrt=TORNADO_WRT, dt=DEFAULT_DT, maneuver=None):
    """Tornado chart: change of total wear and stopping distance for ±10% of each input.

    The bars are real runs (:func:`~twqd_jax.tornado_table`: one sweep of the point and
    each input at 0.9× and 1.1×) at the paper's reference case (20 m/s, −1.5 rad,
    700/450 N m); the black ticks are the linearised ±ε·10% of
    :func:`~twqd_jax.sensitivity`, labelled as such. Returns the
    :class:`~twqd_jax.TornadoTable`.
    """
    plt = _plt()
    params = default_params() if params is None else params
    maneuver = Maneuver(**REFERENCE_MANEUVER) if maneuver is None else maneuver
    outs = ("total_wear_all", "stopping_distance")
    tab = tornado_table(params, maneuver, wrt=wrt, outputs=outs, dt=dt, linearised=True)
    fig, axes = plt.subplots(1, 2, figsize=(11, 0.45 * len(wrt) + 1.8))
    titles = {"total_wear_all": "total wear (four tires)", "stopping_distance": "stopping distance"}
    for ax, o in zip(axes, outs):
        i = tab.outputs.index(o)
        up = np.nan_to_num(tab.change_plus[i]) * 100.0
        down = np.nan_to_num(tab.change_minus[i]) * 100.0
        lin = np.nan_to_num(tab.linearised[i]) * 100.0
        order = np.argsort(np.maximum(np.abs(up), np.abs(down)))
        names = [tab.inputs[k] for k in order]
        rows = np.arange(len(order))
        ax.barh(rows, up[order], color="tab:red", label="+10% of the input (run)")
        ax.barh(rows, down[order], color="tab:blue", label="−10% of the input (run)")
        ax.plot(np.concatenate([lin[order], -lin[order]]), np.concatenate([rows, rows]), "k|",
                ms=14, mew=2, label="linearised ±ε·10%")  # fmt: skip
        ax.set_yticks(rows)
        ax.set_yticklabels(names)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel(f"change of {titles[o]} [%]")
        y = tab.y[i]
        val = f"{y * KG_TO_MG:.3f} mg" if o.startswith("total") else f"{y:.1f} m"
        ax.set_title(f"{titles[o]} = {val} at the reference case")
        ax.grid(alpha=0.3, axis="x")
        ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(
        "Sensitivity (runs at ±10% of each input): 20 m/s, −1.5 rad, 700/450 N m"
        + ("  — the reference run spins" if bool(tab.spun[0]) else "")
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return tab


def make_figures(out_dir, *, params=None, fast=False, progress=False):
    """Write every figure into ``out_dir``; returns the list of paths written.

    Args:
        out_dir: folder (created).  params: dry-asphalt parameters (default presets).
        fast: fewer friction-curve points (the step is :data:`~twqd_jax.DEFAULT_DT`
            either way) and a tornado
            over the manoeuvre inputs and table-free leaves only — for tests.
        progress: print what is being done to stderr.
    """
    os.makedirs(out_dir, exist_ok=True)
    dt = DEFAULT_DT
    paths = []

    def say(msg):
        if progress:
            print(f"twqd figures: {msg}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    p = os.path.join(out_dir, "fig04_friction_vs_savkoor.png")
    fig4(p, params, n_speeds=25 if fast else 60)
    paths.append(p)
    say(f"Fig. 4 ({time.perf_counter() - t0:.0f} s)")
    cases = run_cases(params, dt=dt, progress=progress)
    say(f"scenario runs ({time.perf_counter() - t0:.0f} s)")
    p = os.path.join(out_dir, "fig09_validation_yaw_rate_speed.png")
    fig9(p, cases["validation"][1])
    paths.append(p)
    titles = {
        "speed": "vehicle speed sweep (−1.5 rad, 700/450 N m)",
        "brake": "brake torque sweep (20 m/s, −1.5 rad)",
        "steer": "steering sweep (20 m/s, 700/450 N m)",
        "road": "road surface sweep (20 m/s, −1.5 rad, 800/550 N m)",
    }
    for name, (nw, nd) in FIGURE_NUMBERS.items():
        labels, res = cases[name]
        p = os.path.join(out_dir, f"fig{nw:02d}_{name}_sweep_wear.png")
        fig_wear(p, labels, res, nw, titles[name])
        paths.append(p)
        p = os.path.join(out_dir, f"fig{nd:02d}_{name}_sweep_differences.png")
        fig_diff(p, labels, res, nd, titles[name])
        paths.append(p)
    say(f"Figs. 9-17 ({time.perf_counter() - t0:.0f} s)")
    p = os.path.join(out_dir, "tornado_wear_stopping_distance.png")
    tornado(p, params, wrt=TORNADO_WRT_FAST if fast else TORNADO_WRT, dt=dt)
    paths.append(p)
    say(f"tornado ({time.perf_counter() - t0:.0f} s)")
    return paths


FIGURE_FILES = (
    "fig04_friction_vs_savkoor.png",
    "fig09_validation_yaw_rate_speed.png",
    "fig10_speed_sweep_wear.png",
    "fig11_speed_sweep_differences.png",
    "fig12_brake_sweep_wear.png",
    "fig13_brake_sweep_differences.png",
    "fig14_steer_sweep_wear.png",
    "fig15_steer_sweep_differences.png",
    "fig16_road_sweep_wear.png",
    "fig17_road_sweep_differences.png",
    "tornado_wear_stopping_distance.png",
)
