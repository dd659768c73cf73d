"""``twqd reconstruct``: speed and braking from a mark file or a case file, with
uncertainty.

A thin layer over :func:`inverse.reconstruct` and :func:`inverse.reconstruct_case`:
progress on stderr, the result table on stdout, ``reconstruction.json``, ``report.html``
and ``fit.png`` in the output folder. Without a MARKS file it runs on the example shipped
with the package. The input files and the output folder are checked before any
computation; Python warnings raised during the run are printed as one line each.

Exit status: :data:`EXIT_OK` (0), :data:`EXIT_FAILED` (1: no start converged or the
computation failed; the report is still written when it could be), :data:`EXIT_USAGE`
(2: bad usage or input, nothing computed).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
import warnings

import inverse

from .. import MANEUVER_TABLE, PARAM_INFO
from ._common import EXIT_FAILED, EXIT_OK, add_model_args, params_from_args
from ._common import add_units_arg, in_units, parse_value, show
from .._units import SI_UNIT, display_unit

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
A case file holds the whole case (marks, vehicle, road, known values, priors, where the
marks end, output folder; `twqd case init DIR` writes a commented template):
  twqd reconstruct examples/rest_case.toml
Beside a case file only --out, --starts, --seed, --no-profile, --no-plot, --no-cache,
--quiet and --units may be given (they override the file); any other option is refused: put it in the
case file. Every run writes reconstruction.json and report.html (docs/report-schema.md).
Exit status: 0 success; 1 the computation failed or no start converged (the report says
so); 2 bad usage or input (nothing computed, nothing written).
"""

CASE_OPTIONS = ("out", "starts", "seed", "no_profile", "no_plot", "no_cache", "quiet", "units")
"""The options that may stand beside a case file (they override its values)."""
CASE_KEYS = {"--profile": "[fit] profiles = { brake_torque_front = 8, ... }",
             "--anti-lock": "[known] anti_lock = true"}
"""Where a case file takes the options that have no obvious key of the same name."""
DEFAULT_OUT = "twqd-reconstruct"
DEFAULT_STARTS, DEFAULT_SEED = 8, 0


def _dimension(name: str) -> str:
    """Dimension of an unknown: a manoeuvre field, or a road parameter (``mu_scale``)."""
    info = MANEUVER_TABLE.get(name) or PARAM_INFO["road"][name]
    return info.dimension


def _reported_dimension(name: str):
    """Dimension of any reported unknown (a manoeuvre field, a parameter leaf fitted
    under a prior, ``impact_speed``), or None where none is known."""
    if name == "impact_speed":
        return "speed"
    if name in MANEUVER_TABLE:
        return MANEUVER_TABLE[name].dimension
    for group in PARAM_INFO.values():
        if name in group:
            return group[name].dimension
    return None


def format_in_units(rec, units: str) -> str:
    """The reported unknowns that ``units`` shows in another unit than SI, one line each:
    ``v0  47.41 mph (21.19 m/s), 95% interval [43.14, 51.48] mph``; ``""`` for ``si``."""
    lines = []
    for j, name in enumerate(rec.unknowns):
        dim = _reported_dimension(name)
        if dim is None or display_unit(dim, units) == SI_UNIT[dim]:
            continue
        lo, hi = (in_units(x, dim, units) for x in rec.ci95[j])
        lines.append(f"{name:<18}  {show(rec.values[name], dim, units)}, 95% interval "
                     f"[{lo:.2f}, {hi:.2f}] {display_unit(dim, units)}")  # fmt: skip
    return "\n".join(([f"in {units} units (the files stay SI):"] if lines else []) + lines)


def add_parser(subparsers):
    also = ", ".join(n for n in inverse.UNKNOWN_NAMES if n not in inverse.DEFAULT_UNKNOWNS)
    p = subparsers.add_parser(
        "reconstruct", help="reconstruct speed and braking from tire-mark intensity",
        description="Fit the manoeuvre (initial speed, brake torques, optionally steering and "
        "road friction scale) whose simulated tire marks match a measured mark file, with "
        "Gauss-Newton uncertainty, identifiability warnings and the skid-to-stop baseline.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    p.add_argument("marks", nargs="?", default=None, metavar="MARKS.csv|CASE.toml",
                   help="mark file, or a case file ending in .toml (default: the example "
                   "mark file shipped with the package)")  # fmt: skip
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
    p.add_argument("--profile", action="append", default=[], metavar="NAME=K",
                   help="also recover the history of an input (brake_torque_front, "
                   "brake_torque_rear or steering_wheel_angle) on K knots (2-32) over the "
                   "braking time, with v0; repeatable")  # fmt: skip
    p.add_argument("--anti-lock", action="store_true",
                   help="the vehicle braked with anti-lock brakes (the torques are the "
                   "demanded ones)")  # fmt: skip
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
    p.add_argument("--starts", type=int, default=None,
                   help=f"number of starts (default {DEFAULT_STARTS}, or the case file's)")
    p.add_argument("--seed", type=int, default=None,
                   help=f"seed of the start design (default {DEFAULT_SEED}, or the case file's)")
    p.add_argument("--dt", type=float, default=None,
                   help=f"RK4 step [s] (default {inverse.DEFAULT_DT:g})")  # fmt: skip
    add_model_args(p)
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder for reconstruction.json, report.html and fit.png "
                   f"(default ./{DEFAULT_OUT}, or the case file's out)")  # fmt: skip
    p.add_argument("--no-plot", action="store_true",
                   help="skip fit.png (and the figure in report.html)")
    p.add_argument("--no-cache", action="store_true",
                   help="do not use the on-disk compilation cache (~/.cache/twqd-jax)")  # fmt: skip
    p.add_argument("--quiet", action="store_true",
                   help="no progress messages (warnings and errors are still printed)")
    add_units_arg(p)
    p.set_defaults(func=run, reconstruct_parser=p)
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


def _parse_profiles(items) -> dict:
    """``--profile NAME=K`` options as {name: knot count}, checked."""
    out = {}
    for item in items:
        name, value = _split(item, "--profile", "NAME=K")
        try:
            k = int(value)
        except ValueError:
            raise ValueError(f"--profile {name}: the knot count must be an integer in 2..32, "
                             f"got {value!r}") from None  # fmt: skip
        out[name] = k
    if not out:
        return {}
    from inverse._histories import check_profiles

    try:
        return check_profiles(out)
    except ValueError as e:
        raise ValueError(f"--profile: {e}") from None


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


def _given(args) -> list:
    """The ``(dest, option)`` of every option given a value other than its default."""
    parser = args.reconstruct_parser
    out = []
    for action in parser._actions:
        if not action.option_strings or action.dest == "help":
            continue
        if getattr(args, action.dest, None) != action.default:
            out.append((action.dest, action.option_strings[-1]))
    return out


def command_line(args) -> str:
    """The ``twqd reconstruct ...`` command that reproduces ``args`` (only the options
    given a value other than their default, in the parser's order)."""
    parser = args.reconstruct_parser
    words = ["twqd", "reconstruct"]
    if args.marks is not None:
        words.append(args.marks)
    for action in parser._actions:
        if not action.option_strings or action.dest == "help":
            continue
        value = getattr(args, action.dest, None)
        if value == action.default:
            continue
        opt = action.option_strings[-1]
        if isinstance(action, argparse._StoreTrueAction):
            words.append(opt)
        elif isinstance(action, argparse._AppendAction):
            for item in value:
                words.append(f"{opt}={item}")
        elif isinstance(value, list):
            words += [opt, *map(str, value)]
        else:
            words.append(f"{opt}={value}")
    return shlex.join(words)


def _warn(message) -> None:
    """One line on stderr: ``twqd reconstruct: warning: ...``."""
    print(f"twqd reconstruct: warning: {' '.join(str(message).split())}", file=sys.stderr)


def _is_case(path) -> bool:
    return path is not None and path.lower().endswith(".toml")


def _prepare_marks(args, say):
    """(mark path, observation, params, reconstruct kwargs, inputs, settings) of the
    mark-file route, every input checked."""
    path = args.marks or inverse.EXAMPLE_MARKS
    if args.marks is None:
        say(f"no mark file given: using the shipped example {path}")
    inverse.check_readable(path, "mark file")
    obs = inverse.load_marks(path)
    params = params_from_args(args)
    known = _parse_known(args.known)
    bounds = _parse_bounds(args.bound)
    priors = _parse_priors(args.prior)
    kwargs = dict(unknowns=tuple(args.unknowns), known=known, bounds=bounds,
                  relative=args.relative, n_starts=args.starts or DEFAULT_STARTS,
                  seed=DEFAULT_SEED if args.seed is None else args.seed,
                  priors=priors, default_priors=not args.no_default_priors,
                  profile=not args.no_profile, **_impact_args(args))  # fmt: skip
    profiles = _parse_profiles(getattr(args, "profile", []))
    if profiles:
        kwargs["profiles"] = profiles
    if getattr(args, "anti_lock", False):
        kwargs["known"] = dict(known, anti_lock=True)
    if args.dt is not None:
        kwargs["dt"] = args.dt
    inputs = [("marks", path)] + ([("parameters", args.params)] if args.params else [])
    settings = dict(title="", marks=path, road=args.road, friction=args.friction, mu=args.mu,
                    parameter_file=args.params, **{k: v for k, v in kwargs.items()})  # fmt: skip
    settings["unknowns"] = list(settings["unknowns"])
    drag = priors.get("drag_factor")
    say(f"read {obs.n} readings from {path}; road {args.road}, friction {args.friction}")
    return obs, params, kwargs, inputs, settings, drag


def _prepare_case(args, say):
    """The same for the case-file route: the file checked, the allowed overrides applied."""
    mixed = [opt for dest, opt in _given(args) if dest not in CASE_OPTIONS]
    if mixed:
        where = [CASE_KEYS[o] for o in mixed if o in CASE_KEYS]
        raise ValueError(f"{', '.join(mixed)} cannot be given beside a case file "
                         f"({args.marks}): put {'it' if len(mixed) == 1 else 'them'} in the "
                         f"case file{' (' + '; '.join(where) + ')' if where else ''}; beside "
                         "it only --out, --starts, --seed, --no-profile, --no-plot, "
                         "--no-cache, --quiet and --units")  # fmt: skip
    case = inverse.load_case(args.marks, check_out=args.out is None)
    kwargs = case.reconstruct_kwargs()
    if args.starts is not None:
        kwargs["n_starts"] = args.starts
    if args.seed is not None:
        kwargs["seed"] = args.seed
    if args.no_profile:
        kwargs["profile"] = False
    settings = case.settings()
    settings.update(starts=kwargs["n_starts"], seed=kwargs["seed"], profile=kwargs["profile"])
    say(f"case {case.path}: {case.title or '(no title)'}; {case.observation.n} readings from "
        f"{case.marks_path}; road {case.base}, friction {case.friction}")
    return case, kwargs, settings


def run(args) -> int:
    """Run ``twqd reconstruct``; returns the exit status: :data:`EXIT_OK`, or
    :data:`EXIT_FAILED` when no start converged or the computation failed. Bad input
    raises ``ValueError`` before anything is computed, which ``twqd`` reports on stderr
    with status 2 (:data:`EXIT_USAGE`). Progress and warnings go to stderr, the table to
    stdout."""
    t0 = time.perf_counter()
    quiet = args.quiet

    def say(msg):
        if not quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    import jax

    jax.config.update("jax_enable_x64", True)  # the fit needs float64 (see inverse.reconstruct)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # every input and the output folder before any computation
        if _is_case(args.marks):
            case, kwargs, settings = _prepare_case(args, say)
            obs, params = case.observation, case.params
            inputs, drag = case.inputs(), case.drag_factor
            out = inverse.check_out_dir(args.out if args.out is not None else case.out)
        else:
            if args.starts is not None and not 1 <= args.starts <= 64:
                raise ValueError(f"--starts must be in 1..64, got {args.starts}")
            obs, params, kwargs, inputs, settings, drag = _prepare_marks(args, say)
            out = inverse.check_out_dir(args.out if args.out is not None else DEFAULT_OUT)
        if not args.no_cache:
            _enable_cache()
        try:
            rec = inverse.reconstruct(obs, params, progress=say, **kwargs)
        except ValueError:
            raise
        except Exception as exc:  # a failed computation, not bad input
            for w in caught:
                _warn(w.message)
            print(f"twqd reconstruct: error: the computation failed: {type(exc).__name__}: "
                  f"{' '.join(str(exc).split())}", file=sys.stderr)  # fmt: skip
            return EXIT_FAILED
        table = inverse.format_table(rec)
        print("\n".join(ln for ln in table.splitlines() if not ln.startswith("WARNING: ")))
        if args.units != "si":
            print("\n" + format_in_units(rec, args.units))
        if not args.no_plot:
            say("plotting")
        inverse.write_report(rec, out, plot=not args.no_plot, inputs=inputs,
                             command=command_line(args), case=settings, params=params,
                             drag_factor=drag,
                             python_warnings=[str(w.message) for w in caught])  # fmt: skip
    for w in rec.warnings:
        _warn(w)
    for w in dict.fromkeys(str(w.message) for w in caught):
        _warn(w)
    written = ["reconstruction.json", "report.html"] + ([] if args.no_plot else ["fit.png"])
    say(f"wrote {', '.join(written)} in {out}")
    if not any(st["converged"] for st in rec.starts):
        print("twqd reconstruct: error: no start converged; the result is not an estimate",
              file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    return EXIT_OK
