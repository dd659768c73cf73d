"""Reporting a :class:`~inverse.Reconstruction`: the text table, the fit plot, and the
report a reconstruction hands over (``reconstruction.json`` and ``report.html``).

Values are in SI units (those of ``inverse.UNITS``); deposits are shown in mg/m
(kg/m × 10⁶) in plots. The fit's own record is :meth:`Reconstruction.to_dict`;
:func:`report_record` adds what makes a result checkable and reproducible (schema
version, software and library versions, date, command, input files with SHA-256, the full
parameter tree, priors, speeds in km/h and mph, baselines, warnings, assumptions;
docs/report-schema.md), and :func:`write_report` writes it with the HTML report
(:mod:`inverse._html`).
"""

from __future__ import annotations

import datetime
import hashlib
import io
import json
import math
import os
import platform

import numpy as np

import twqd_jax as tj

from ._baseline import drag_factor_speed, phased_speed
from ._observations import WHEELS
from ._priors import IMPACT_SPEED, unit_of

SCHEMA_VERSION = 1
"""Version of the layout of ``reconstruction.json`` (docs/report-schema.md); raised when a
key is removed or changes meaning."""
JSON_DIGITS = 10
"""Significant digits of every float in ``reconstruction.json``: the fit runs in float64
(15–16 digits), but its tolerances and the Gauss–Newton linearisation leave far fewer
meaningful; 10 keeps every digit that means anything and drops the binary noise."""
MPH = 0.44704  # m/s per mile per hour (exact)
KMH = 3.6  # km/h per m/s
SPEEDS = ("v0", IMPACT_SPEED)  # reported also in km/h and mph
LIBRARIES = ("jax", "jaxlib", "numpy", "optax", "matplotlib")

ASSUMPTIONS = (
    # docs/model.md §1.1, §4.1: the vehicle model
    "The vehicle is a rigid 9-degree-of-freedom body (longitudinal, lateral, yaw, roll, "
    "pitch, four wheel spins) on a flat road; no wheel lifts off (docs/model.md §4).",
    # §1.4, §4.2
    "The manoeuvre starts at the braking onset (s = 0 of every mark): the brake torques "
    "per wheel (front and rear) and the steering-wheel angle ramp up over the ramp time "
    "and are then held constant to the end of the marks (docs/model.md §1.4, §4.2).",
    # §3.3
    "Tire forces follow the Fiala combined-slip model with first-order slip relaxation "
    "(docs/model.md §3, §11.7).",
    # §2, §11.3
    "Sliding friction depends on the sliding speed only (contact pressure held at its "
    "nominal value), from the road's roughness and the rubber's viscoelasticity or "
    "Savkoor's law, times one friction scale for the whole mark (docs/model.md §2, §11.3).",
    # §5.1, §5.4
    "Rubber is laid at the wear rate w = a·P^b of the friction power P; the deposit per "
    "metre of a wheel's path is what the survey measured (docs/model.md §5).",
    # §8.1, §8.3
    "Each reading is the mean deposit over its measurement cell; reading errors are "
    "multiplicative (5%) plus an additive floor, or the sigma column, with AR(1) "
    "correlation along a mark estimated from the residuals (docs/model.md §8.1, §8.3, §8.14).",
    # §8.1
    "A reading of deposit 0 past the visible end of a mark is evidence that the mark "
    "ended there (docs/model.md §8.1).",
    # §8.12
    "Inputs not known exactly are carried as priors (normal or log-normal, independent "
    "of each other); the intervals are marginal over them (docs/model.md §8.12).",
    # §8.8, §8.16
    "Intervals are 95% Gauss–Newton (Laplace) intervals of the linearised problem; v0's "
    "comes from its profile likelihood unless the profile is switched off "
    "(docs/model.md §8.8, §8.16).",
    # §8.13
    "At rest: the vehicle stopped at the end of its marks. At an impact: it reached the "
    "impact point still moving, and the fit ends there (docs/model.md §8.13).",
    # §8.11
    "The skid-formula baselines take a constant deceleration over the longest mark "
    "(docs/model.md §8.11).",
)
"""The modelling assumptions, in plain words, listed in every report. One place: they
summarise docs/model.md §1–§5 and §8 (the sections named in each)."""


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
    residuals below; after a history fit (``rec.profiles``) a bottom panel with each
    recovered input history against time from the onset [s] (N m per wheel or rad), its
    knots and a ±1.96 sd band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs = rec.observation
    unit = "intensity (file unit)" if rec.relative else "deposit [mg/m]"
    conv = 1.0 if rec.relative else tj.KG_TO_MG
    wheels = obs.wheels
    hist = bool(getattr(rec, "profiles", None))
    ratios = [3, 1.3] + ([2.2] if hist else [])
    fig, axes = plt.subplots(len(ratios), len(wheels), squeeze=False, sharex="col",
                             figsize=(4.2 * len(wheels), 6.4 + (3.0 if hist else 0.0)),
                             gridspec_kw=dict(height_ratios=ratios))  # fmt: skip
    if hist:
        _history_panel(fig, axes, rec)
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
    parts = [f"{n} = {rec.values[n]:.4g} ± {rec.std[j]:.2g} {unit_of(n)}"
             for j, n in enumerate(rec.unknowns)]  # fmt: skip
    # five unknowns a line: with the nuisances one line ran off both edges of the figure
    lines = [", ".join(parts[i:i + 5]) for i in range(0, len(parts), 5)]
    fig.suptitle("Reconstruction: " + ",\n".join(lines)
                 + f"\nskid formula v0 = {rec.skid_formula_v0:.3g} m/s", fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _history_panel(fig, axes, rec):
    """The bottom row of :func:`plot_fit`: one panel across the columns with each
    recovered history (piecewise linear through its knots) and its ±1.96 sd band."""
    gs = axes[-1, 0].get_gridspec()
    for a in axes[-1]:
        a.remove()
    ax = fig.add_subplot(gs[-1, :])
    for i, (name, prof) in enumerate(rec.profiles.items()):
        t = np.asarray(prof.times, float)
        v = np.asarray(prof.values, float)
        sd = np.asarray(rec.profiles_std.get(name, np.zeros_like(v)), float)
        sd = np.where(np.isfinite(sd), sd, 0.0)
        color = f"C{i}"
        ax.fill_between(t, v - 1.96 * sd, v + 1.96 * sd, color=color, alpha=0.2, lw=0)
        ax.plot(t, v, "o-", ms=3.5, lw=1.4, color=color, label=f"{name} [{unit_of(name)}]")
    ax.set_xlabel("time from the braking onset [s]")
    ax.set_ylabel("recovered input")
    ax.set_title("recovered input histories (knots, ±1.96 sd band)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    axes[-1, 0] = ax  # (the caller's loop uses rows 0 and 1 only)


# ---------------------------------------------------------------------------------------
# the report: reconstruction.json and report.html
# ---------------------------------------------------------------------------------------
def round_floats(x, digits: int = JSON_DIGITS):
    """Copy of a JSON-ready tree with every float rounded to ``digits`` significant digits
    (non-finite floats as None)."""
    if isinstance(x, dict):
        return {k: round_floats(v, digits) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [round_floats(v, digits) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return float(f"{x:.{digits}g}") if math.isfinite(x) else None
    return x


def sha256_of(path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


def software_versions() -> dict:
    """twqd-jax, Python, the libraries of :data:`LIBRARIES` and the platform."""
    from importlib import metadata

    def version(dist):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return None

    out = {"twqd-jax": version("twqd-jax") or getattr(tj, "__version__", None),
           "python": platform.python_version()}  # fmt: skip
    out.update({lib: version(lib) for lib in LIBRARIES})
    out["platform"] = platform.platform()
    return out


def parameter_tree(params) -> dict:
    """The parameter tree as nested dicts, SI: group → leaf → {value, unit, description},
    and the friction law."""
    tree = {"friction_law": str(params.road.model)}
    for group, infos in tj.PARAM_INFO.items():
        leaves = {}
        for name, info in infos.items():
            v = np.asarray(getattr(getattr(params, group), name), dtype=float)
            leaves[name] = dict(value=float(v) if v.ndim == 0 else v.tolist(),
                                unit=info.unit or "-", description=info.description)  # fmt: skip
        tree[group] = leaves
    return tree


def _speeds(value, lo, hi) -> dict:
    return {unit: dict(value=value * f, ci95=[lo * f, hi * f])
            for unit, f in (("km/h", KMH), ("mph", 1.0 / MPH))}  # fmt: skip


def baselines(rec, drag_factor=None) -> list:
    """The skid-formula baselines beside the fit (docs/model.md §8.11): the skid-to-stop
    formula with the model's friction (``rec.skid_formula_v0``; at an impact with the
    impact-speed prior's mean as the end speed), and, when the road's drag factor was
    measured (``drag_factor`` = (f, sd)), √(v_end² + 2 g d f) with its spread from f's."""
    v0 = float(rec.estimate.v0)
    d = float(rec.skid_distance)
    prior = rec.info.get("impact_prior")
    impact = rec.info.get("end") == "impact"
    v_end = float(prior[0]) if impact and prior else 0.0
    if impact:
        formula = ("sqrt(v_i^2 + 2 mu g d), v_i the impact-speed prior's mean" if prior else
                   "sqrt(2 mu g d): to a stop, a lower bound (the impact speed unknown)")
    else:
        formula = "sqrt(2 mu g d)"
    out = [dict(name="skid formula, model friction", formula=formula, v0=rec.skid_formula_v0,
                std=None, mu=rec.skid_mu, drag_factor=None, distance_m=d, v_end=v_end)]  # fmt: skip
    if drag_factor is not None:
        f, sd_f = (float(x) for x in drag_factor)
        v = phased_speed(v_end, [(f, d)]) if v_end > 0 else drag_factor_speed(d, f)
        # v² = v_end² + 2 g d f: dv/df = g d / v
        sd = 9.81 * d / v * sd_f if v > 0 else None
        out.append(dict(name="skid formula, measured drag factor",
                        formula="sqrt(v_end^2 + 2 g d f)" if v_end > 0 else "sqrt(2 g d f)",
                        v0=v, std=sd, mu=None, drag_factor=f, distance_m=d, v_end=v_end))  # fmt: skip
    for b in out:
        b["km/h"], b["mph"] = b["v0"] * KMH, b["v0"] / MPH
        b["difference_m_s"] = v0 - b["v0"]
    return out


def report_record(rec, *, inputs=(), command=None, case=None, params=None, drag_factor=None,
                  python_warnings=(), created=None) -> dict:  # fmt: skip
    """The content of ``reconstruction.json`` and ``report.html`` (docs/report-schema.md):
    :meth:`Reconstruction.to_dict` with ``schema_version``, ``created_utc``,
    ``software``, ``command``, ``working_directory``, ``inputs`` (role, path, bytes,
    SHA-256), ``case`` (the settings given), ``parameters`` (the full tree, SI),
    ``priors``, speeds also in km/h and mph, ``baselines``, ``fit``, ``assumptions``,
    and the Python warnings of the run appended to ``warnings``. Floats rounded to
    :data:`JSON_DIGITS` significant digits.

    Args:
        rec: the :class:`~inverse.Reconstruction`.
        inputs: ``(role, path)`` of the input files (hashed here).
        command: the command line that reproduces the run.
        case: dict of the case's settings (:meth:`inverse._case.Case.settings`).
        params: the parameters given to the fit (default ``rec.params``, whose friction
            scale is the fitted one).
        drag_factor: (f, sd) of a measured drag factor, for its baseline.
        python_warnings: messages of the Python warnings raised during the run.
        created: a ``datetime`` (default now, UTC).
    """
    d = rec.to_dict()
    for name, entry in d["unknowns"].items():
        if name in SPEEDS:
            lo, hi = entry["ci95"]
            entry.update(_speeds(entry["value"], lo if lo is not None else math.nan,
                                 hi if hi is not None else math.nan))  # fmt: skip
    warnings = list(d.pop("warnings"))
    warnings += [w for w in dict.fromkeys(python_warnings) if w not in warnings]
    created = created or datetime.datetime.now(datetime.timezone.utc)
    n_conv = sum(bool(s["converged"]) for s in rec.starts)
    head = dict(
        schema_version=SCHEMA_VERSION,
        kind="twqd-jax reconstruction",
        created_utc=created.replace(microsecond=0).isoformat(),
        software=software_versions(),
        command=command,
        working_directory=os.getcwd(),
        inputs=[dict(role=role, path=os.fspath(path), bytes=os.path.getsize(path),
                     sha256=sha256_of(path)) for role, path in inputs],  # fmt: skip
        case=case,
        status="converged" if n_conv else "not converged",
        fit=dict(
            converged=bool(rec.converged), starts=len(rec.starts), starts_converged=n_conv,
            loss=rec.loss, n_iterations=rec.n_iterations, explained=rec.explained,
            condition_number=rec.identifiability["condition_number"],
            noise_model=rec.info.get("noise_model"), residual_variance=rec.info.get(
                "residual_variance"), ar1_rho=rec.info.get("ar1_rho"),
            end=rec.info.get("end"), impact_at_m=rec.info.get("impact_at"),
            wall_time_s=rec.info.get("wall_time_s"),
        ),  # fmt: skip
        parameters=parameter_tree(rec.params if params is None else params),
        priors=[dict(p, unit=unit_of(p["name"]),
                     origin="default" if str(p["source"]).startswith("default") else "given")
                for p in rec.info.get("priors", [])],  # fmt: skip
        baselines=baselines(rec, drag_factor),
        warnings=warnings,
        assumptions=list(ASSUMPTIONS),
    )  # fmt: skip
    return round_floats({**head, **d})


def write_report(rec, out, *, plot=True, **record_args) -> dict:
    """Write ``reconstruction.json``, ``report.html`` and (with ``plot``) ``fit.png`` to
    the folder ``out``; returns the record (:func:`report_record`, which takes
    ``record_args``). The HTML is one self-contained file, the figure embedded."""
    from ._html import render_html

    record = report_record(rec, **record_args)
    png = None
    if plot:
        buf = io.BytesIO()
        plot_fit(rec, buf)
        png = buf.getvalue()
        with open(os.path.join(out, "fit.png"), "wb") as fh:
            fh.write(png)
    with open(os.path.join(out, "reconstruction.json"), "w") as fh:
        json.dump(record, fh, indent=2, allow_nan=False)
        fh.write("\n")
    with open(os.path.join(out, "report.html"), "w", encoding="utf-8") as fh:
        fh.write(render_html(record, png))
    return record
