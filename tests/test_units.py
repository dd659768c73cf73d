"""Unit strings → SI (twqd_jax._units): every table entry, exactness, spelling, refusals."""

import math

import numpy as np
import pytest

from twqd_jax import _units as units
from twqd_jax._units import SI_UNIT, UNITS, format_quantity, parse_quantity

# Independent reference: the SI value of "1 <unit>", written out from the definitions
# (NIST SP 811, Appendix B) rather than taken from the module's table.
PI = math.pi
LBF = 4.4482216152605  # N
SLUG = LBF / 0.3048  # kg
EXPECTED = {
    "dimensionless": {"": 1, "1": 1, "-": 1, "%": 0.01},
    "length": {
        "m": 1, "mm": 1e-3, "cm": 1e-2, "km": 1e3, "um": 1e-6, "in": 0.0254, "ft": 0.3048,
        "mi": 1609.344,
    },
    "area": {
        "m^2": 1, "cm^2": 1e-4, "mm^2": 1e-6, "in^2": 0.00064516, "ft^2": 0.09290304,
    },
    "wavenumber": {
        "1/m": 1, "/m": 1, "m^-1": 1, "1/cm": 100, "1/mm": 1e3, "mm^-1": 1e3,
        "1/um": 1e6, "um^-1": 1e6,
    },
    "mass": {
        "kg": 1, "g": 1e-3, "t": 1e3, "lb": 0.45359237, "lbs": 0.45359237,
        "slug": 14.593902937206364,
    },
    "time": {"s": 1, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "min": 60, "h": 3600},
    "speed": {
        "m/s": 1, "km/h": 1 / 3.6, "kph": 1 / 3.6, "kmh": 1 / 3.6, "mph": 0.44704,
        "mi/h": 0.44704, "ft/s": 0.3048, "mm/s": 1e-3, "um/s": 1e-6,
    },
    "acceleration": {"m/s^2": 1, "ft/s^2": 0.3048, "g": 9.80665},
    "drag_factor": {"": 1, "1": 1, "g": 1, "%": 0.01},
    "grade": {"": 1, "1": 1, "%": 0.01},
    "angle": {"rad": 1, "deg": PI / 180, "°": PI / 180, "mrad": 1e-3},
    "angular_speed": {"rad/s": 1, "deg/s": PI / 180, "°/s": PI / 180, "rpm": PI / 30, "1/s": 1},
    "per_angle": {"1/rad": 1, "/rad": 1, "rad^-1": 1, "1/deg": 180 / PI, "/deg": 180 / PI},
    "force": {"N": 1, "kN": 1e3, "daN": 10, "lbf": LBF},
    "force_per_angle": {"N/rad": 1, "kN/rad": 1e3, "N/deg": 180 / PI, "kN/deg": 18e4 / PI},
    "torque": {
        "N m": 1, "Nm": 1, "kN m": 1e3, "kNm": 1e3, "daN m": 10, "daNm": 10,
        "lbf ft": 1.3558179483314004,
        "ft lbf": 1.3558179483314004, "lb ft": 1.3558179483314004,
    },
    "rotational_stiffness": {
        "N m/rad": 1, "Nm/rad": 1, "kN m/rad": 1e3, "kNm/rad": 1e3, "N m/deg": 180 / PI,
        "Nm/deg": 180 / PI, "kN m/deg": 18e4 / PI,
    },
    "rotational_damping": {
        "N m s/rad": 1, "Nms/rad": 1, "kN m s/rad": 1e3, "N m s/deg": 180 / PI,
        "kN m s/deg": 18e4 / PI,
    },
    "pressure": {
        "Pa": 1, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9, "bar": 1e5, "psi": 6894.757293168361,
        "N/m^2": 1, "N/mm^2": 1e6,
    },
    "inertia": {
        "kg m^2": 1, "kgm^2": 1, "kg cm^2": 1e-4, "lb ft^2": 0.0421401100938048,
        "slug ft^2": 1.3558179483314004, "lbf ft s^2": 1.3558179483314004,
    },
    "density": {"kg/m^3": 1, "g/cm^3": 1e3, "g/l": 1, "kg/l": 1e3},
    "power": {"W": 1, "mW": 1e-3, "kW": 1e3},
    "wear_coefficient": {"kg/(s W^b)": 1, "g/(s W^b)": 1e-3, "mg/(s W^b)": 1e-6},
}  # fmt: skip


def test_reference_covers_the_whole_table():
    """A unit added to the module must get an expected value here."""
    assert set(EXPECTED) == set(UNITS)
    for dim in UNITS:
        assert set(EXPECTED[dim]) == set(UNITS[dim]), dim


@pytest.mark.parametrize(
    "dim,unit", [(d, u) for d in EXPECTED for u in EXPECTED[d]], ids=lambda x: str(x)
)
def test_every_unit_converts(dim, unit):
    want = EXPECTED[dim][unit]
    text = f"2.5 {unit}" if unit else "2.5"
    assert parse_quantity(text, dim) == pytest.approx(2.5 * want, rel=1e-15)
    if unit and not unit[0].isdigit():  # no blank between number and unit
        assert parse_quantity(f"2.5{unit}", dim) == parse_quantity(text, dim)


def test_si_unit_is_the_identity():
    for dim, unit in SI_UNIT.items():
        assert UNITS[dim][unit] == 1.0
        assert unit.isascii()


def test_rational_conversions_are_exact():
    """Decimal text × rational factor is rounded once: no 0.31000000000000005."""
    assert parse_quantity("72 km/h", "speed") == 20.0
    assert parse_quantity("36 kph", "speed") == 10.0
    assert parse_quantity("310 mm", "length") == 0.31
    assert parse_quantity("1535 mm", "length") == 1.535
    assert parse_quantity("45 mph", "speed") == 20.1168
    assert parse_quantity("150 ms", "time") == 0.15
    assert parse_quantity("1.2 MPa", "pressure") == 1.2e6
    assert parse_quantity("61 %", "dimensionless") == 0.61
    assert parse_quantity("104.7 in", "length") == 2.65938
    assert parse_quantity("180 deg", "angle") == math.pi
    assert parse_quantity("-90 deg", "angle") == -math.pi / 2


@pytest.mark.parametrize(
    "text,dim,want",
    [
        ("700 N m", "torque", 700.0), ("700 Nm", "torque", 700.0),
        ("700 N·m", "torque", 700.0), ("700 N*m", "torque", 700.0),
        ("0.7 kN m", "torque", 700.0), ("0.7kNm", "torque", 700.0),
        ("700  N   m", "torque", 700.0), ("1.2 kg / m^3", "density", 1.2),
        ("5e-11 kg / (s*W^b)", "wear_coefficient", 5e-11),
        ("1.2 kg m²", "inertia", 1.2), ("1.2 kg*m^2", "inertia", 1.2),
        ("1.2 kg·m^2", "inertia", 1.2), ("1.2 kg/m³", "density", 1.2),
        ("0.28 µs", "time", 0.28e-6), ("0.28 μs", "time", 0.28e-6),
        ("785 m⁻¹", "wavenumber", 785.0), ("-86°", "angle", math.radians(-86)),
        ("5 N m s/rad", "rotational_damping", 5.0), ("72 KM/H", "speed", 20.0),
        ("1480 KG", "mass", 1480.0), ("0.3 mpa", "pressure", 0.3e6),
        ("  1.5e3   kg ", "mass", 1500.0), ("+.5 m", "length", 0.5), ("-2E-3 s", "time", -2e-3),
    ],
)  # fmt: skip
def test_spellings(text, dim, want):
    assert parse_quantity(text, dim) == pytest.approx(want, rel=1e-15)


def test_bare_numbers_are_si():
    assert parse_quantity("20", "speed") == 20.0
    assert parse_quantity(20, "speed") == 20.0
    assert parse_quantity(-1.5, "angle") == -1.5
    assert parse_quantity(np.float32(0.5), "length") == 0.5
    assert isinstance(parse_quantity(3, "mass"), float)


def test_wrong_dimension_names_key_value_and_dimension():
    with pytest.raises(ValueError) as err:
        parse_quantity("1.5 m", "mass", name="vehicle.m")
    msg = str(err.value)
    assert "vehicle.m" in msg and "'1.5 m'" in msg
    assert "expected a mass" in msg and "is a length unit" in msg
    assert "kg" in msg  # the allowed units are listed
    with pytest.raises(ValueError, match="is a torque unit, expected a speed"):
        parse_quantity("700 N m", "speed", name="--v0")


def test_case_fallback_is_only_used_when_unambiguous():
    # "mPa" is not a unit of the table; "MPa" is: the fallback reads "mpa" as MPa but the
    # exact spelling "mPa" would have to be in the table to mean millipascal.
    assert parse_quantity("1 MPa", "pressure") == 1e6
    assert units._lookup("pressure", "mpa") == units._lookup("pressure", "MPa")


# spellings deliberately shared between dimensions (the dimension decides): the plain
# ratios, and "g", the gram of a mass and standard gravity of an acceleration / drag factor
SHARED = {
    "": {"dimensionless", "drag_factor", "grade"},
    "1": {"dimensionless", "drag_factor", "grade"},
    "%": {"dimensionless", "drag_factor", "grade"},
    "g": {"mass", "acceleration", "drag_factor"},
}


def test_spellings_are_unambiguous_across_dimensions():
    seen = {}
    for dim, table in units._EXACT.items():
        for key in table:
            seen.setdefault(key.lower(), set()).add(dim)
    assert {k: v for k, v in seen.items() if len(v) > 1} == SHARED


@pytest.mark.parametrize(
    "value,match",
    [
        ("3 furlong", "unit 'furlong' is not known, expected a length"),
        ("abc", "cannot read 'abc' as a length"),
        ("1.5 m m", "not known"),  # blanks separate symbols: never read as "mm"
        ("2 m s", "not known"),
        ("", "cannot read"),
        ("nan m", "cannot read"),
        (float("nan"), "finite"),
        (float("inf"), "finite"),
        (True, "expected a length as a number"),
        (None, "expected a length as a number"),
        ([1.0], "expected a length as a number"),
        ("1e999 m", "floating-point range"),
    ],
)
def test_refusals(value, match):
    with pytest.raises(ValueError, match=match):
        parse_quantity(value, "length", name="x")


def test_unknown_dimension():
    with pytest.raises(ValueError, match="unknown dimension 'volume'"):
        parse_quantity("1 l", "volume")


@pytest.mark.parametrize("dim", sorted(UNITS))
def test_format_quantity_round_trips(dim):
    rng = np.random.default_rng(0)
    for x in [0.0, -1.5, 1e-300, 123456.789, *rng.normal(size=5) * 10.0 ** rng.integers(-9, 9, 5)]:
        text = format_quantity(float(x), dim)
        assert parse_quantity(text, dim) == float(x)
        if SI_UNIT[dim]:
            assert text.endswith(" " + SI_UNIT[dim])


@pytest.mark.parametrize(
    "text,dim,si,unit,back",
    [
        ("45 mi/h", "speed", 20.1168, "mph", "45 mph"),
        ("45 mph", "speed", 20.1168, "mi/h", "45 mi/h"),
        ("30 mph", "speed", 13.4112, "km/h", "48.28032 km/h"),
        ("100 ft", "length", 30.48, "ft", "100 ft"),
        ("12 in", "length", 0.3048, "ft", "1 ft"),
        ("0.25 mi", "length", 402.336, "ft", "1320 ft"),
        ("0.7 g", "acceleration", 6.864655, "g", "0.7 g"),
        ("22 ft/s^2", "acceleration", 6.7056, "ft/s^2", "22 ft/s^2"),
        ("0.72 g", "drag_factor", 0.72, "%", "72 %"),
        ("72 %", "drag_factor", 0.72, "g", "0.72 g"),
        ("5 %", "grade", 0.05, "%", "5 %"),
    ],
)  # fmt: skip
def test_us_and_ratio_units_round_trip(text, dim, si, unit, back):
    """Text → SI (exact, from the definitions) → text in a chosen unit → the same SI."""
    x = parse_quantity(text, dim)
    assert x == si
    assert format_quantity(x, dim, unit) == back
    assert parse_quantity(back, dim) == x


def test_a_deceleration_in_g_is_refused_where_a_speed_is_expected():
    with pytest.raises(ValueError, match="'g' is a mass / acceleration / drag factor unit, "
                       "expected a speed"):  # fmt: skip
        parse_quantity("0.7 g", "speed", name="--v0")
    with pytest.raises(ValueError, match="expected a grade"):
        parse_quantity("3 deg", "grade", name="grade")


@pytest.mark.parametrize("dim", ["speed", "length", "acceleration", "mass", "torque"])
def test_format_in_a_unit_round_trips(dim):
    unit = units.display_unit(dim, "us")
    assert unit != SI_UNIT[dim]
    rng = np.random.default_rng(1)
    for x in [0.0, -1.5, 1e-9, 123456.789, *rng.normal(size=5) * 10.0 ** rng.integers(-6, 6, 5)]:
        text = format_quantity(float(x), dim, unit)
        assert text.endswith(" " + unit)
        assert parse_quantity(text, dim) == float(x)
    assert format_quantity(20.1168, "speed", "mph", digits=3) == "45 mph"
    assert units.convert(np.array([20.1168, 0.0]), "speed", "mph").tolist() == [45.0, 0.0]


def test_display_units():
    assert units.display_unit("speed", "us") == "mph"
    assert units.display_unit("length", "us") == "ft"
    assert units.display_unit("speed", "si") == "m/s"
    assert units.display_unit("time", "us") == "s"  # not listed: SI
    with pytest.raises(ValueError, match="units must be one of si, us"):
        units.display_unit("speed", "imperial")


@pytest.mark.parametrize(
    "name,want",
    [("FL", "FL"), ("LF", "FL"), ("RF", "FR"), ("fr", "FR"), ("LR", "RL"), ("RL", "RL"),
     ("RR", "RR"), (" rr ", "RR")],
)  # fmt: skip
def test_wheel_names_and_us_aliases(name, want):
    import twqd_jax as tj

    assert tj.wheel_name(name) == want
    assert tj.wheel_index(name) == tj.WHEELS.index(want)


def test_unknown_wheel_is_refused_naming_the_argument():
    import twqd_jax as tj

    with pytest.raises(ValueError, match="--wheels: unknown wheel 'XF'; use FL, FR, RL, RR"):
        tj.wheel_name("XF", "--wheels")
