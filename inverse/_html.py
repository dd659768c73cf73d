"""``report.html``: the record of a reconstruction (:func:`inverse._report.report_record`)
as one self-contained HTML page — no external resources, the fit figure embedded as a
base64 PNG, a print stylesheet — with one ``<section id=...>`` per part (:data:`SECTIONS`)
so that a reader, a printer and a test find each.

SI units are named everywhere; speeds are also given in km/h and mph, wear in mg.
"""

from __future__ import annotations

import base64
import html
import json
import math

SECTIONS = ("summary", "inputs", "parameters", "priors", "estimate", "budget", "baselines",
            "fit", "warnings", "assumptions", "software", "reproduce")  # fmt: skip
"""The ids of the report's sections, in order."""

KG_TO_MG = 1e6

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 60em;
       margin: 2em auto; padding: 0 1em; color: #111; line-height: 1.4; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.2em; border-bottom:
     1px solid #999; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left; vertical-align: top; }
td.n { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
code, .mono { font-family: ui-monospace, Menlo, Consolas, monospace; font-size: 0.9em;
              word-break: break-all; }
.status-bad { color: #a00; font-weight: bold; } .status-ok { color: #060; font-weight: bold; }
.warn li { color: #8a4b00; } img { max-width: 100%; }
@media print {
  body { max-width: none; margin: 0; font-size: 10pt; }
  h2 { break-after: avoid; } table, figure, pre { break-inside: avoid; }
  section { break-inside: auto; } a { color: inherit; text-decoration: none; }
}
"""


def _e(x) -> str:
    return html.escape("" if x is None else str(x))


def _n(x, digits=4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, (int,)) and not isinstance(x, bool):
        return str(x)
    x = float(x)
    return f"{x:.{digits}g}" if x == 0 or 1e-3 <= abs(x) < 1e6 else f"{x:.{digits}e}"


def _table(head, rows, numeric=()) -> str:
    out = ["<table><thead><tr>", *(f"<th>{_e(h)}</th>" for h in head), "</tr></thead><tbody>"]
    for r in rows:
        out.append("<tr>" + "".join(
            f'<td class="n">{c}</td>' if i in numeric else f"<td>{c}</td>"
            for i, c in enumerate(r)) + "</tr>")  # fmt: skip
    out.append("</tbody></table>")
    return "".join(out)


def _section(sid, title, body) -> str:
    return f'<section id="{sid}"><h2>{_e(title)}</h2>\n{body}\n</section>\n'


def _interval(ci, digits=4) -> str:
    lo, hi = ci if ci else (None, None)
    return f"[{_n(lo, digits)}, {_n(hi, digits)}]"


def _summary(r) -> str:
    ok = r["status"] == "converged"
    cls = "status-ok" if ok else "status-bad"
    lines = [f'<p>Fit status: <span class="{cls}">{_e(r["status"])}</span> '
             f'({r["fit"]["starts_converged"]} of {r["fit"]["starts"]} starts converged'
             + ("" if r["fit"]["explained"] else "; the model does not explain the marks, "
                "see the warnings") + ").</p>"]  # fmt: skip
    if not ok:
        lines.append('<p class="status-bad">No start converged: the numbers below are not an '
                     "estimate.</p>")  # fmt: skip
    for name, label in (("v0", "Initial speed v0"), ("impact_speed", "Speed at the impact")):
        u = r["unknowns"].get(name)
        if u:
            lines.append(
                f"<p><b>{label} = {_n(u['value'])} m/s = {_n(u['km/h']['value'])} km/h = "
                f"{_n(u['mph']['value'])} mph</b>; 95% interval {_interval(u['ci95'])} m/s = "
                f"{_interval(u['km/h']['ci95'], 3)} km/h = {_interval(u['mph']['ci95'], 3)} mph.</p>"
            )  # fmt: skip
    end = r["fit"]["end"]
    lines.append(f"<p>Marks end {'at an impact ' + _n(r['fit']['impact_at_m']) + ' m from the braking onset' if end == 'impact' else 'at rest'}; "
                 f"{len(r['warnings'])} warning(s).</p>")  # fmt: skip
    return "".join(lines)


def _inputs(r) -> str:
    rows = [(_e(i["role"]), f'<span class="mono">{_e(i["path"])}</span>', i["bytes"],
             f'<span class="mono sha256">{_e(i["sha256"])}</span>') for i in r["inputs"]]  # fmt: skip
    body = _table(("role", "file", "bytes", "SHA-256"), rows, numeric=(2,))
    case = r.get("case")
    if case:
        rows = [(_e(k), f'<span class="mono">{_e(v if isinstance(v, str) else json.dumps(v, ensure_ascii=False))}</span>')
                for k, v in case.items()]
        body += "<p>The case as given (SI units):</p>" + _table(("setting", "value"), rows)
    return body


def _parameters(r) -> str:
    p = r["parameters"]
    body = [f"<p>Friction law: <b>{_e(p['friction_law'])}</b>. Every value in SI units"
            " (wear also in mg).</p>"]
    for group in ("vehicle", "tire", "road", "rubber"):
        rows = []
        for name, leaf in p[group].items():
            value = _n(leaf["value"], 6)
            unit = leaf["unit"]
            if unit.startswith("kg/") and group == "rubber":
                value += f" ({_n(leaf['value'] * KG_TO_MG, 6)} mg/{_e(unit[3:])})"
            rows.append((_e(name), value, _e(unit), _e(leaf["description"])))
        body.append(f"<h3>{_e(group)}</h3>" + _table(("leaf", "value", "unit", "meaning"),
                                                     rows, numeric=(1,)))  # fmt: skip
    return "".join(body)


def _priors(r) -> str:
    if not r["priors"]:
        return "<p>None: the model parameters are taken as exact (the intervals count the " \
               "measurement noise only).</p>"
    rows = [(_e(p["name"]), _e(p["origin"]), _e(p["kind"]), _n(p["mean"]), _n(p["sd"]),
             _e(p["unit"]), _e(p["source"])) for p in r["priors"]]  # fmt: skip
    return _table(("name", "given/default", "distribution", "mean", "sd", "unit", "source"),
                  rows, numeric=(3, 4))  # fmt: skip


def _estimate(r) -> str:
    rows = []
    for name, u in r["unknowns"].items():
        rows.append((_e(name), _n(u["value"]), _n(u["std"]), _interval(u["ci95"]), _e(u["unit"])))
        for unit in ("km/h", "mph"):
            if unit in u:
                rows.append(("", _n(u[unit]["value"]), "", _interval(u[unit]["ci95"]), unit))
    return _table(("unknown", "estimate", "± std", "95% interval", "unit"), rows,
                  numeric=(1, 2))  # fmt: skip


def _budget(r) -> str:
    sources = []
    for u in r["unknowns"].values():
        sources += [k for k in u["budget"] if k not in sources]
    if not sources:
        return "<p>No budget (no uncertainty).</p>"
    rows = [(_e(n),) + tuple(f"{100 * (u['budget'].get(k) or 0.0):.1f}%" for k in sources)
            for n, u in r["unknowns"].items()]  # fmt: skip
    return ("<p>Share of each unknown's variance from the measurement noise and from each "
            "prior (they sum to 100%).</p>"
            + _table(("unknown", *sources), rows, numeric=tuple(range(1, len(sources) + 1))))


def _baselines(r) -> str:
    v0 = r["unknowns"].get("v0", {}).get("value")
    rows = [(_e(b["name"]), f"<code>{_e(b['formula'])}</code>", _n(b["v0"]),
             _n(b["km/h"]), _n(b["mph"]), _n(b["std"]), _n(b["mu"]), _n(b["drag_factor"]),
             _n(b["distance_m"]), _n(b["difference_m_s"])) for b in r["baselines"]]  # fmt: skip
    return (f"<p>Classic formulas on the longest mark, beside the reconstruction (v0 = "
            f"{_n(v0)} m/s).</p>"
            + _table(("baseline", "formula", "v0 [m/s]", "km/h", "mph", "± std [m/s]", "mu",
                      "drag factor", "d [m]", "reconstruction − baseline [m/s]"),
                     rows, numeric=tuple(range(2, 10))))  # fmt: skip


def _fit(r, png) -> str:
    f = r["fit"]
    body = []
    if png:
        b64 = base64.b64encode(png).decode("ascii")
        body.append('<figure><img alt="observed and fitted deposit per wheel [mg/m] along the '
                    f'mark [m], weighted residuals below" src="data:image/png;base64,{b64}">'
                    "<figcaption>Observed (dots) and fitted (line) deposit per wheel in mg/m "
                    "along the mark [m]; weighted residuals (dimensionless) below."
                    "</figcaption></figure>")  # fmt: skip
    else:
        body.append("<p>The fit figure was not drawn (run without --no-plot).</p>")
    rows = [("loss ½Σr²", _n(f["loss"], 8)), ("iterations of the best start", f["n_iterations"]),
            ("starts converged", f"{f['starts_converged']} of {f['starts']}"),
            ("condition number", _n(f["condition_number"])), ("noise model", _e(f["noise_model"])),
            ("residual variance s²", _n(f["residual_variance"])), ("AR(1) ρ", _n(f["ar1_rho"])),
            ("model explains the marks", "yes" if f["explained"] else "no"),
            ("wall time [s]", _n(f["wall_time_s"], 3))]  # fmt: skip
    body.append(_table(("", ""), rows))
    if r.get("notes"):
        body.append("<p>Notes:</p><ul>" + "".join(f"<li>{_e(n)}</li>" for n in r["notes"])
                    + "</ul>")  # fmt: skip
    return "".join(body)


def _list(items, empty, cls="") -> str:
    if not items:
        return f"<p>{_e(empty)}</p>"
    return f'<ul class="{cls}">' + "".join(f"<li>{_e(x)}</li>" for x in items) + "</ul>"


def _software(r) -> str:
    rows = [(_e(k), f'<span class="mono">{_e(v)}</span>') for k, v in r["software"].items()]
    return (f"<p>Report created {_e(r['created_utc'])} (UTC); schema version "
            f"{r['schema_version']} (docs/report-schema.md).</p>"
            + _table(("software", "version"), rows))  # fmt: skip


def _reproduce(r) -> str:
    return (f"<p>From the folder <code>{_e(r['working_directory'])}</code>, with the input "
            "files above (check their SHA-256) and the software versions above:</p>"
            f"<pre><code>{_e(r['command'])}</code></pre>")


def render_html(record: dict, png: bytes | None = None) -> str:
    """The HTML report of ``record`` (:func:`inverse._report.report_record`), the fit
    figure ``png`` embedded (``None``: the report says it was not drawn)."""
    title = (record.get("case") or {}).get("title") or "Reconstruction from tire marks"
    parts = dict(
        summary=("Summary", _summary(record)),
        inputs=("Input files", _inputs(record)),
        parameters=("Vehicle and road parameters", _parameters(record)),
        priors=("Priors (uncertain inputs)", _priors(record)),
        estimate=("Estimate with 95% intervals", _estimate(record)),
        budget=("Uncertainty budget", _budget(record)),
        baselines=("Skid-formula baselines", _baselines(record)),
        fit=("Fit", _fit(record, png)),
        warnings=("Warnings", _list(record["warnings"], "None.", "warn")),
        assumptions=("Assumptions of the model", _list(record["assumptions"], "")),
        software=("Software and date", _software(record)),
        reproduce=("Reproduce", _reproduce(record)),
    )
    body = "".join(_section(sid, *parts[sid]) for sid in SECTIONS)
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>\n"
            f"<h1>{_e(title)}</h1><p>twqd-jax reconstruction report, "
            f"{_e(record['created_utc'])} UTC, twqd-jax {_e(record['software'].get('twqd-jax'))}"
            f".</p>\n{body}</body></html>\n")
