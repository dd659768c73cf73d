"""``twqd simulate``: one manoeuvre, a per-wheel table, and optional CSV/JSON/PNG output.

The table is in SI, or with ``--units us`` in mph, ft, lbf and lbf ft with SI beside them;
the files under ``--out`` are SI, their numbers rounded to the precision of the
computation (:func:`~._common.round_floats`). ``--out`` is checked before the run.
Exit status: 0 ok (a run that has not stopped within the horizon is a warning), 1 the
run went non-finite, 2 bad input or an unusable ``--out``."""

from __future__ import annotations

import argparse
import csv
import json
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np

from .. import (
    DEFAULT_DT,
    DIFFERENCES,
    MANEUVER_TABLE,
    REFERENCE_MANEUVER,
    WHEELS,
    Maneuver,
    differences,
    simulate,
    summarize,
)
from .._summary import CRAWL_SPEED
from ._common import (
    ComputationFailed,
    add_model_args,
    add_units_arg,
    case_from_args,
    check_output_dir,
    dest,
    float_format,
    in_units,
    maneuver_units,
    parse_value,
    reference_text,
    round_floats,
    show,
    value_help,
)
from .._units import display_unit

EPILOG = f"""\
Units: a bare number is SI ({maneuver_units()}); each option also accepts the units its help
lists, e.g.  --v0 "72 km/h"  --v0 "45 mi/h"  --steer "-86 deg"  --brake-front "0.7 kN m".
Results: --units us shows mph, ft, lbf and lbf ft (SI beside them); the files stay SI.
Peak slips are taken above %g m/s (the last crawl before the stop is left out).
Exit status: 0 ok, 1 the run went non-finite, 2 bad input or an unusable --out.
""" % CRAWL_SPEED + textwrap.fill(
    f"Default: the paper's reference case ({reference_text()}) or the [maneuver] of "
    "--params, on dry asphalt.",
    88,
)


def add_parser(subparsers):
    p = subparsers.add_parser(
        "simulate", help="simulate one braking/steering manoeuvre to rest",
        description="Simulate one manoeuvre with the 9-DOF model and report wear per tire.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    for info in MANEUVER_TABLE.values():
        p.add_argument(info.option, default=None, help=value_help(info))
    p.add_argument("--dt", type=float, default=DEFAULT_DT, help=f"RK4 step [s] (default {DEFAULT_DT:g})")
    p.add_argument(
        "--duration", type=float, default=None, help="horizon [s] (default: until stopped)"
    )
    add_model_args(p)
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="write trajectory.csv, summary.json and PNG plots here (checked before the run)",
    )
    add_units_arg(p)
    p.add_argument("--quiet", action="store_true", help="no table or timing lines on stdout")
    p.set_defaults(func=run)
    return p


def maneuver_from_args(args, file_maneuver=None) -> Maneuver:
    """The manoeuvre: command-line values over ``file_maneuver`` (the ``[maneuver]`` of
    ``--params``, if any) over the paper's reference case."""
    base = Maneuver(**REFERENCE_MANEUVER) if file_maneuver is None else file_maneuver
    values = {}
    for name, info in MANEUVER_TABLE.items():
        given = getattr(args, dest(info.option))
        values[name] = (
            getattr(base, name)
            if given is None
            else parse_value(given, info.dimension, info.option)
        )
    return Maneuver(**{k: float(v) for k, v in values.items()})


def road_label(args) -> str:
    return (
        f"{args.road} (or the base of {args.params})"
        if getattr(args, "params", None)
        else args.road
    )


def format_table(summary: dict, maneuver: Maneuver, road: str, units: str = "si") -> str:
    """The report of a run: manoeuvre, per-wheel table, differences, stop; ``units`` is
    ``si`` or ``us`` (:func:`~._common.show`: US units with SI beside them)."""
    v0 = float(maneuver.v0)
    speed = show(v0, "speed", units) if units != "si" else f"{v0:.2f} m/s ({v0 * 3.6:.1f} km/h)"
    bf, br = float(maneuver.brake_torque_front), float(maneuver.brake_torque_rear)
    tu = display_unit("torque", units)
    brakes = f"{in_units(bf, 'torque', units):.0f}/{in_units(br, 'torque', units):.0f} {tu}"
    if units != "si":
        brakes += f" ({bf:.0f}/{br:.0f} N m)"
    fu, lu = display_unit("force", units), display_unit("length", units)
    lines = [
        f"v0 = {speed}, steering wheel {float(maneuver.steering_wheel_angle):+.3f} rad, "
        f"brakes {brakes} per wheel, road {road}",
        "",
        f"{'wheel':<6}{f'peak load [{fu}]':>16}{'peak |slip|':>13}{'total wear [mg]':>17}"
        f"{f'mark length [{lu}]':>18}",
    ]
    for w in WHEELS:
        s = summary["wheels"][w]
        lines.append(
            f"{w:<6}{in_units(s['peak_load_N'], 'force', units):>16.0f}{s['peak_slip_ratio']:>13.3f}"
            f"{s['total_wear_mg']:>17.4f}{in_units(s['mark_length_m'], 'length', units):>18.2f}"
        )
    lines.append(f"(peak slips above {summary.get('slip_min_speed_m_s', CRAWL_SPEED):g} m/s: "
                 "the last crawl before the stop is left out)")  # fmt: skip
    lines += ["", f"{'difference':<28}{'final [mg]':>12}{'max |.| [mg]':>14}"]
    names = {"front_axle": "front axle (FL - FR)", "rear_axle": "rear axle (RL - RR)",
             "right_side": "right side (FR - RR)", "left_side": "left side (FL - RL)"}  # fmt: skip
    for d in DIFFERENCES:
        s = summary["differences"][d]
        lines.append(f"{names[d]:<28}{s['final_mg']:>12.4f}{s['max_abs_mg']:>14.4f}")
    lines += [
        "",
        f"stop time {summary['stop_time_s']:.2f} s, stopping distance "
        f"{show(summary['stopping_distance_m'], 'length', units)}, "
        f"peak yaw rate {summary['peak_yaw_rate_rad_s']:+.3f} rad/s, max sideslip "
        f"{np.degrees(summary['max_sideslip_rad']):.1f} deg"
        + ("  ** SPUN **" if summary["spun"] else ""),
    ]
    return "\n".join(lines)


def write_outputs(out_dir, trajectory, params, summary) -> list:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cols = {"t_s": trajectory.t, "x_m": trajectory.x, "y_m": trajectory.y, "yaw_rad": trajectory.yaw,
            "u_m_s": trajectory.u, "v_m_s": trajectory.v, "yaw_rate_rad_s": trajectory.yaw_rate,
            "roll_rad": trajectory.roll, "pitch_rad": trajectory.pitch}  # fmt: skip
    per_wheel = {"omega_rad_s": trajectory.omega, "fx_N": trajectory.fx, "fy_N": trajectory.fy,
                 "fz_N": trajectory.fz, "slip_ratio": trajectory.slip_ratio,
                 "slip_angle_rad": trajectory.slip_angle, "mu": trajectory.mu,
                 "friction_power_W": trajectory.friction_power, "wear_rate_kg_s": trajectory.wear_rate,
                 "wear_kg": trajectory.wear, "path_length_m": trajectory.path_length,
                 "deposit_kg_m": trajectory.deposit}  # fmt: skip
    for name, arr in per_wheel.items():
        a = np.asarray(arr)
        for i, w in enumerate(WHEELS):
            cols[f"{name}_{w}"] = a[:, i]
    for name, series in differences(np.asarray(trajectory.wear)).items():
        cols[f"diff_{name}_kg"] = series
    names = list(cols)
    data = np.stack([np.asarray(cols[k], dtype=float) for k in names], axis=1)
    csv_path = out / "trajectory.csv"
    with open(csv_path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(names)
        wr.writerows(np.char.mod(float_format(), data).tolist())
    json_path = out / "summary.json"
    json_path.write_text(json.dumps(round_floats(summary), indent=2))
    from .._plots import save_run_plots  # matplotlib only when plots are written

    return [csv_path, json_path, *save_run_plots(trajectory, params, out)]


def run(args) -> int:
    if args.out:
        check_output_dir(args.out, "--out")  # before the run: nothing is computed in vain
    params, file_maneuver = case_from_args(args)
    maneuver = maneuver_from_args(args, file_maneuver)
    t0 = time.perf_counter()
    traj = simulate(params, maneuver, dt=args.dt, duration=args.duration)
    summary = summarize(traj)
    elapsed = time.perf_counter() - t0
    summary["maneuver"] = {name: float(getattr(maneuver, name)) for name in MANEUVER_TABLE}
    summary["road"] = args.road
    summary["friction"] = args.friction
    summary["dt_s"] = args.dt
    finite = bool(np.isfinite(summary["stop_time_s"]) and np.isfinite(summary["stopping_distance_m"]))
    if not args.quiet:
        print(format_table(summary, maneuver, road_label(args), args.units))
        print(
            f"({traj.t.shape[0] - 1} RK4 steps of {args.dt:g} s, {elapsed:.1f} s wall time incl. compilation)"
        )
    if finite and not summary["stopped"]:
        warnings.warn("the vehicle had not stopped at the end of the horizon (raise --duration)")
    if args.out:
        paths = write_outputs(args.out, traj, params, summary)
        if not args.quiet:
            print("wrote " + ", ".join(str(p) for p in paths))
    if not finite:
        raise ComputationFailed(
            "the run went non-finite (try a smaller --dt or check the parameters)"
        )
    return 0
