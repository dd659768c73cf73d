"""Manoeuvre inputs and the one table that describes them (docs/model.md §7.1).

:data:`MANEUVER_TABLE` is the single source of every manoeuvre field's name, unit,
dimension (for unit parsing), allowed range, command-line option, reference value and
description. Validation (:func:`check_maneuver`), parameter files, sensitivities, the
reconstruction's unknowns and bounds and every command line read it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from ._inputs import PROFILE_FIELDS, Profile, check_profile
from ._pytree import field_names, pytree_dataclass


@pytree_dataclass(meta=("anti_lock",))
class Maneuver:
    """Inputs of one braking / steering manoeuvre, applied at t = 0.

    Attributes:
        v0: initial speed [m/s].
        steering_wheel_angle: steering-wheel angle [rad]; road-wheel angle = this / i_s.
            Negative is a right turn (ISO 8855).
        brake_torque_front, brake_torque_rear: brake torque the driver demands on each
            front / rear wheel [N m].
        ramp_time: duration of the smooth input ramp [s]; 0 applies a step.
        anti_lock: static bool (part of the compiled structure, not a leaf): an anti-lock
            controller per wheel limits the applied brake torque to keep the wheel's slip
            in its band (docs/model.md §4.11); False (default) applies the demand.

    The steering-wheel angle and the two brake torques are each a constant, held after
    the ramp, or a :class:`~twqd_jax.Profile` (a piecewise-linear history [s; the field's
    unit], docs/model.md §4.10); the ramp multiplies either. Every leaf may be batched
    (leading axis) for ``vmap``/sweeps. Ranges: :data:`MANEUVER_TABLE`.
    """

    v0: jax.Array
    steering_wheel_angle: jax.Array
    brake_torque_front: jax.Array
    brake_torque_rear: jax.Array
    ramp_time: jax.Array = 0.15
    anti_lock: bool = False


class FieldInfo(NamedTuple):
    """One manoeuvre field.

    Attributes:
        unit: SI unit of the value (``"m/s"``, ``"rad"``, ``"N m"``, ``"s"``).
        dimension: dimension for unit parsing (a key of ``twqd_jax._units.UNITS``).
        lo, hi: allowed range [unit]; ``closed_lo``: whether ``lo`` itself is allowed
            (``hi`` always is).
        fit_lo, fit_hi: physical range of the field as a reconstruction unknown [unit].
        reference: value of the paper's reference case (the default of the CLIs and of
            designs that do not vary the field) [unit].
        option: command-line option (``--v0``).
        description: one line of text.
    """

    unit: str
    dimension: str
    lo: float
    hi: float
    closed_lo: bool
    fit_lo: float
    fit_hi: float
    reference: float
    option: str
    description: str

    def range_text(self) -> str:
        """The allowed range as text, e.g. ``(0, 100] m/s``."""
        return f"{'[' if self.closed_lo else '('}{self.lo:g}, {self.hi:g}] {self.unit}"


MANEUVER_TABLE: dict[str, FieldInfo] = {
    "v0": FieldInfo("m/s", "speed", 0.0, 100.0, False, 1.0, 70.0, 20.0, "--v0",
                    "initial speed at brake / steer onset"),
    "steering_wheel_angle": FieldInfo("rad", "angle", -10.0, 10.0, True, -6.0, 6.0, -1.5,
                                      "--steer",
                                      "steering-wheel angle, negative = right turn (ISO 8855)"),
    "brake_torque_front": FieldInfo("N m", "torque", 0.0, 20000.0, True, 0.0, 3000.0, 700.0,
                                    "--brake-front", "brake torque on each front wheel"),
    "brake_torque_rear": FieldInfo("N m", "torque", 0.0, 20000.0, True, 0.0, 3000.0, 450.0,
                                   "--brake-rear", "brake torque on each rear wheel"),
    "ramp_time": FieldInfo("s", "time", 0.0, 30.0, True, 0.0, 1.0, 0.15, "--ramp-time",
                           "duration of the smooth input ramp (0: a step)"),
}  # fmt: skip
"""Every field of :class:`Maneuver`, in field order: unit, range, option, text."""

# the numeric fields (the leaves); ``anti_lock`` is a static switch, not in the table
MANEUVER_FIELDS = tuple(n for n in field_names(Maneuver) if n != "anti_lock")
assert MANEUVER_FIELDS == tuple(MANEUVER_TABLE)
assert set(PROFILE_FIELDS) <= set(MANEUVER_FIELDS)

REFERENCE_MANEUVER = {name: info.reference for name, info in MANEUVER_TABLE.items()}
"""The paper's reference case: 20 m/s, −1.5 rad, 700 / 450 N m, 0.15 s ramp."""


def check_maneuver(maneuver, *, constant_for=None) -> None:
    """Raise ``ValueError`` naming the field if a concrete manoeuvre value is out of range
    (:data:`MANEUVER_TABLE`) or not finite, a :class:`~twqd_jax.Profile` is malformed
    (times finite, ≥ 0 s, strictly increasing; values finite and in the field's range) or
    given for a field that takes none, or ``anti_lock`` is not a bool; traced values are
    left to the run's status.

    ``constant_for``: the name of a tool that takes constant inputs without ABS only
    (sensitivities, the tornado table, calibration: their derivatives and ±10% steps are
    per field value); a :class:`~twqd_jax.Profile` or ``anti_lock=True`` is then
    refused, naming the tool and what to use instead (``jax.vmap`` of
    :func:`~twqd_jax.simulate`). :func:`~twqd_jax.sweep` takes both and does not pass it."""
    if not isinstance(maneuver, Maneuver):
        raise ValueError(f"maneuver must be a twqd_jax.Maneuver, got {type(maneuver).__name__}")
    if not isinstance(maneuver.anti_lock, (bool, np.bool_)):
        raise ValueError(f"maneuver.anti_lock must be True or False, got {maneuver.anti_lock!r}")
    if constant_for is not None:
        given = [n for n in PROFILE_FIELDS if isinstance(getattr(maneuver, n), Profile)]
        if given or maneuver.anti_lock:
            what = (f"a Profile for {', '.join(given)}" if given else "anti_lock=True")
            raise ValueError(f"{constant_for} takes constant inputs without ABS; got {what} "
                             f"(run such manoeuvres with twqd_jax.sweep, or "
                             f"twqd_jax.simulate batched with jax.vmap)")  # fmt: skip
    for name, info in MANEUVER_TABLE.items():
        x = getattr(maneuver, name)
        if isinstance(x, Profile):
            if name not in PROFILE_FIELDS:
                raise ValueError(f"maneuver.{name} must be a number [{info.unit}], not a "
                                 f"Profile (Profiles: {', '.join(PROFILE_FIELDS)})")  # fmt: skip
            check_profile(name, x, info.lo, info.hi, info.closed_lo, info.range_text())
            continue
        if isinstance(x, jax.core.Tracer):
            continue
        arr = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"maneuver.{name} must be finite, got {x}")
        ok_lo = np.all(arr >= info.lo) if info.closed_lo else np.all(arr > info.lo)
        if not ok_lo or not np.all(arr <= info.hi):
            raise ValueError(f"maneuver.{name} must be in {info.range_text()}, got {x}")
