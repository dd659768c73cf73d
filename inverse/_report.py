"""Reporting a :class:`~inverse.Reconstruction`: the text table and the fit plot.

Values are in SI units (those of ``inverse.UNITS``); deposits are shown in mg/m
(kg/m × 10⁶) in plots. The JSON record is :meth:`Reconstruction.to_dict`.
"""

from __future__ import annotations

import math

import numpy as np

import twqd_jax as tj

from ._observations import WHEELS
from ._priors import unit_of


def _fmt(x, unit):
    if not math.isfinite(x):
        return "inf"
    if unit in ("N m",):
        return f"{x:.1f}"
    return f"{x:.4g}" if 1e-3 <= abs(x) < 1e4 or x == 0 else f"{x:.4e}"


def format_budget(rec) -> list:
    """Lines of the uncertainty budget: per reported unknown, the share of its variance
    from measurement noise and from each prior."""
    if not rec.budget:
        return []
    sources = []
    for shares in rec.budget.values():
        sources += [k for k in shares if k not in sources]
    head = ["unknown"] + sources
    rows = [head] + [
        [n] + [f"{100 * rec.budget[n].get(k, 0.0):.1f}%" for k in sources]
        for n in rec.unknowns if n in rec.budget
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["uncertainty budget (share of each variance):"]
    lines += ["  " + "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in
                               enumerate(zip(r, widths))) for r in rows]  # fmt: skip
    return lines


def format_table(rec) -> str:
    """Plain-text table of a :class:`~inverse.Reconstruction`: estimate, ±std and 95%
    interval per unknown in its SI unit (m/s, rad, N m, s; the friction scale is
    dimensionless), v0 also in km/h, the skid-formula baseline [m/s] with the difference,
    and warnings for poorly determined directions."""
    rows = [("unknown", "estimate", "± std", "95% interval", "unit")]
    for j, name in enumerate(rec.unknowns):
        unit = unit_of(name)
        lo, hi = rec.ci95[j]
        rows.append((
            name, _fmt(rec.values[name], unit), _fmt(rec.std[j], unit),
            f"[{_fmt(lo, unit)}, {_fmt(hi, unit)}]", unit,
        ))  # fmt: skip
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    v0 = float(rec.estimate.v0)
    d = v0 - rec.skid_formula_v0
    rel = d / rec.skid_formula_v0 if rec.skid_formula_v0 > 0 else float("nan")
    prior = rec.info.get("impact_prior")
    if rec.info.get("end") == "impact":
        formula = (f"sqrt(v_i^2 + 2 mu g d) with v_i = {prior[0]:.2f} m/s (the impact-speed "
                   "prior)" if prior else "sqrt(2 mu g d) (to a stop: a lower bound, the "
                   "impact speed unknown)")  # fmt: skip
    else:
        formula = "sqrt(2 mu g d)"
    j = list(rec.unknowns).index("v0") if "v0" in rec.unknowns else None
    v0_line = f"v0 = {v0:.3f} m/s = {v0 * 3.6:.2f} km/h"
    if j is not None:
        lo, hi = rec.ci95[j]
        v0_line += f", 95% interval [{lo * 3.6:.1f}, {hi * 3.6:.1f}] km/h"
    if "impact_speed" in rec.values:
        k = list(rec.unknowns).index("impact_speed")
        vi = rec.values["impact_speed"]
        v0_line += (f"; speed at the impact {vi:.2f} ± {rec.std[k]:.2f} m/s "
                    f"({vi * 3.6:.1f} km/h)")  # fmt: skip
    lines += [
        "",
        v0_line,
        f"skid-formula baseline: v0 = {formula} = {rec.skid_formula_v0:.3f} m/s "
        f"({rec.skid_formula_v0 * 3.6:.2f} km/h; mu = {rec.skid_mu:.3f}, d = {rec.skid_distance:.2f} m "
        f"longest mark); reconstruction - baseline = {d:+.3f} m/s ({rel:+.1%})",
        f"fit: loss {rec.loss:.6g}, {'converged' if rec.converged else 'NOT CONVERGED'} after "
        f"{rec.n_iterations} iterations (best of {len(rec.starts)} starts; "
        f"{sum(s['converged'] for s in rec.starts)} converged), condition number "
        f"{rec.identifiability['condition_number']:.3g}"
        + (f", intensity scale {rec.intensity_scale:.6g} per kg/m" if rec.relative else ""),
    ]
    budget = format_budget(rec)
    if budget:
        lines += [""] + budget
    for n in rec.notes:
        lines.append(f"note: {n}")
    for w in rec.warnings:
        lines.append(f"WARNING: {w}")
    return "\n".join(lines)


def plot_fit(rec, path) -> None:
    """Write the fit plot (PNG) to ``path``: per observed wheel, observed vs fitted
    deposit [mg/m; the file's unit in relative mode] along the mark s [m] (the readings
    and the fitted mean over each reading's cell), and the weighted (dimensionless)
    residuals below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs = rec.observation
    unit = "intensity (file unit)" if rec.relative else "deposit [mg/m]"
    conv = 1.0 if rec.relative else tj.KG_TO_MG
    wheels = obs.wheels
    fig, axes = plt.subplots(2, len(wheels), figsize=(4.2 * len(wheels), 6.4), squeeze=False,
                             sharex="col", gridspec_kw=dict(height_ratios=[3, 1.3]))  # fmt: skip
    for i, name in enumerate(wheels):
        w = WHEELS.index(name)
        sel = obs.wheel == w
        ax, axr = axes[0, i], axes[1, i]
        ax.plot(obs.s[sel], obs.deposit[sel] * conv, ".", ms=3, color="0.35", label="observed")
        ax.plot(obs.s[sel], rec.predicted[sel] * conv, "-", lw=1.4, color="C3",
                label="fitted (cell mean)")  # fmt: skip
        ax.set_xlim(0, float(np.max(obs.s[sel])) * 1.02 + 0.1)
        ax.set_title(name)
        ax.grid(alpha=0.3)
        axr.axhline(0, color="0.5", lw=0.8)
        axr.plot(obs.s[sel], rec.residuals[sel], ".", ms=3, color="C3")
        axr.set_xlabel("s along the mark [m]")
        axr.grid(alpha=0.3)
        if i == 0:
            ax.set_ylabel(unit)
            axr.set_ylabel("weighted residual")
            ax.legend(fontsize=8)
    txt = ", ".join(
        f"{n} = {rec.values[n]:.4g} ± {rec.std[j]:.2g} {unit_of(n)}" for j, n in enumerate(rec.unknowns)
    )
    fig.suptitle(f"Reconstruction: {txt}\nskid formula v0 = {rec.skid_formula_v0:.3g} m/s",
                 fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
