"""Options and conventions shared by the ``twqd`` subcommands.

* Options: road, friction model, parameter file, and the manoeuvre options, generated
  from :data:`twqd_jax.MANEUVER_TABLE`.
* Exit status (:data:`EXIT_OK`, :data:`EXIT_FAILED`, :data:`EXIT_USAGE`): 0 success, 1 the
  computation failed or did not converge (raise :class:`ComputationFailed`), 2 bad usage
  or input (raise ``ValueError``, or ``OSError`` on a user path); :func:`twqd_jax.cli.main`
  turns each into one line of stderr, never a traceback.
* Checks before computing: :func:`check_output_dir` / :func:`check_output_file` /
  :func:`check_input_file` raise ``ValueError`` naming the option, so a bad path fails at
  once and nothing is half-written.
* :func:`report_warnings`: Python warnings raised during a command become one line each,
  ``twqd <command>: warning: <message>``, on stderr.
* :func:`round_floats`: numbers written to JSON and CSV rounded to the precision the
  computation has (:func:`output_digits`).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from .. import MANEUVER_TABLE, MODELS, ROADS, default_params, load_case, parse_quantity
from .._units import DISPLAY_UNITS, UNITS, SI_UNIT, convert, display_unit

EXIT_OK = 0
"""Exit status: success."""
EXIT_FAILED = 1
"""Exit status: the computation failed or did not converge (:class:`ComputationFailed`)."""
EXIT_USAGE = 2
"""Exit status: bad usage or input (argparse errors, ``ValueError``, ``OSError`` on a path)."""


class ComputationFailed(RuntimeError):
    """The computation ran but failed or did not converge; :func:`twqd_jax.cli.main`
    prints the message on one line of stderr and exits with :data:`EXIT_FAILED` (1).
    Raise it *after* writing whatever results are still worth keeping."""


def _one_line(text) -> str:
    return " ".join(str(text).split())


@contextlib.contextmanager
def report_warnings(command: str, stream=None):
    """Within the block, print each Python warning as one line
    ``twqd <command>: warning: <message>`` on ``stream`` (default ``sys.stderr``) instead
    of Python's two-line form with a source position. The warning filters are kept (a
    warning repeated from the same place is shown once); ``--quiet`` does not hide them,
    since they concern the validity of the results."""

    def show(message, category, filename, lineno, file=None, line=None):
        out = stream if stream is not None else sys.stderr
        print(f"twqd {command}: warning: {_one_line(message)}", file=out, flush=True)

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(folder: Path) -> bool:
    """Whether a file can be created in the existing folder (tried, then removed)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return False
    return True


def check_output_dir(path, option: str = "--out") -> Path:
    """Check, before any computation, that the folder ``path`` exists and is writable or
    can be created; nothing is created. Returns it as a ``Path``.

    Raises:
        ValueError: naming ``option``, when ``path`` is a file, lies under a file, or its
            folder (or nearest existing parent) is not writable.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{option}: {str(path)!r} is a file, expected a folder")
    base = _nearest_existing(p)
    if not base.is_dir():
        raise ValueError(f"{option}: cannot create folder {str(path)!r}: {str(base)!r} is a file")
    if not _probe_writable(base):
        raise ValueError(f"{option}: folder {str(base)!r} is not writable")
    return p


def check_output_file(path, option: str = "--out") -> Path:
    """Check, before any computation, that the file ``path`` can be written (its folder
    exists or can be created and is writable; an existing ``path`` is a writable file);
    nothing is created. Returns it as a ``Path``; ``ValueError`` naming ``option``."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{option}: {str(path)!r} is a folder, expected a file")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{option}: file {str(path)!r} is not writable")
    check_output_dir(p.parent if str(p.parent) else Path("."), option)
    return p


def check_input_file(path, option: str) -> Path:
    """Check that the input file ``path`` exists and can be read; ``ValueError`` naming
    ``option`` otherwise. Returns it as a ``Path``."""
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{option}: no such file {str(path)!r}")
    if p.is_dir():
        raise ValueError(f"{option}: {str(path)!r} is a folder, expected a file")
    if not os.access(p, os.R_OK):
        raise ValueError(f"{option}: file {str(path)!r} is not readable")
    return p


FLOAT32_DIGITS = 7
"""Significant digits written for results computed in float32 (24-bit mantissa, 7.2
decimal digits): ``4879.2197265625`` is written ``4879.22``."""
FLOAT64_DIGITS = 10
"""Significant digits written for results computed in float64 (``jax_enable_x64``): the
integrator's and solvers' tolerances, not the 15.9 digits of the format, bound them."""


def output_digits() -> int:
    """Significant digits of the numbers ``twqd`` writes: :data:`FLOAT64_DIGITS` when JAX
    runs in float64 (``jax_enable_x64``), else :data:`FLOAT32_DIGITS`."""
    import jax

    return FLOAT64_DIGITS if jax.config.jax_enable_x64 else FLOAT32_DIGITS


def round_sig(x: float, digits: int) -> float:
    """``x`` rounded to ``digits`` significant digits (non-finite values unchanged)."""
    x = float(x)
    if not math.isfinite(x) or x == 0.0:
        return x
    return float(f"{x:.{digits}g}")


def round_floats(obj, digits: int | None = None):
    """A copy of ``obj`` (nested dicts, lists, tuples, NumPy scalars and arrays) with every
    float rounded to ``digits`` significant digits (default :func:`output_digits`), for
    JSON; ints, bools and strings are kept. NumPy arrays become (nested) lists."""
    if digits is None:
        digits = output_digits()
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return round_sig(obj, digits)
    if isinstance(obj, np.ndarray):
        return round_floats(obj.tolist(), digits)
    if isinstance(obj, dict):
        return {k: round_floats(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [round_floats(v, digits) for v in obj]
    return obj


def float_format(digits: int | None = None) -> str:
    """The ``%``-format of a CSV number at ``digits`` significant digits (default
    :func:`output_digits`): ``"%.7g"``; for ``np.savetxt`` / ``np.char.mod``."""
    return f"%.{output_digits() if digits is None else digits}g"


def add_model_args(parser, *, road_default="dry_asphalt") -> None:
    """Add ``--road``, ``--friction``, ``--mu`` and ``--params FILE`` to ``parser``."""
    parser.add_argument("--road", default=road_default, choices=ROADS, help="road surface preset")
    parser.add_argument("--friction", default="persson", choices=MODELS, help="friction law")
    parser.add_argument("--mu", type=float, default=None, help="μ of --friction constant")
    parser.add_argument(
        "--params", metavar="FILE", default=None,
        help="TOML or JSON parameter file merged over the road preset",
    )  # fmt: skip


def case_from_args(args):
    """``(Params, Maneuver or None)`` from the options of :func:`add_model_args`: the
    parameters, and the ``[maneuver]`` of the ``--params`` file if it has one."""
    options = dict(road=args.road, friction=args.friction)
    if args.mu is not None:
        options["mu"] = args.mu
    if getattr(args, "params", None):
        check_input_file(args.params, "--params")
        return load_case(args.params, **options)
    return default_params(**options), None


def params_from_args(args):
    """Build :class:`~twqd_jax.Params` from the options of :func:`add_model_args`."""
    return case_from_args(args)[0]


def dest(option: str) -> str:
    """The ``args`` attribute of a command-line option: ``--brake-front`` → ``brake_front``."""
    return option.lstrip("-").replace("-", "_")


def parse_number(text, name) -> float:
    """A finite plain number, or ``ValueError`` naming the option ``name``."""
    try:
        x = float(text)
    except ValueError:
        raise ValueError(f"{name}: {text!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{name}: must be finite, got {text!r}")
    return x


def parse_value(text, dimension: str, name) -> float:
    """A command-line value in SI: a plain number for a dimensionless value (a scale),
    else a quantity with an optional unit (:func:`~twqd_jax.parse_quantity`)."""
    if dimension == "dimensionless":
        return parse_number(text, name)
    return parse_quantity(text, dimension, name=name)


def accepted_units(dimension: str) -> str:
    """The units besides SI that a value of ``dimension`` accepts (:func:`parse_value`), one
    spelling per unit: ``"km/h, mph, ft/s, mm/s, um/s"`` for a speed, ``""`` for none."""
    if dimension == "dimensionless":
        return ""
    seen, names = {1.0}, []
    for unit, factor in UNITS[dimension].items():
        if factor not in seen:
            seen.add(factor)
            names.append(unit)
    return ", ".join(names)


def maneuver_units() -> str:
    """The SI units of the manoeuvre fields in table order, once each: ``m/s, rad, N m, s``."""
    return ", ".join(dict.fromkeys(info.unit for info in MANEUVER_TABLE.values()))


def value_help(info) -> str:
    """Help text of a manoeuvre option: description, default and the units accepted."""
    units = accepted_units(info.dimension)
    accepted = f"; {units} accepted" if units else ""
    return f"{info.description} (default {info.reference:g} {info.unit}{accepted})"


def reference_text() -> str:
    """The reference manoeuvre as options: ``--v0 20 m/s, --steer -1.5 rad, ...``."""
    return ", ".join(
        f"{info.option} {info.reference:g} {info.unit}" for info in MANEUVER_TABLE.values()
    )


def add_units_arg(parser) -> None:
    """Add ``--units {si,us}`` (how results are shown; files stay SI) to ``parser``."""
    parser.add_argument(
        "--units", choices=tuple(DISPLAY_UNITS), default="si",
        help="units of the results shown: si (m/s, m), or us (mph, ft, lbf, lbf ft; SI "
        "beside them); files stay SI",
    )  # fmt: skip


def show(value, dimension: str, units: str = "si", fmt: str = ".2f") -> str:
    """``value`` (SI) as text for a report: ``"20.00 m/s"`` in ``si``; in ``us`` the
    :data:`~twqd_jax._units.DISPLAY_UNITS` unit with SI beside it, ``"44.74 mph (20.00 m/s)"``."""
    si = SI_UNIT[dimension]
    text = f"{float(value):{fmt}} {si}".rstrip()
    unit = display_unit(dimension, units)
    if unit == si:
        return text
    return f"{convert(float(value), dimension, unit):{fmt}} {unit} ({text})"


def in_units(value, dimension: str, units: str = "si") -> float:
    """``value`` (SI) in the unit ``units`` shows ``dimension`` in (:func:`show`)."""
    return convert(value, dimension, display_unit(dimension, units))
