"""Unit strings for user input: "72 km/h", "45 mph", "-86 deg", "700 N m" → SI floats.

A quantity is a number with an optional unit, ``"1480 kg"``, ``"2.70 m"``, ``"310mm"``;
a bare number (or a Python ``int``/``float``) is taken as SI. Every parameter and
manoeuvre value of twqd-jax has one *dimension* (a key of :data:`UNITS`), and a unit is
accepted only for its own dimension: ``"1.5 m"`` given for a mass is refused, naming the
value, the dimension it has and the one expected.

Spelling: blanks, ``·`` and ``*`` between unit symbols are optional (``"N m"``, ``"N·m"``,
``"Nm"``); ``²``/``³``/``⁻¹`` may be written ``^2``/``^3``/``^-1``; ``µ`` may be ``u``.
Matching is case-sensitive (``MPa`` is not ``mPa``), with a case-insensitive fallback
where that is unambiguous within the dimension (``"KM/H"``, ``"Kg"``).

Conversion is exact where the factor is rational: the decimal text and the factor are
multiplied as fractions and rounded once, so ``"72 km/h"`` gives exactly ``20.0`` and
``"310 mm"`` exactly ``0.31``. Factors involving π (degrees, rpm) are rational multiples
of ``math.pi``. The table is small on purpose; each entry is tested (tests/test_units.py).

US customary units sit beside SI: ``mph``/``mi/h`` and ``ft/s`` for speeds, ``ft``, ``in``
and ``mi`` for lengths, ``lb``, ``lbf``, ``lbf ft``, ``psi``. Three ratio-like quantities of
accident reconstruction have their own dimension or unit:

* a *deceleration* (or any acceleration) may be written in multiples of standard gravity,
  ``"0.7 g"`` = 0.7 × 9.80665 m/s² (dimension ``acceleration``; the ``g`` of a mass is the
  gram, of an acceleration standard gravity: the dimension decides);
* a *drag factor* f (dimension ``drag_factor``) is a deceleration divided by standard
  gravity, a plain ratio: ``"0.72"``, ``"0.72 g"`` and ``"72 %"`` are the same value;
* a *grade* (dimension ``grade``) is a road slope as rise over run, a plain ratio:
  ``"5 %"`` is 0.05 (an angle of atan(0.05) = 2.86°; degrees are not accepted there,
  since the conversion is not a factor).

:func:`format_quantity` writes a value in SI or in a unit of the caller's choice, and
:data:`DISPLAY_UNITS` names the units of each display system (``si``, ``us``) that the
command line's ``--units`` option uses; files stay SI.
"""

from __future__ import annotations

import math
import numbers
import re
from fractions import Fraction

KG_TO_MG = 1e6  # wear is kg in code, mg in reports and plots

_PI = Fraction(math.pi)
_DEG = _PI / 180
_INCH = Fraction("0.0254")  # exact by definition (1959)
_FOOT = Fraction("0.3048")
_POUND = Fraction("0.45359237")
_LBF = Fraction("4.4482216152605")  # pound-force = lb · standard gravity 9.80665 m/s²
_SLUG = _LBF / _FOOT  # lbf s²/ft, the mass unit of US vehicle-dynamics data (NHTSA, SAE)
_MILE = 5280 * _FOOT
_G0 = Fraction("9.80665")  # m/s², standard gravity (CGPM 1901), exact by definition
STANDARD_GRAVITY = float(_G0)
"""Standard gravity [m/s²], the unit ``g`` of an acceleration and of a drag factor."""


def _f(x) -> Fraction:
    return x if isinstance(x, Fraction) else Fraction(str(x))


# dimension -> {unit spelling: factor to SI}; the first spelling of each is the SI unit
# written by twqd (ASCII only, so files and terminals never see an encoding problem).
_TABLE = {
    "dimensionless": {"": 1, "1": 1, "-": 1, "%": Fraction(1, 100)},
    "length": {
        "m": 1, "mm": Fraction(1, 1000), "cm": Fraction(1, 100), "km": 1000,
        "um": Fraction(1, 10**6), "in": _INCH, "ft": _FOOT, "mi": _MILE,
    },
    "area": {
        "m^2": 1, "cm^2": Fraction(1, 10**4), "mm^2": Fraction(1, 10**6), "in^2": _INCH**2,
        "ft^2": _FOOT**2,
    },
    "wavenumber": {
        "1/m": 1, "/m": 1, "m^-1": 1, "1/cm": 100, "1/mm": 1000, "mm^-1": 1000,
        "1/um": 10**6, "um^-1": 10**6,
    },
    "mass": {
        "kg": 1, "g": Fraction(1, 1000), "t": 1000, "lb": _POUND, "lbs": _POUND, "slug": _SLUG,
    },
    "time": {
        "s": 1, "ms": Fraction(1, 1000), "us": Fraction(1, 10**6), "ns": Fraction(1, 10**9),
        "min": 60, "h": 3600,
    },
    "speed": {
        "m/s": 1, "km/h": Fraction(1000, 3600), "kph": Fraction(1000, 3600),
        "kmh": Fraction(1000, 3600), "mph": _MILE / 3600, "mi/h": _MILE / 3600, "ft/s": _FOOT,
        "mm/s": Fraction(1, 1000), "um/s": Fraction(1, 10**6),
    },
    "acceleration": {"m/s^2": 1, "ft/s^2": _FOOT, "g": _G0},
    # deceleration / standard gravity, and rise / run: plain ratios with their own dimension
    "drag_factor": {"": 1, "1": 1, "g": 1, "%": Fraction(1, 100)},
    "grade": {"": 1, "1": 1, "%": Fraction(1, 100)},
    "angle": {"rad": 1, "deg": _DEG, "°": _DEG, "mrad": Fraction(1, 1000)},
    "angular_speed": {
        "rad/s": 1, "deg/s": _DEG, "°/s": _DEG, "rpm": 2 * _PI / 60, "1/s": 1,
    },
    "per_angle": {"1/rad": 1, "/rad": 1, "rad^-1": 1, "1/deg": 1 / _DEG, "/deg": 1 / _DEG},
    "force": {"N": 1, "kN": 1000, "daN": 10, "lbf": _LBF},
    "force_per_angle": {"N/rad": 1, "kN/rad": 1000, "N/deg": 1 / _DEG, "kN/deg": 1000 / _DEG},
    "torque": {
        "N m": 1, "Nm": 1, "kN m": 1000, "kNm": 1000, "daN m": 10, "daNm": 10,
        "lbf ft": _LBF * _FOOT, "ft lbf": _LBF * _FOOT,
        "lb ft": _LBF * _FOOT,
    },
    "rotational_stiffness": {
        "N m/rad": 1, "Nm/rad": 1, "kN m/rad": 1000, "kNm/rad": 1000, "N m/deg": 1 / _DEG,
        "Nm/deg": 1 / _DEG, "kN m/deg": 1000 / _DEG,
    },
    "rotational_damping": {
        "N m s/rad": 1, "Nms/rad": 1, "kN m s/rad": 1000, "N m s/deg": 1 / _DEG,
        "kN m s/deg": 1000 / _DEG,
    },
    "pressure": {
        "Pa": 1, "kPa": 1000, "MPa": 10**6, "GPa": 10**9, "bar": 10**5,
        "psi": _LBF / _INCH**2, "N/m^2": 1, "N/mm^2": 10**6,
    },
    "inertia": {
        "kg m^2": 1, "kgm^2": 1, "kg cm^2": Fraction(1, 10**4), "lb ft^2": _POUND * _FOOT**2,
        "slug ft^2": _SLUG * _FOOT**2, "lbf ft s^2": _LBF * _FOOT,
    },
    "density": {"kg/m^3": 1, "g/cm^3": 1000, "g/l": 1, "kg/l": 1000},
    "power": {"W": 1, "mW": Fraction(1, 1000), "kW": 1000},
    # w = a·P^b: the unit of a depends on b, so only mass-rate prefixes are offered
    "wear_coefficient": {
        "kg/(s W^b)": 1, "g/(s W^b)": Fraction(1, 1000), "mg/(s W^b)": Fraction(1, 10**6),
    },
}  # fmt: skip

UNITS: dict[str, dict[str, float]] = {
    dim: {u: float(_f(k)) for u, k in table.items()} for dim, table in _TABLE.items()
}
"""dimension -> {unit spelling: factor to SI} (floats, for reading; conversion is exact)."""

SI_UNIT: dict[str, str] = {dim: next(iter(t)) for dim, t in _TABLE.items()}
"""dimension -> the SI unit twqd writes ("" for dimensionless)."""

DIMENSIONS = tuple(_TABLE)

# a readable name of each dimension for messages
_DIM_WORDS = {d: d.replace("_", " ") for d in DIMENSIONS}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
_SUPERSCRIPTS = {"²": "^2", "³": "^3", "⁻¹": "^-1", "µ": "u", "μ": "u"}


def normalize_unit(unit: str) -> str:
    """The matching key of a unit spelling.

    ``·``, ``⋅`` and ``*`` become blanks, runs of blanks one blank, and blanks next to
    ``/``, ``^`` and parentheses are dropped; superscripts become ``^2``, ``^3``, ``^-1``
    and ``µ`` becomes ``u``. Blanks *between* symbols are kept, so ``"m s"`` is never
    read as ``"ms"``; glued forms such as ``"Nm"`` are listed in the table explicitly.
    """
    s = unit
    for k, v in _SUPERSCRIPTS.items():
        s = s.replace(k, v)
    s = re.sub(r"[·⋅*]", " ", s)
    s = re.sub(r"\s+", " ", s).strip()
    return re.sub(r"\s*([/^()])\s*", r"\1", s)


# dimension -> {normalized spelling: exact factor}, and a case-folded index of the same
_EXACT = {d: {normalize_unit(u): _f(k) for u, k in t.items()} for d, t in _TABLE.items()}
_FOLDED: dict[str, dict[str, set]] = {}
for _d, _t in _EXACT.items():
    _FOLDED[_d] = {}
    for _u, _k in _t.items():
        _FOLDED[_d].setdefault(_u.lower(), set()).add(_k)


def _lookup(dimension: str, unit: str):
    """Exact factor of ``unit`` in ``dimension``, or ``None``."""
    key = normalize_unit(unit)
    if key in _EXACT[dimension]:
        return _EXACT[dimension][key]
    candidates = _FOLDED[dimension].get(key.lower(), set())
    return next(iter(candidates)) if len(candidates) == 1 else None


def unit_dimension(unit: str):
    """The dimensions whose table knows ``unit`` (for messages), as a tuple."""
    return tuple(d for d in DIMENSIONS if _lookup(d, unit) is not None)


def _describe_units(dimension: str) -> str:
    names = [u for u in _TABLE[dimension] if u]
    si = SI_UNIT[dimension]
    bare = f"a bare number in {si}" if si else "a bare number"
    return f"use one of {', '.join(names)} (or {bare})"


def parse_quantity(text, dimension: str, *, name: str = "value") -> float:
    """Convert ``text`` (a number or "number unit") of ``dimension`` to SI.

    Args:
        text: e.g. ``"72 km/h"``, ``"45mph"``, ``"1.2e3 kg"``, ``20``.
        dimension: a key of :data:`UNITS` (``"speed"``, ``"mass"``, ``"torque"``, ...).
        name: the value's name (a parameter key, a command-line option), for messages.

    Returns:
        The value in the SI unit of ``dimension`` (:data:`SI_UNIT`), a Python float.

    Raises:
        ValueError: not a finite number, or a unit that is not one of ``dimension``; the
            message names ``name``, the value and the expected dimension.

    Example:
        >>> parse_quantity("72 km/h", "speed")
        20.0
    """
    if dimension not in _TABLE:
        raise ValueError(f"unknown dimension {dimension!r}; one of {', '.join(DIMENSIONS)}")
    expect = _DIM_WORDS[dimension]
    if isinstance(text, bool) or not isinstance(text, (numbers.Real, str)):
        raise ValueError(
            f"{name}: expected a {expect} as a number or a string like "
            f"'{_example(dimension)}', got {text!r}"
        )
    if not isinstance(text, str):
        x = float(text)
        if not math.isfinite(x):
            raise ValueError(f"{name}: must be a finite {expect}, got {text!r}")
        return x
    m = _NUMBER.match(text)
    if not m:
        raise ValueError(
            f"{name}: cannot read {text!r} as a {expect} (a number with an optional unit, "
            f"e.g. '{_example(dimension)}')"
        )
    number, unit = m.group(1), m.group(2)
    if not unit:
        return float(number)
    factor = _lookup(dimension, unit)
    if factor is None:
        others = unit_dimension(unit)
        what = (
            f"unit {unit!r} is a {' / '.join(_DIM_WORDS[d] for d in others)} unit"
            if others
            else f"unit {unit!r} is not known"
        )
        raise ValueError(
            f"{name} = {text!r}: {what}, expected a {expect}; {_describe_units(dimension)}"
        )
    try:
        x = float(Fraction(number) * factor)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise ValueError(f"{name}: {text!r} is out of the floating-point range")
    return x


def _example(dimension: str) -> str:
    units = [u for u in _TABLE[dimension] if u]
    return f"1.5 {units[0]}" if units else "1.5"


def unit_factor(dimension: str, unit: str) -> float:
    """The SI value of one ``unit`` of ``dimension`` (``unit_factor("speed", "mph")`` is
    0.44704 m/s); ``ValueError`` naming the accepted units for an unknown one."""
    if dimension not in _TABLE:
        raise ValueError(f"unknown dimension {dimension!r}; one of {', '.join(DIMENSIONS)}")
    factor = _lookup(dimension, unit)
    if factor is None:
        raise ValueError(f"unit {unit!r} is not a {_DIM_WORDS[dimension]} unit; "
                         f"{_describe_units(dimension)}")  # fmt: skip
    return float(factor)


def convert(value, dimension: str, unit: str) -> float:
    """``value`` in SI expressed in ``unit`` (``convert(20.1168, "speed", "mph")`` is
    45.0): the exact quotient, rounded once. NumPy arrays are converted element-wise (in
    floating point then)."""
    factor = _lookup(dimension, unit) if dimension in _TABLE else None
    if factor is None:
        unit_factor(dimension, unit)  # raises, naming the accepted units
    def one(x):
        x = float(x)
        return float(Fraction(x) / factor) if math.isfinite(x) else x

    if isinstance(value, numbers.Real):
        return one(value)
    import numpy as np

    a = np.asarray(value, dtype=float)
    return np.array([one(x) for x in a.reshape(-1)], dtype=float).reshape(a.shape)


def _decimal_text(q: Fraction, digits: int) -> str:
    """The exact rational ``q`` rounded to ``digits`` significant digits, positional for
    magnitudes 1e-5 … 1e16 (``"100"``, not ``"1e+02"``), else in exponent form."""
    import decimal

    with decimal.localcontext() as ctx:
        ctx.prec = digits
        d = (decimal.Decimal(q.numerator) / decimal.Decimal(q.denominator)).normalize()
    if d.is_zero():
        return "0"
    return format(d, "f") if -5 <= d.adjusted() < 16 else format(d, "e")


def format_quantity(value: float, dimension: str, unit: str | None = None,
                    digits: int | None = None):
    """``value`` (SI) as text, in SI or in ``unit``.

    Without ``digits`` the text reads back exactly (:func:`parse_quantity` returns
    ``value`` again): the number is the shortest that does, Python's ``repr`` in SI. With
    ``digits`` it has that many significant digits (for display). The unit follows the
    number, except for dimensionless SI values, which stay bare numbers (a float is
    returned then).

    Example:
        >>> format_quantity(parse_quantity("45 mi/h", "speed"), "speed", "mph")
        '45 mph'
    """
    x = float(value)
    if unit is None or unit == SI_UNIT[dimension]:
        unit = SI_UNIT[dimension]
        if digits is None or not math.isfinite(x):
            return x if not unit else f"{x!r} {unit}"
        q = Fraction(x)
    else:
        unit_factor(dimension, unit)  # an unknown unit raises, naming the accepted ones
        if not math.isfinite(x):
            return f"{x!r} {unit}"
        q = Fraction(x) / _lookup(dimension, unit)
    if digits is not None:
        number = _decimal_text(q, digits)
    else:  # the fewest digits of the exact value in ``unit`` that read back as ``x``
        for d in range(1, 40):
            number = _decimal_text(q, d)
            if parse_quantity(f"{number} {unit}" if unit else number, dimension) == x:
                break
    return f"{number} {unit}" if unit else number


DISPLAY_UNITS: dict[str, dict[str, str]] = {
    "si": {},
    "us": {"speed": "mph", "length": "ft", "acceleration": "ft/s^2", "mass": "lb",
           "force": "lbf", "torque": "lbf ft", "pressure": "psi"},
}  # fmt: skip
"""Display system → {dimension: unit} for the command line's ``--units``; a dimension not
listed (and every dimension of ``si``) is shown in SI. ``us``: mph and ft (a US
reconstructionist's units), with lb, lbf, lbf ft and psi."""


def display_unit(dimension: str, system: str = "si") -> str:
    """The unit in which ``system`` (a key of :data:`DISPLAY_UNITS`) shows ``dimension``."""
    if system not in DISPLAY_UNITS:
        raise ValueError(f"units must be one of {', '.join(DISPLAY_UNITS)}, got {system!r}")
    return DISPLAY_UNITS[system].get(dimension, SI_UNIT[dimension])
