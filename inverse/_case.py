"""Case files: one TOML file that holds a whole reconstruction case.

A reconstructionist keeps a case — the survey of the marks, the vehicle, the road, what is
known about the manoeuvre and the impact — and hands over a report another expert can
check and reproduce. :func:`load_case` reads and checks such a file before anything is
computed; :func:`reconstruct_case` runs :func:`inverse.reconstruct` on it and writes
``reconstruction.json``, ``fit.png`` and ``report.html`` (:mod:`inverse._report`).

Layout (every table and key optional except ``marks``; :data:`TEMPLATE` is the commented
form ``twqd case init`` writes)::

    title = "case 2024-117, A-road"   # free text, shown in the report
    marks = "marks.csv"               # the mark file (CSV wheel,s,deposit[,sigma])
    relative = false                  # deposit in an arbitrary linear unit
    out = "report"                    # output folder

    [vehicle]  file = "sedan.toml" (a parameter file, twqd params) and/or leaves, m = "1480 kg"
    [tire] [rubber]                   # leaves by field name, with units
    [road]     base = "dry_asphalt", friction = "persson", mu = 0.7 (constant law), leaves
    [fit]      unknowns = [...], starts = 8, seed = 0, dt = "5 ms", profile = true,
               profiles = { brake_torque_front = 8, brake_torque_rear = 8 }, smoothness = 1.0
    [known]    steering_wheel_angle = "-86 deg", ramp_time = "150 ms", mu_scale = 1,
               anti_lock = true
    [bounds]   v0 = ["5 m/s", "40 m/s"]
    [priors]   defaults = true, drag_factor = "0.72 ± 0.04", m = "1480 kg ± 40 kg", wear_b = "none"
    [end]      at = "rest" | "impact", impact_at = "31.5 m", impact_speed = "40 km/h ± 7 km/h"

Rules:

* Paths (``marks``, ``out``, ``vehicle.file``) are relative to the case file's folder, so
  a case folder can be moved or handed over whole.
* Values carry units (:func:`twqd_jax.parse_quantity`); a bare number is SI. A prior is
  ``"MEAN ± SD"`` (``+-`` and ``+/-`` too) with the unit on both sides, or on neither for a
  dimensionless quantity; ``"none"`` drops a default prior.
* ``fit.profiles`` (input name = knot count, 2–32 each, names ``brake_torque_front``,
  ``brake_torque_rear``, ``steering_wheel_angle``) also fits those input histories on
  knots after the constant fit (docs/model.md §8.17), checked by
  :func:`inverse._histories.check_profiles`; ``fit.smoothness`` is the weight λ ≥ 0 of
  their smoothness prior (dimensionless; absent: chosen by GCV) and needs ``profiles``.
  ``known.anti_lock = true`` says the vehicle braked with anti-lock brakes (§4.11; the
  torques are then the demanded ones).
* Inline leaves override those of ``vehicle.file``; ``wheelbase``/``front_load_share``
  are taken only in the parameter file (they are resolved there into ``a`` and ``b``).
* Every problem is reported at once, each as ``FILE, line N: KEY ...: what was found;
  what is allowed``, in a :class:`CaseError` (a ``ValueError``). The mark file is read
  and checked, and the output folder is checked for writing, here — before any
  computation.
"""

from __future__ import annotations

import dataclasses
import os
import re
import tempfile
import tomllib
from pathlib import Path

import twqd_jax as tj

from ._observations import DEFAULT_DT, load_marks
from ._priors import DEFAULT_PRIORS, DRAG_FACTOR, FRICTION_SCALE, IMPACT_SPEED, NORMAL, \
    param_group, valid_range
from ._problem import DEFAULT_BOUNDS, DEFAULT_UNKNOWNS, UNKNOWN_NAMES

DEFAULT_OUT = "report"  # output folder of a case, relative to the case file
GROUP_TABLES = tuple(tj.PARAM_INFO)  # vehicle, tire, road, rubber
DERIVED = ("wheelbase", "front_load_share")  # parameter-file-only derived inputs
TOP_KEYS = ("title", "marks", "relative", "out", "fit", "known", "bounds", "priors", "end",
            *GROUP_TABLES)  # fmt: skip
FIT_KEYS = ("unknowns", "starts", "seed", "dt", "profile", "profiles", "smoothness")
ANTI_LOCK = "anti_lock"  # the manoeuvre's static ABS switch, a [known] key (true/false)
END_KEYS = ("at", "impact_at", "impact_speed")
_PM = re.compile(r"\s*(?:±|\+/-|\+-)\s*")
_HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(?:#.*)?$")


class CaseError(ValueError):
    """A case file that cannot be used; ``problems`` lists ``(key, line, message)``."""

    def __init__(self, path, problems):
        self.path = str(path)
        self.problems = sorted(problems, key=lambda p: (p[1] is None, p[1] or 0))
        super().__init__("\n".join(_where(path, ln) + msg for _, ln, msg in self.problems))


def _where(path, line) -> str:
    return f"{path}, line {line}: " if line else f"{path}: "


def key_line(text: str, dotted: str) -> int | None:
    """Line (1-based) of the key ``dotted`` (``"priors.m"``, ``"marks"``) in the TOML
    ``text`` by a light scan: the key's assignment inside its table, else the table's
    header, else None."""
    parts = dotted.split(".")
    table, key = ".".join(parts[:-1]), parts[-1]
    current, header = "", None
    assign = re.compile(r"""^\s*["']?""" + re.escape(key) + r"""["']?\s*=""")
    for i, line in enumerate(text.splitlines(), start=1):
        m = _HEADER.match(line)
        if m:
            current = m.group(1).replace('"', "").replace("'", "").replace(" ", "")
            if current == table and header is None:
                header = i
            if current == dotted:  # the key is itself a table
                return i
            continue
        if current == table and assign.match(line):
            return i
    return header


@dataclasses.dataclass(frozen=True)
class Case:
    """A checked case file (:func:`load_case`); every value SI.

    Attributes:
        path: the case file.  text: its text (the report hashes the file itself).
        title: free text.  marks_path: the mark file.  observation: its readings.
        relative: relative mode.  out: the output folder.
        params: :class:`twqd_jax.Params` (the vehicle file and inline values over the
            road preset).  vehicle_file: the parameter file, or None.
        base, friction: road preset and friction law.  inline: the inline leaves given
            (name → SI value).
        unknowns, known, bounds: as :func:`inverse.reconstruct` takes them.
        priors: name → (mean, sd) SI, or None (a default dropped).  prior_text: name →
            the text given.  default_priors: whether the documented defaults apply.
        end, impact_at, impact_speed: where the marks end (``impact_speed`` a
            (mean, sd) prior [m/s] or None).
        n_starts, seed, dt, profile: fit settings.
        profiles: input name → knot count of the histories to fit (empty: none).
        smoothness: their smoothness weight λ (dimensionless), or None (GCV).
    """

    path: Path
    text: str
    title: str
    marks_path: Path
    observation: object
    relative: bool
    out: Path
    params: object
    vehicle_file: Path | None
    base: str
    friction: str
    inline: dict
    unknowns: tuple
    known: dict
    bounds: dict
    priors: dict
    prior_text: dict
    default_priors: bool
    end: str
    impact_at: float | None
    impact_speed: tuple | None
    n_starts: int
    seed: int
    dt: float
    profile: bool
    profiles: dict = dataclasses.field(default_factory=dict)
    smoothness: float | None = None

    @property
    def drag_factor(self):
        """The measured drag factor (mean, sd), or None."""
        return self.priors.get(DRAG_FACTOR)

    def reconstruct_kwargs(self) -> dict:
        """Keywords of :func:`inverse.reconstruct` for this case."""
        kw = dict(unknowns=self.unknowns, known=dict(self.known), bounds=dict(self.bounds),
                  relative=self.relative, n_starts=self.n_starts, seed=self.seed, dt=self.dt,
                  priors=dict(self.priors), default_priors=self.default_priors,
                  end=self.end, profile=self.profile)  # fmt: skip
        if self.profiles:
            kw["profiles"] = dict(self.profiles)
            if self.smoothness is not None:
                kw["smoothness"] = self.smoothness
        if self.end == "impact":
            if self.impact_at is not None:
                kw["impact_at"] = self.impact_at
            if self.impact_speed is not None:
                kw["impact_speed"] = self.impact_speed
        return kw

    def inputs(self) -> list:
        """``(role, path)`` of every input file: the case, the marks, the vehicle file."""
        out = [("case", self.path), ("marks", self.marks_path)]
        if self.vehicle_file is not None:
            out.append(("vehicle", self.vehicle_file))
        return out

    def settings(self) -> dict:
        """The case as given, SI (the report's record of it)."""
        return dict(
            title=self.title, relative=self.relative, base=self.base, friction=self.friction,
            vehicle_file=None if self.vehicle_file is None else str(self.vehicle_file),
            inline_parameters=dict(self.inline), unknowns=list(self.unknowns),
            known=dict(self.known), bounds={k: list(v) for k, v in self.bounds.items()},
            priors={k: (None if v is None else list(v)) for k, v in self.priors.items()},
            prior_text=dict(self.prior_text), default_priors=self.default_priors,
            end=self.end, impact_at=self.impact_at,
            impact_speed=None if self.impact_speed is None else list(self.impact_speed),
            starts=self.n_starts, seed=self.seed, dt=self.dt, profile=self.profile,
            profiles=dict(self.profiles), smoothness=self.smoothness,
        )  # fmt: skip


def check_out_dir(out) -> Path:
    """Create the output folder ``out`` if needed and check that a file can be written
    there; ``ValueError`` naming it otherwise. Nothing is left behind."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".twqd-write-test-"):
            pass
    except OSError as exc:
        raise ValueError(f"output folder {out}: cannot write there "
                         f"({exc.strerror or exc})") from None  # fmt: skip
    return out


def check_readable(path, what) -> Path:
    """``path`` if it is a readable file, else ``ValueError`` naming ``what``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} {path}: " + ("is a folder" if path.is_dir() else "no such file"))
    try:
        with open(path, "rb"):
            pass
    except OSError as exc:
        raise ValueError(f"{what} {path}: cannot read it ({exc.strerror or exc})") from None
    return path


def dimension_of(name: str) -> str:
    """Dimension of a quantity a case names: a manoeuvre field, a parameter leaf,
    ``mu_scale``/``drag_factor`` (dimensionless) or ``impact_speed``."""
    if name in tj.MANEUVER_TABLE:
        return tj.MANEUVER_TABLE[name].dimension
    if name in (FRICTION_SCALE, DRAG_FACTOR):
        return "dimensionless"
    if name == IMPACT_SPEED:
        return "speed"
    return tj.PARAM_INFO[param_group(name)][name].dimension


def _number(text, dim, key) -> float:
    """A finite SI value of a TOML value: a number, or a quantity string."""
    if isinstance(text, bool):
        raise ValueError(f"{key} = {text!r}: expected a number, not true/false")
    return float(tj.parse_quantity(text, dim, name=key))


def _has_unit(text: str) -> bool:
    try:
        float(text)
        return False
    except ValueError:
        return True


def parse_mean_sd(text, dim, key) -> tuple[float, float]:
    """``"1480 kg ± 40 kg"`` → (1480.0, 40.0) in SI; ``"0.72 ± 0.04"`` for a dimensionless
    value. The unit is required on both sides or on neither (a bare number is SI), so
    ``"72 ± 5 km/h"`` is refused rather than read as 72 m/s."""
    form = "'MEAN ± SD' (e.g. '1480 kg ± 40 kg', '0.72 ± 0.04') or 'none'"
    if isinstance(text, list) and len(text) == 2:
        text = f"{text[0]} ± {text[1]}"
    if not isinstance(text, str):
        raise ValueError(f"{key} = {text!r}: expected {form}")
    parts = _PM.split(text.strip())
    if len(parts) != 2 or not all(parts):
        raise ValueError(f"{key} = {text!r}: expected {form}")
    if dim != "dimensionless" and _has_unit(parts[0]) != _has_unit(parts[1]):
        raise ValueError(f"{key} = {text!r}: give the unit on both sides of ± "
                         f"(e.g. '{parts[0].split()[0]} UNIT ± {parts[1].split()[0]} UNIT'), "
                         "or on neither for SI")  # fmt: skip
    mean, sd = (_number(p, dim, key) for p in parts)
    if not sd > 0:
        raise ValueError(f"{key} = {text!r}: the standard deviation must be > 0")
    return mean, sd


class _Reader:
    """Collects (key, line, message) problems while reading one case file."""

    def __init__(self, path, text):
        self.path, self.text, self.problems = path, text, []

    def fail(self, key, message, *, at=None):
        """Record ``message`` against ``key``, on the line of ``at`` (a more precise
        dotted key, e.g. an entry of an inline table) where that is found."""
        line = key_line(self.text, at) if at else None
        self.problems.append((key, line or key_line(self.text, key), message))

    def table(self, raw, key) -> dict:
        value = raw.get(key, {})
        if not isinstance(value, dict):
            self.fail(key, f"{key} must be a table ([{key}]), got {value!r}")
            return {}
        return value

    def unknown_keys(self, table: dict, prefix: str, allowed) -> None:
        for k in table:
            if k not in allowed:
                where = f"[{prefix}]" if prefix else "the top level"
                self.fail(f"{prefix}.{k}" if prefix else k,
                          f"{prefix + '.' if prefix else ''}{k}: unknown key in {where}; "
                          f"allowed: {', '.join(allowed)}")  # fmt: skip

    def value(self, key, fn, *args):
        """``fn(*args)``, or None with its ValueError recorded against ``key``."""
        try:
            return fn(*args)
        except ValueError as exc:
            self.fail(key, str(exc))
            return None


def _kind(value, kind, key):
    names = {bool: "true or false", str: "text", int: "an integer"}
    if kind is int and isinstance(value, bool) or not isinstance(value, kind):
        raise ValueError(f"{key} = {value!r}: expected {names[kind]}")
    return value


def _choice(value, choices, key):
    if value not in choices:
        raise ValueError(f"{key} = {value!r}: allowed: {', '.join(map(repr, choices))}")
    return value


def _in_range(x, lo, hi, key, unit):
    if not lo <= x <= hi:
        raise ValueError(f"{key} = {x:g} {unit}: outside the allowed range [{lo:g}, {hi:g}] {unit}")
    return x


def _leaf(value, group, name, key):
    info = tj.PARAM_INFO[group][name]
    x = float(_number(value, info.dimension, key))
    if not info.contains(x):
        raise ValueError(f"{key} = {value!r}: must be {info.interval_text()}")
    return x


def _file_choice(path: Path, key: str):
    """The ``base``/``friction`` a parameter file names itself (None where it does not)."""
    import json

    try:
        data = path.read_bytes()
        raw = json.loads(data) if path.suffix.lower() == ".json" else tomllib.loads(data.decode())
    except (OSError, ValueError, UnicodeDecodeError):
        return None  # twqd_jax.load_case reports it
    return raw.get(key) if isinstance(raw, dict) else None


def _read_params(rd: _Reader, raw, folder: Path):
    """(params, vehicle_file, base, friction, inline) of the parameter tables."""
    tables = {g: rd.table(raw, g) for g in GROUP_TABLES}
    vehicle_file = None
    if "file" in tables["vehicle"]:
        f = rd.value("vehicle.file", _kind, tables["vehicle"]["file"], str, "vehicle.file")
        if f is not None:
            vehicle_file = rd.value("vehicle.file", check_readable, folder / f,
                                    "vehicle.file: parameter file")  # fmt: skip
    road = tables["road"]
    base = friction = None
    if "base" in road:
        base = rd.value("road.base", _choice, road["base"], tj.ROADS, "road.base")
    if "friction" in road:
        friction = rd.value("road.friction", _choice, road["friction"], tj.MODELS, "road.friction")
    inline, mu = {}, None
    for group, table in tables.items():
        extra = {"vehicle": ("file",), "road": ("base", "friction", "mu")}.get(group, ())
        for k, v in table.items():
            key = f"{group}.{k}"
            if k in extra:
                continue
            if group == "vehicle" and k in DERIVED:
                rd.fail(key, f"{key}: a derived input, taken only in the vehicle's parameter "
                        "file (vehicle.file); inline, give a and b")  # fmt: skip
            elif k not in tj.PARAM_INFO[group]:
                rd.fail(key, f"{key}: unknown key in [{group}]; allowed: "
                        + ", ".join(list(extra) + list(tj.PARAM_INFO[group])))  # fmt: skip
            else:
                x = rd.value(key, _leaf, v, group, k, key)
                if x is not None:
                    inline[k] = x
    if "mu" in road:
        mu = rd.value("road.mu", _number, road["mu"], "dimensionless", "road.mu")
        if friction != "constant" and not (vehicle_file and _file_choice(vehicle_file, "friction")
                                           == "constant"):  # fmt: skip
            rd.fail("road.mu", "road.mu: the friction coefficient of the constant law; "
                    "needs road.friction = 'constant'")  # fmt: skip
    if vehicle_file is not None:
        for name, given in (("base", base), ("friction", friction)):
            own = _file_choice(vehicle_file, name)
            if given is not None and own is not None and own != given:
                rd.fail(f"road.{name}", f"road.{name} = {given!r}, but the vehicle file "
                        f"{vehicle_file} sets {name} = {own!r}: give it in one place")  # fmt: skip
    if rd.problems:
        return None, vehicle_file, base, friction, inline
    options = dict(inline)
    if mu is not None:
        options["mu"] = mu
    try:
        if vehicle_file is not None:
            params, _ = tj.load_case(vehicle_file, road=base or "dry_asphalt",
                                     friction=friction or "persson", **options)  # fmt: skip
        else:
            params = tj.default_params(base or "dry_asphalt", friction or "persson", **options)
    except ValueError as exc:
        rd.fail("vehicle.file" if vehicle_file else "vehicle", f"the parameters: {exc}")
        return None, vehicle_file, base, friction, inline
    return params, vehicle_file, params_base(base, vehicle_file), params.road.model, inline


def params_base(base, vehicle_file) -> str:
    """The road preset the parameters were merged over."""
    if vehicle_file is not None:
        own = _file_choice(vehicle_file, "base")
        if own is not None:
            return own
    return base or "dry_asphalt"


def _read_fit(rd: _Reader, raw):
    fit = rd.table(raw, "fit")
    rd.unknown_keys(fit, "fit", FIT_KEYS)
    unknowns = tuple(DEFAULT_UNKNOWNS)
    if "unknowns" in fit:
        u = fit["unknowns"]
        if not (isinstance(u, list) and u and all(isinstance(x, str) for x in u)):
            rd.fail("fit.unknowns", f"fit.unknowns = {u!r}: expected a list of names; "
                    f"allowed: {', '.join(UNKNOWN_NAMES)}")  # fmt: skip
        else:
            bad = [x for x in u if x not in UNKNOWN_NAMES]
            if bad:
                rd.fail("fit.unknowns", f"fit.unknowns: unknown name {bad[0]!r}; allowed: "
                        f"{', '.join(UNKNOWN_NAMES)}")  # fmt: skip
            else:
                unknowns = tuple(dict.fromkeys(u))
    starts = rd.value("fit.starts", _kind, fit.get("starts", 8), int, "fit.starts")
    if starts is not None and not 1 <= starts <= 64:
        rd.fail("fit.starts", f"fit.starts = {starts}: allowed: an integer in 1..64")
    seed = rd.value("fit.seed", _kind, fit.get("seed", 0), int, "fit.seed")
    if seed is not None and seed < 0:
        rd.fail("fit.seed", f"fit.seed = {seed}: allowed: an integer >= 0")
    dt = DEFAULT_DT
    if "dt" in fit:
        dt = rd.value("fit.dt", _number, fit["dt"], "time", "fit.dt")
        if dt is not None and not 1e-5 <= dt <= 0.02:
            rd.fail("fit.dt", f"fit.dt = {fit['dt']!r}: allowed: 0.01 ms to 20 ms")
    profile = rd.value("fit.profile", _kind, fit.get("profile", True), bool, "fit.profile")
    profiles, smoothness = _read_profiles(rd, fit)
    return unknowns, starts, seed, dt, profile, profiles, smoothness


def _histories_message(exc, key) -> str:
    """A message of :func:`inverse._histories.check_profiles` named by the case key
    (``profiles[...]`` → ``fit.profiles[...]``)."""
    msg = str(exc)
    name = key.split(".")[-1]
    return "fit." + msg if msg.startswith(name) else f"{key}: {msg}"


def _read_profiles(rd: _Reader, fit):
    """(profiles, smoothness) of ``[fit]``, each entry checked by
    :func:`inverse._histories.check_profiles` (every bad entry reported)."""
    from ._histories import KNOTS_MAX, KNOTS_MIN, PROFILE_NAMES, check_profiles, check_smoothness

    key, example = "fit.profiles", "{ brake_torque_front = 8, brake_torque_rear = 8 }"
    profiles = {}
    given = fit.get("profiles")
    if "profiles" in fit and not (isinstance(given, dict) and given):
        rd.fail(key, f"{key} = {given!r}: expected a table of input name = knot count "
                f"({KNOTS_MIN}..{KNOTS_MAX}), e.g. profiles = {example}; names: "
                f"{', '.join(PROFILE_NAMES)}")  # fmt: skip
    elif given:
        ok = True
        for name, k in given.items():
            try:
                profiles.update(check_profiles({name: k}))
            except ValueError as exc:
                ok = False
                rd.fail(key, _histories_message(exc, key), at=f"{key}.{name}")
        if not ok:
            profiles = {}
    smoothness = None
    if "smoothness" in fit:
        skey = "fit.smoothness"
        s = rd.value(skey, _number, fit["smoothness"], "dimensionless", skey)
        if s is not None:
            try:  # the same rule as reconstruct's
                smoothness = check_smoothness(s)
            except ValueError as exc:
                rd.fail(skey, _histories_message(exc, skey))
        if "profiles" not in fit:
            rd.fail(skey, f"{skey}: the weight of the history fit's smoothness prior; needs "
                    f"fit.profiles (e.g. profiles = {example})")  # fmt: skip
    return profiles, smoothness


def _read_known_bounds(rd: _Reader, raw, unknowns):
    known, bounds = {}, {}
    for k, v in rd.table(raw, "known").items():
        key = f"known.{k}"
        if k == ANTI_LOCK:
            if rd.value(key, _kind, v, bool, key) is not None:
                known[k] = v
        elif k not in UNKNOWN_NAMES:
            rd.fail(key, f"{key}: unknown name; allowed: {', '.join(UNKNOWN_NAMES)}, "
                    f"{ANTI_LOCK}")
        elif k in unknowns:
            rd.fail(key, f"{key}: {k} is also in fit.unknowns; give it in one place")
        else:
            x = rd.value(key, _number, v, dimension_of(k), key)
            if x is not None:
                lo, hi = DEFAULT_BOUNDS[k]
                if rd.value(key, _in_range, x, lo, hi, key, _unit(k)) is not None:
                    known[k] = x
    for k, v in rd.table(raw, "bounds").items():
        key = f"bounds.{k}"
        if k not in unknowns:
            rd.fail(key, f"{key}: bounds are for the unknowns; allowed: {', '.join(unknowns)}")
            continue
        if not (isinstance(v, list) and len(v) == 2):
            rd.fail(key, f"{key} = {v!r}: expected [LOW, HIGH], e.g. ['5 m/s', '40 m/s']")
            continue
        lo_hi = [rd.value(key, _number, x, dimension_of(k), key) for x in v]
        if None in lo_hi:
            continue
        lo, hi = lo_hi
        dlo, dhi = DEFAULT_BOUNDS[k]
        if not dlo <= lo < hi <= dhi:
            rd.fail(key, f"{key} = {v!r}: need LOW < HIGH within [{dlo:g}, {dhi:g}] {_unit(k)}")
        else:
            bounds[k] = (lo, hi)
    return known, bounds


def _unit(name) -> str:
    from ._priors import unit_of

    return unit_of(name)


def _prior_name_ok(name) -> bool:
    return (name in tj.MANEUVER_TABLE or name in (FRICTION_SCALE, DRAG_FACTOR, IMPACT_SPEED)
            or param_group(name) is not None)  # fmt: skip


def _check_prior(name, mean, key, text):
    """The value checks of :func:`inverse._priors.resolve_priors` that need no fit."""
    if name == DRAG_FACTOR:
        if not 0 < mean <= 2:
            raise ValueError(f"{key} = {text!r}: a drag factor must be in (0, 2]")
        return True
    lo, hi = valid_range(name)
    if name not in NORMAL and mean <= 0:
        raise ValueError(f"{key} = {text!r}: a positive quantity needs a mean > 0")
    if not lo <= mean <= hi:
        raise ValueError(f"{key} = {text!r}: the mean {mean:g} {_unit(name)} is outside the "
                         f"allowed range [{lo:g}, {hi:g}] {_unit(name)}")  # fmt: skip
    return True


def _read_priors(rd: _Reader, raw, known, relative):
    table = rd.table(raw, "priors")
    defaults = rd.value("priors.defaults", _kind, table.get("defaults", True), bool,
                        "priors.defaults")  # fmt: skip
    priors, text = {}, {}
    for name, v in table.items():
        key = f"priors.{name}"
        if name == "defaults":
            continue
        if not _prior_name_ok(name) or name == IMPACT_SPEED:
            hint = " (the impact speed goes in [end] impact_speed)" if name == IMPACT_SPEED else ""
            rd.fail(key, f"{key}: unknown name{hint}; allowed: a parameter leaf (m, a, "
                    "wear_a, wear_b, cx_coef, ...), mu_scale, drag_factor or a manoeuvre "
                    "field that is not an unknown")  # fmt: skip
            continue
        if isinstance(v, str) and v.strip().lower() == "none":
            if name not in DEFAULT_PRIORS and name != DRAG_FACTOR:
                rd.fail(key, f"{key} = 'none': drops a default prior; the defaults are "
                        f"{', '.join(DEFAULT_PRIORS)}")  # fmt: skip
                continue
            priors[name], text[name] = None, v
            continue
        if name in known:
            rd.fail(key, f"{key}: {name} is also in [known]; give it in one place")
            continue
        pair = rd.value(key, parse_mean_sd, v, dimension_of(name), key)
        if pair is None or rd.value(key, _check_prior, name, pair[0], key, v) is None:
            continue
        if relative and name == "wear_a":
            rd.fail(key, f"{key}: with relative = true the wear level is absorbed by the "
                    "intensity scale; drop this prior")  # fmt: skip
            continue
        priors[name], text[name] = pair, v
    if DRAG_FACTOR in priors and priors.get(FRICTION_SCALE) is not None \
            and priors[DRAG_FACTOR] is not None:  # fmt: skip
        rd.fail("priors.drag_factor", "priors.drag_factor and priors.mu_scale both set the "
                "road's friction scale; give one")  # fmt: skip
    return priors, text, defaults


def _read_end(rd: _Reader, raw):
    end = rd.table(raw, "end")
    rd.unknown_keys(end, "end", END_KEYS)
    at = rd.value("end.at", _choice, end.get("at", "rest"), ("rest", "impact"), "end.at")
    impact_at = impact_speed = None
    if at != "impact":
        for k in ("impact_at", "impact_speed"):
            if k in end:
                rd.fail(f"end.{k}", f"end.{k}: needs end.at = 'impact' (found {at!r})")
        return at or "rest", None, None
    if "impact_at" in end:
        impact_at = rd.value("end.impact_at", _number, end["impact_at"], "length", "end.impact_at")
        if impact_at is not None and not impact_at > 0:
            rd.fail("end.impact_at", f"end.impact_at = {end['impact_at']!r}: must be > 0 m")
    if "impact_speed" in end:
        impact_speed = rd.value("end.impact_speed", parse_mean_sd, end["impact_speed"], "speed",
                                "end.impact_speed")  # fmt: skip
        if impact_speed is not None and not 0 <= impact_speed[0] <= 70:
            rd.fail("end.impact_speed", f"end.impact_speed = {end['impact_speed']!r}: the "
                    "mean must be in [0, 70] m/s")  # fmt: skip
    return at, impact_at, impact_speed


def load_case(path, *, check_out: bool = True) -> Case:
    """Read and check a case file (layout in :mod:`inverse._case`).

    Args:
        path: the ``.toml`` case file.
        check_out: create the output folder and check that it is writable.

    Returns:
        :class:`Case`, SI values, its mark file read (:func:`inverse.load_marks`). Switch
        JAX to float64 first (``jax.config.update("jax_enable_x64", True)``), as for
        :func:`inverse.reconstruct`: the parameters are built in JAX's default float.

    Raises:
        CaseError: (a ``ValueError``) listing every problem as ``FILE, line N: KEY ...``
            — a TOML syntax error (with tomllib's line and column), a missing ``marks``,
            an unknown key, a wrong type, unit or value range, a missing or bad mark or
            vehicle file, an output folder that cannot be written.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"cannot read case file {path}: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
        raw = tomllib.loads(text)
    except UnicodeDecodeError as exc:
        raise CaseError(path, [(None, None, f"not UTF-8 text ({exc.reason})")]) from None
    except tomllib.TOMLDecodeError as exc:
        line = re.search(r"line (\d+)", str(exc))
        raise CaseError(path, [(None, int(line.group(1)) if line else None,
                                f"not valid TOML: {exc}")]) from None  # fmt: skip
    rd = _Reader(path, text)
    folder = path.parent
    rd.unknown_keys(raw, "", TOP_KEYS)
    title = rd.value("title", _kind, raw.get("title", ""), str, "title") or ""
    relative = rd.value("relative", _kind, raw.get("relative", False), bool, "relative")
    marks_path = obs = None
    if "marks" not in raw:
        rd.fail("marks", "marks: missing; the mark file (CSV wheel,s,deposit[,sigma]) is "
                "required, e.g. marks = \"marks.csv\" (relative to the case file)")  # fmt: skip
    else:
        name = rd.value("marks", _kind, raw["marks"], str, "marks")
        if name is not None:
            marks_path = rd.value("marks", check_readable, folder / name, "marks: mark file")
        if marks_path is not None:
            obs = rd.value("marks", load_marks, marks_path)
    out_name = rd.value("out", _kind, raw.get("out", DEFAULT_OUT), str, "out") or DEFAULT_OUT
    out = folder / out_name
    params, vehicle_file, base, friction, inline = _read_params(rd, raw, folder)
    unknowns, starts, seed, dt, profile, profiles, smoothness = _read_fit(rd, raw)
    known, bounds = _read_known_bounds(rd, raw, unknowns)
    priors, prior_text, defaults = _read_priors(rd, raw, known, bool(relative))
    end, impact_at, impact_speed = _read_end(rd, raw)
    if check_out and not rd.problems:
        rd.value("out", check_out_dir, out)
    if rd.problems:
        raise CaseError(path, rd.problems)
    return Case(
        path=path, text=text, title=title, marks_path=marks_path, observation=obs,
        relative=bool(relative), out=out, params=params, vehicle_file=vehicle_file,
        base=base, friction=friction, inline=inline, unknowns=unknowns, known=known,
        bounds=bounds, priors=priors, prior_text=prior_text, default_priors=bool(defaults),
        end=end, impact_at=impact_at, impact_speed=impact_speed, n_starts=starts, seed=seed,
        dt=dt, profile=bool(profile), profiles=profiles, smoothness=smoothness,
    )  # fmt: skip


def reconstruct_case(case, *, out=None, progress=None, plot=True, command=None,
                     **overrides):  # fmt: skip
    """Reconstruct a case and write its report.

    Args:
        case: a :class:`Case` or the path of a case file (:func:`load_case`).
        out: output folder (default: the case's ``out``), checked before the fit.
        progress: callable taking one string per stage.
        plot: draw ``fit.png`` (and embed it in ``report.html``).
        command: the command line that reproduces the run (default
            ``twqd reconstruct CASE``).
        **overrides: keywords of :func:`inverse.reconstruct` over the case's
            (``n_starts=2, profile=False`` for a quick look).

    Returns:
        :class:`~inverse.Reconstruction`; ``reconstruction.json``, ``report.html`` and
        (with ``plot``) ``fit.png`` are in the output folder (:func:`inverse.write_report`).
    """
    import warnings

    from ._reconstruct import reconstruct
    from ._report import write_report

    if not isinstance(case, Case):
        case = load_case(case, check_out=out is None)
    out = check_out_dir(case.out if out is None else out)
    kwargs = {**case.reconstruct_kwargs(), **overrides}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = reconstruct(case.observation, case.params, progress=progress, **kwargs)
    if command is None:
        command = _command(case, out, overrides)
    write_report(rec, out, inputs=case.inputs(), command=command, case=case.settings(),
                 drag_factor=case.drag_factor, plot=plot,
                 python_warnings=[str(w.message) for w in caught])  # fmt: skip
    return rec


def _command(case, out, overrides) -> str:
    """The ``twqd reconstruct`` command equivalent to :func:`reconstruct_case`'s call;
    overrides with no command-line form are named after a ``#``."""
    import shlex

    words = ["twqd", "reconstruct", os.fspath(case.path)]
    if Path(out) != case.out:
        words.append(f"--out={os.fspath(out)}")
    rest = dict(overrides)
    if "n_starts" in rest:
        words.append(f"--starts={rest.pop('n_starts')}")
    if "seed" in rest:
        words.append(f"--seed={rest.pop('seed')}")
    if rest.get("profile") is False:
        rest.pop("profile")
        words.append("--no-profile")
    text = shlex.join(words)
    if rest:
        text += "  # and, in Python, reconstruct_case(..., " + ", ".join(
            f"{k}={v!r}" for k, v in rest.items()) + ")"
    return text


TEMPLATE = '''\
# Reconstruction case: read by `twqd reconstruct THIS_FILE.toml` (or inverse.load_case).
# Paths are relative to this file's folder. Values carry units ("1480 kg", "72 km/h",
# "-86 deg", "150 ms"); a bare number is SI. Priors are "MEAN ± SD" with the unit on both
# sides ("1480 kg ± 40 kg"), "none" drops a default prior. The model and its assumptions:
# docs/model.md. Delete what you do not know: the defaults are stated in the report.

title = "case title: who, where, when"
marks = "marks.csv"           # the survey: CSV wheel,s,deposit[,sigma] (s metres from the
                              # braking onset along each wheel's mark, deposit kg/m; rows
                              # past the visible end of a mark with deposit 0)
relative = false              # true: deposit is intensity in an arbitrary linear unit
out = "report"                # output folder: reconstruction.json, fit.png, report.html

[vehicle]
# file = "vehicle.toml"       # a parameter file (`twqd params > vehicle.toml`), or the
                              # leaves inline; inline values override the file's
m = "1500 kg"                 # total mass incl. occupants and load
# a = "1.30 m"                # CG to front axle (with b; wheelbase in a parameter file)
# b = "1.30 m"

[road]
base = "dry_asphalt"          # road preset: dry_asphalt, wet_asphalt, polished_asphalt
friction = "persson"          # friction law: persson, savkoor, constant (then mu = 0.7)
# mu_scale = 1.0              # the road's friction scale, if known exactly

[fit]
unknowns = ["v0", "brake_torque_front", "brake_torque_rear"]
                              # also: steering_wheel_angle, ramp_time, mu_scale
starts = 8                    # starts of the multi-start fit
seed = 0
# dt = "5 ms"                 # RK4 step
profile = true                # v0's interval from its profile likelihood (slower, honest)
# profiles = { brake_torque_front = 8, brake_torque_rear = 8 }
                              # also fit these inputs' histories on K knots (2-32) over the
                              # braking time (docs/model.md 8.17); also steering_wheel_angle
# smoothness = 1.0            # their smoothness weight (dimensionless, >= 0; default: GCV)

[known]                       # manoeuvre values known from the scene
steering_wheel_angle = "0 deg"
# ramp_time = "150 ms"        # brake build-up time, if measured (else a prior)
# anti_lock = true            # braked with anti-lock brakes (the torques: the demanded ones)

[bounds]                      # optional search ranges of the unknowns
# v0 = ["5 m/s", "45 m/s"]

[priors]                      # uncertain inputs (docs/model.md §8.12)
defaults = true               # the documented defaults: road friction 10%, mass 5%, wear
                              # law, CG, slip stiffness, pedal ramp
# drag_factor = "0.72 ± 0.04" # measured full-slide drag factor (test skid, drag sled)
# m = "1500 kg ± 40 kg"       # weighed vehicle
# wear_b = "none"             # drop a default prior

[end]                         # where the marks end (docs/model.md §8.13)
at = "rest"                   # "rest": the vehicle stopped at the end of its marks;
                              # "impact": it hit something still moving
# impact_at = "31.5 m"        # impact point along the path from the braking onset
                              # (default: the end of the longest mark)
# impact_speed = "40 km/h ± 7 km/h"   # from a momentum or crush analysis
'''
"""The commented case file ``twqd case init`` writes."""

TEMPLATE_MARKS = "wheel,s,deposit\n"
"""Header of the empty mark file ``twqd case init`` writes beside the template."""


__all__ = ["Case", "CaseError", "TEMPLATE", "check_out_dir", "key_line", "load_case",
           "parse_mean_sd", "reconstruct_case"]  # fmt: skip
