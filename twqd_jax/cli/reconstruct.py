"""``twqd reconstruct``: speed and braking from a mark file, with uncertainty.

A thin layer over :func:`inverse.reconstruct`: progress on stderr, the result table on
stdout, ``reconstruction.json`` and ``fit.png`` in ``--out``. Without a MARKS file it runs
on the example shipped with the package.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import inverse

from .. import MANEUVER_TABLE, PARAM_INFO
from ._common import add_model_args, params_from_args, parse_value

EPILOG = """\
The mark file is CSV with a header wheel,s,deposit[,sigma]: wheel FL/FR/RL/RR, s metres along
that wheel's mark from the braking onset, deposit in kg/m (any linear unit with --relative),
rows past the visible end of a mark with deposit 0. Known values accept units, e.g.
  --known steering_wheel_angle="-86 deg"  --known v0="72 km/h"  --bound v0=5:40
Uncertain inputs are carried as priors (defaults: road friction, mass, wear law, CG,
slip stiffness, pedal ramp; see docs/model.md 8.12), e.g.
  --prior m=1650,80  --prior drag_factor=0.72,0.04  --prior wear_b=none  --no-default-priors
Marks that end at an impact:
  --end impact --impact-at 31.5 --impact-speed "40 km/h" --impact-speed-sd "5 km/h"
Example (the shipped file):  twqd reconstruct --out ./twqd-reconstruct
Exit status: 0 done, 1 no start converged, 2 bad input.
"""


def _dimension(name: str) -> str:
    """Dimension of an unknown: a manoeuvre field, or a road parameter (``mu_scale``)."""
    info = MANEUVER_TABLE.get(name) or PARAM_INFO["road"][name]
    return info.dimension


def add_parser(subparsers):
    also = ", ".join(n for n in inverse.UNKNOWN_NAMES if n not in inverse.DEFAULT_UNKNOWNS)
    p = subparsers.add_parser(
        "reconstruct", help="reconstruct speed and braking from tire-mark intensity",
        description="Fit the manoeuvre (initial speed, brake torques, optionally steering and "
        "road friction scale) whose simulated tire marks match a measured mark file, with "
        "Gauss-Newton uncertainty, identifiability warnings and the skid-to-stop baseline.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    p.add_argument("marks", nargs="?", default=None, metavar="MARKS.csv",
                   help="mark file (default: the example shipped with the package)")  # fmt: skip
    p.add_argument("--relative", action="store_true",
                   help="deposit is intensity in an arbitrary linear unit (scale eliminated)")  # fmt: skip
    p.add_argument("--unknowns", nargs="+", default=list(inverse.DEFAULT_UNKNOWNS),
                   choices=inverse.UNKNOWN_NAMES, metavar="NAME",
                   help=f"what to fit (default: %(default)s; also {also})")  # fmt: skip
    p.add_argument("--known", action="append", default=[], metavar="NAME=VALUE",
                   help="a known manoeuvre value (default steering 0 rad, ramp 0.15 s); repeatable")  # fmt: skip
    p.add_argument("--bound", action="append", default=[], metavar="NAME=LO:HI",
                   help="bounds of an unknown in SI units (default: the physical range)")  # fmt: skip
    p.add_argument("--prior", action="append", default=[], metavar="NAME=MEAN,SD",
                   help="a prior in SI units (a parameter leaf, mu_scale, drag_factor or a "
                   "manoeuvre field); NAME=none drops a default prior; repeatable")  # fmt: skip
    p.add_argument("--no-default-priors", action="store_true",
                   help="take the model parameters as exact (only --prior priors)")  # fmt: skip
    p.add_argument("--no-profile", action="store_true",
                   help="the Laplace (local-curvature) interval of v0 instead of its profile "
                   "likelihood: faster, too narrow where the misfit is flat along the "
                   "mark-length valley")  # fmt: skip
    p.add_argument("--end", choices=("rest", "impact"), default="rest",
                   help="where the marks end: the vehicle at rest (default) or an impact")  # fmt: skip
    p.add_argument("--impact-at", metavar="DIST", default=None,
                   help="distance of the impact along the path from the braking onset "
                   "(default: the end of the longest mark), e.g. 31.5 or '103 ft'")  # fmt: skip
    p.add_argument("--impact-speed", metavar="SPEED", default=None,
                   help="speed at the impact from a momentum or crush analysis (a prior), "
                   "e.g. '40 km/h'; needs --impact-speed-sd")  # fmt: skip
    p.add_argument("--impact-speed-sd", metavar="SPEED", default=None,
                   help="standard deviation of --impact-speed, e.g. '5 km/h'")  # fmt: skip
    p.add_argument("--starts", type=int, default=8, help="number of starts (default 8)")
    p.add_argument("--seed", type=int, default=0, help="seed of the start design (default 0)")
    p.add_argument("--dt", type=float, default=None,
                   help=f"RK4 step [s] (default {inverse.DEFAULT_DT:g})")  # fmt: skip
    add_model_args(p)
    p.add_argument("--out", metavar="DIR", default="twqd-reconstruct",
                   help="output folder for reconstruction.json and fit.png (default ./%(default)s)")  # fmt: skip
    p.add_argument("--no-plot", action="store_true", help="skip fit.png")
    p.add_argument("--no-cache", action="store_true",
                   help="do not use the on-disk compilation cache (~/.cache/twqd-jax)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=run)
    return p


def _split(item, option, form):
    """``NAME=VALUE`` of a repeatable option, stripped, or ``ValueError`` naming it."""
    if "=" not in item:
        raise ValueError(f"{option} must be {form}, got {item!r}")
    name, value = item.split("=", 1)
    return name.strip(), value.strip()


def _parse_known(items):
    known = {}
    for item in items:
        name, value = _split(item, "--known", "NAME=VALUE")
        if name not in inverse.UNKNOWN_NAMES:
            names = ", ".join(inverse.UNKNOWN_NAMES)
            raise ValueError(f"--known: unknown name {name!r} (use {names})")
        known[name] = parse_value(value, _dimension(name), f"--known {name}")
    return known


def _parse_priors(items):
    priors = {}
    for item in items:
        name, value = _split(item, "--prior", "NAME=MEAN,SD or NAME=none")
        if value.lower() == "none":
            priors[name] = None
            continue
        try:
            mean, sd = (float(x) for x in value.split(","))
        except ValueError:
            raise ValueError(f"--prior {name}: expected MEAN,SD in SI units, got {value!r}") from None
        priors[name] = (mean, sd)
    return priors


def _impact_args(args) -> dict:
    """The impact options as reconstruct keywords (values with units accepted)."""
    out = dict(end=args.end)
    given = [o for o, v in (("--impact-at", args.impact_at), ("--impact-speed", args.impact_speed),
                            ("--impact-speed-sd", args.impact_speed_sd)) if v is not None]  # fmt: skip
    if args.end != "impact":
        if given:
            raise ValueError(f"{given[0]} needs --end impact")
        return out
    if args.impact_at is not None:
        out["impact_at"] = parse_value(args.impact_at, "length", "--impact-at")
    if (args.impact_speed is None) != (args.impact_speed_sd is None):
        raise ValueError("--impact-speed and --impact-speed-sd go together (a prior: mean and sd)")
    if args.impact_speed is not None:
        out["impact_speed"] = (parse_value(args.impact_speed, "speed", "--impact-speed"),
                               parse_value(args.impact_speed_sd, "speed", "--impact-speed-sd"))  # fmt: skip
    return out


def _parse_bounds(items):
    bounds = {}
    for item in items:
        try:
            name, rng = item.split("=", 1)
            lo, hi = rng.split(":", 1)
            bounds[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise ValueError(f"--bound must be NAME=LO:HI in SI units, got {item!r}") from None
    return bounds


def _enable_cache():
    """Persist compiled solvers across runs (the second run skips compilation)."""
    import jax

    if jax.config.jax_compilation_cache_dir:
        return
    cache = os.environ.get("TWQD_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "twqd-jax", "jax"
    )
    try:
        os.makedirs(cache, exist_ok=True)
    except OSError:
        return
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def run(args) -> int:
    """Run ``twqd reconstruct``; returns the exit status (0 ok, 1 when no start
    converged; bad input raises ``ValueError``, which ``twqd`` reports with status 2).
    Progress and warnings go to stderr, the table to stdout."""
    t0 = time.perf_counter()
    import jax

    jax.config.update("jax_enable_x64", True)  # the fit needs float64 (see inverse.reconstruct)
    if not args.no_cache:
        _enable_cache()

    quiet = args.quiet

    def say(msg):
        if not quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    path = args.marks or inverse.EXAMPLE_MARKS
    if args.marks is None:
        say(f"no mark file given: using the shipped example {path}")
    obs = inverse.load_marks(path)
    params = params_from_args(args)
    known = _parse_known(args.known)
    bounds = _parse_bounds(args.bound)
    kwargs = dict(unknowns=tuple(args.unknowns), known=known, bounds=bounds,
                  relative=args.relative, n_starts=args.starts, seed=args.seed,
                  priors=_parse_priors(args.prior), default_priors=not args.no_default_priors,
                  profile=not args.no_profile, **_impact_args(args))  # fmt: skip
    if args.dt is not None:
        kwargs["dt"] = args.dt
    say(f"read {obs.n} readings from {path}; road {args.road}, friction {args.friction}")
    rec = inverse.reconstruct(obs, params, progress=say, **kwargs)
    table = inverse.format_table(rec)
    print("\n".join(ln for ln in table.splitlines() if not ln.startswith("WARNING: ")))
    for w in rec.warnings:
        print(f"twqd reconstruct: warning: {w}", file=sys.stderr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rec.to_json(out / "reconstruction.json")
    written = [out / "reconstruction.json"]
    if not args.no_plot:
        say("plotting")
        inverse.plot_fit(rec, out / "fit.png")
        written.append(out / "fit.png")
    say("wrote " + ", ".join(str(w) for w in written))
    if not any(st["converged"] for st in rec.starts):
        print("twqd reconstruct: error: no start converged; the result is not an estimate",
              file=sys.stderr)  # fmt: skip
        return 1
    return 0
