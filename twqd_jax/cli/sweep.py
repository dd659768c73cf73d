"""``twqd sweep``: a grid (or random design) of manoeuvres → CSV of summaries and plots.

Each axis is ``START:STOP:N`` (N evenly spaced values, ends included), a comma list
``A,B,C`` or one value. Bare numbers are SI; units as in ``twqd simulate`` (``72 km/h``,
``-86 deg``, ``0.7 kN m``) are accepted on each value.

With ``--coordinator HOST:PORT --num-processes N --process-id I`` the sweep runs on JAX's
multi-process runtime (``jax.distributed``, docs/model.md §9.6): start the same command
once per process (on one or several hosts, ``I`` = 0 … N−1, the coordinator address that
of process 0); each runs its share of the design on its local devices and writes
``DIR/parts/part-I-of-N.npz``; process 0 waits for every part, merges them in input order
and writes the CSV and plots.

``--out DIR`` writes ``DIR/sweep.csv`` and the plots; ``--out FILE.parquet`` writes one
Parquet file instead (:meth:`~twqd_jax.SweepResult.to_parquet`, the ``research`` extra),
with the design, the parameters and the twqd-jax version in its metadata. ``--out`` is
checked before the sweep starts. Files are SI (wear in mg), numbers rounded to the
precision of the computation; ``--units us`` shows the closing summary in mph and ft.
"""

from __future__ import annotations

import argparse
import os
import re
import sys

import numpy as np

from .. import (
    DEFAULT_DT,
    MANEUVER_TABLE,
    PARAM_INFO,
    REFERENCE_MANEUVER,
    gather_sweep,
    grid,
    random_design,
    sweep,
    with_leaves,
)
from .._sweep_result import _require
from ._common import (
    add_model_args,
    add_units_arg,
    check_output_dir,
    check_output_file,
    dest,
    output_digits,
    params_from_args,
    parse_number,
    parse_value,
    show,
)

PARAM_AXES = ("road.mu_scale", "road.h_rms")
"""Parameter leaves a sweep may vary besides the manoeuvre: ``--mu-scale``, ``--h-rms``."""


def _axes():
    """(option, Maneuver field or parameter path, dimension, default or None) of each axis."""
    axes = [(i.option, name, i.dimension, i.reference) for name, i in MANEUVER_TABLE.items()]
    for path in PARAM_AXES:
        group, leaf = path.split(".")
        axes.append(("--" + leaf.replace("_", "-"), path, PARAM_INFO[group][leaf].dimension, None))
    return tuple(axes)


AXES = _axes()

EPILOG = """\
Examples:
  twqd sweep --v0 15:35:21 --brake-front 400:1000:7 --out sweep_v0_brake
  twqd sweep --v0 10:30 --steer -2:0 --random 500 --method lhs --out design
  twqd sweep --v0 20 --mu-scale 0.5:1.2:8 --road wet_asphalt --out wet
  twqd sweep --v0 12:32 --steer -2:2 --random 2000 --out wide \\
      --coordinator host0:7777 --num-processes 2 --process-id 0   # and --process-id 1
With --random N, each axis given as START:STOP (or START:STOP:N, N ignored) is a range
sampled N times (uniform or Latin hypercube); single values stay fixed.
"""


def add_parser(subparsers):
    p = subparsers.add_parser(
        "sweep",
        help="run a grid or random design of manoeuvres; CSV + plots",
        description=f"Sweep manoeuvre inputs (and {', '.join(PARAM_AXES)}) over a "
        "Cartesian grid or a random design; write a CSV of per-scenario summaries and "
        "heat-map / line plots.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    for opt, field, _, default in AXES:
        unit = MANEUVER_TABLE[field].unit if field in MANEUVER_TABLE else ""
        d = f" (default {default:g} {unit})" if default is not None else ""
        p.add_argument(
            opt, default=None, metavar="SPEC", help=f"{field}: START:STOP:N, A,B,C or X{d}"
        )
    p.add_argument(
        "--random",
        type=int,
        default=None,
        metavar="N",
        help="random design of N scenarios over the START:STOP ranges",
    )
    p.add_argument("--method", choices=("uniform", "lhs"), default="lhs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dt", type=float, default=DEFAULT_DT, help=f"RK4 step [s] (default {DEFAULT_DT:g})")
    p.add_argument("--duration", type=float, default=None, help="horizon [s] (default: all stop)")
    p.add_argument("--batch-size", type=int, default=None, help="scenarios in flight (slots of the work queue, ≥ 1)")
    p.add_argument(
        "--out", metavar="DIR|FILE.parquet", required=True,
        help="folder for sweep.csv and PNGs, or a .parquet file (checked before the sweep)",
    )  # fmt: skip
    add_units_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    g = p.add_argument_group("several processes (jax.distributed)")
    g.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        default=None,
        help="address of process 0's coordinator (the same for every process)",
    )
    g.add_argument(
        "--num-processes",
        type=int,
        default=None,
        metavar="N",
        help="number of processes of the run (≥ 1)",
    )
    g.add_argument(
        "--process-id",
        type=int,
        default=None,
        metavar="I",
        help="this process, 0 … N-1 (0 merges the parts and writes the CSV)",
    )
    g.add_argument(
        "--gather-timeout",
        type=float,
        default=3600.0,
        metavar="S",
        help="seconds process 0 waits for the other parts (default 3600)",
    )
    add_model_args(p)
    p.set_defaults(func=run)
    return p


def parse_axis(text, dim, name):
    """Values of one axis from ``START:STOP:N``, ``START:STOP``, ``A,B,C`` or ``X``, each
    value of dimension ``dim`` (:func:`parse_value`); returns (values, (low, high))."""

    def conv(s):
        return parse_value(s.strip(), dim, name)

    text = str(text).strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) not in (2, 3):
            raise ValueError(f"{name}: use START:STOP:N, got {text!r}")
        lo, hi = conv(parts[0]), conv(parts[1])
        n = 2 if len(parts) == 2 else int(parse_number(parts[2], name + " N"))
        if n < 1:
            raise ValueError(f"{name}: N must be at least 1, got {parts[2]!r}")
        return np.linspace(lo, hi, n), (lo, hi)
    vals = np.asarray([conv(s) for s in text.split(",")])
    return vals, (float(vals.min()), float(vals.max()))


def check_distributed(args):
    """The ``jax.distributed`` options as (address, N, I), or None when none is given;
    ``ValueError`` naming the option when they are incomplete or out of range."""
    given = [args.coordinator, args.num_processes, args.process_id]
    if all(x is None for x in given):
        return None
    if any(x is None for x in given):
        raise ValueError("--coordinator, --num-processes and --process-id go together")
    if not re.fullmatch(r"(\[[0-9A-Fa-f:.]+\]|[^\s:\[\]]+):\d+", args.coordinator) or not (
        0 < int(args.coordinator.rsplit(":", 1)[1]) < 65536
    ):
        raise ValueError(
            f"--coordinator: use HOST:PORT with a port in 1 … 65535, got {args.coordinator!r}"
        )
    if args.num_processes < 1:
        raise ValueError(f"--num-processes must be at least 1, got {args.num_processes}")
    if not 0 <= args.process_id < args.num_processes:
        raise ValueError(
            f"--process-id must be in 0 … {args.num_processes - 1}, got {args.process_id}"
        )
    if not args.gather_timeout > 0:
        raise ValueError(f"--gather-timeout must be > 0 s, got {args.gather_timeout}")
    return args.coordinator, args.num_processes, args.process_id


def is_parquet(out) -> bool:
    """Whether ``--out`` names a Parquet file rather than a folder."""
    return str(out).lower().endswith((".parquet", ".pq"))


def check_out(out) -> None:
    """``--out`` usable, before anything is computed: a writable folder, or a Parquet file
    in a writable folder with pyarrow installed; ``ValueError`` naming ``--out``."""
    if is_parquet(out):
        check_output_file(out, "--out")
        try:
            _require("pandas"), _require("pyarrow")
        except ImportError as exc:
            raise ValueError(f"--out {out}: {exc}") from None
    else:
        check_output_dir(out, "--out")


def run(args) -> int:
    from .._plots import save_sweep_plots  # matplotlib only once the options parsed

    check_out(args.out)
    dist = check_distributed(args)
    if dist is not None:  # before anything starts JAX's backend
        import jax

        jax.distributed.initialize(
            coordinator_address=dist[0], num_processes=dist[1], process_id=dist[2]
        )
    params = params_from_args(args)
    axes, ranges, fixed = {}, {}, {}
    for opt, field, dim, _ in AXES:
        text = getattr(args, dest(opt))
        if text is None:
            continue
        vals, rng = parse_axis(text, dim, opt)
        if len(vals) > 1:
            axes[field], ranges[field] = vals, rng
        else:
            fixed[field] = float(vals[0])
    base = dict(REFERENCE_MANEUVER)
    base.update({k: v for k, v in fixed.items() if k in MANEUVER_TABLE})
    param_fixed = {k: v for k, v in fixed.items() if k not in MANEUVER_TABLE}
    if param_fixed:
        params = with_leaves(params, param_fixed)
    if args.random is not None:
        if not ranges:
            raise ValueError("--random needs at least one axis given as START:STOP")
        design = random_design(
            ranges, args.random, args.method, args.seed, base=base, params=params
        )
    elif axes:
        design = grid(base=base, params=params, **axes)
    else:
        raise ValueError("give at least one axis with several values, e.g. --v0 15:35:21")
    base_params = params  # scalar leaves: the parameter file kept in the metadata
    about = dict(
        kind="random" if args.random is not None else "grid",
        axes={k: np.asarray(v).tolist() for k, v in axes.items()},
        fixed=fixed, road=args.road, friction=args.friction,
    )  # fmt: skip
    if args.random is not None:
        about.update(ranges=ranges, n=args.random, method=args.method, seed=args.seed)
        del about["axes"]
    params, man = design
    n = int(np.size(man.v0))
    if not args.quiet:
        print(f"twqd sweep: {n} scenarios", file=sys.stderr, flush=True)
    res = sweep(
        params,
        man,
        dt=args.dt,
        duration=args.duration,
        batch_size=args.batch_size,
        progress=not args.quiet,
        distributed=dist is not None,
    )
    parquet = is_parquet(args.out)
    if res.is_part:
        parts = args.out + ".parts" if parquet else os.path.join(args.out, "parts")
        if res.process_index != 0:
            print(res.save(parts))
            return 0
        if not args.quiet:
            print(f"twqd sweep: waiting for {res.process_count - 1} other part(s) in {parts}",
                  file=sys.stderr, flush=True)  # fmt: skip
        res = gather_sweep(res, parts, timeout=args.gather_timeout)
    if parquet:
        out_dir = os.path.dirname(os.path.abspath(args.out))
        os.makedirs(out_dir, exist_ok=True)
        print(res.to_parquet(args.out, params=base_params, design=about))
    else:
        os.makedirs(args.out, exist_ok=True)
        csv_path = os.path.join(args.out, "sweep.csv")
        res.to_csv(csv_path, digits=output_digits())
        print(csv_path)
        varied = list(axes) if args.random is None else list(ranges)
        for path in save_sweep_plots(res, varied, args.out, is_grid=args.random is None):
            print(path)
    d = res.describe()
    dist_m = d["stopping_distance"]
    print(
        f"twqd sweep: {n} scenarios in {res.seconds:.1f} s ({n / res.seconds:.1f} per s); "
        f"{d['n_spun']} spun, {d['n_nonfinite']} non-finite; stopping distance "
        f"{show(dist_m['min'], 'length', args.units, '.1f')} to "
        f"{show(dist_m['max'], 'length', args.units, '.1f')}",
        file=sys.stderr,
    )
    return 0
