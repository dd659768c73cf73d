"""Driver input histories and their evaluation at time t (docs/model.md §4.10).

A manoeuvre's steering-wheel angle and brake torques are each a constant or a
:class:`Profile`: a piecewise-linear history given by knots. :func:`driver_inputs` is the one
place where the inputs are evaluated at time t; :func:`~twqd_jax.derivatives` sees the same
three numbers whichever form an input has.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ._pytree import pytree_dataclass

PROFILE_FIELDS = ("steering_wheel_angle", "brake_torque_front", "brake_torque_rear")
"""The :class:`~twqd_jax.Maneuver` fields that accept a :class:`Profile`."""


@pytree_dataclass
class Profile:
    """A piecewise-linear input history given by knots (docs/model.md §4.10).

    Attributes:
        times: (k,) knot times [s] from the braking onset, finite, ≥ 0 and strictly
            increasing.
        values: (k,) input at each knot, in the unit of the field it replaces (rad of
            steering wheel, or N m per wheel for a brake torque).

    Between knots the value is interpolated linearly; before the first knot it is the first
    value, after the last knot the last value (held). The manoeuvre's ``ramp_time`` ramp
    multiplies a Profile exactly as it multiplies a constant, so a constant Profile gives
    the constant input to rounding; pass ``ramp_time=0`` to let the knots alone shape the
    onset. The knot count is part of the compiled shape (a new count recompiles, new values
    or times do not); both leaves batch under ``vmap`` (leading axis) and are
    differentiable: the values everywhere, the times except at a knot.

    Example:
        >>> import twqd_jax as tj
        >>> press = tj.Profile([0.0, 0.5, 2.0, 2.2], [0.0, 1500.0, 1500.0, 0.0])
        >>> m = tj.Maneuver(20.0, 0.0, press, press, ramp_time=0.0)
    """

    times: jax.Array
    values: jax.Array

    def __post_init__(self):
        # lists and tuples would be pytree nodes (one leaf per knot): store them as arrays.
        # Anything else (arrays, tracers, JAX's placeholders when it rebuilds the tree) is
        # kept as given, so no hook runs on traced values.
        for name in ("times", "values"):
            x = getattr(self, name)
            if isinstance(x, (list, tuple)):
                object.__setattr__(self, name, np.asarray(x, dtype=float))


def ramp_rate(ramp_time):
    """1/ramp_time [1/s] of :func:`input_ramp` (``ramp_time`` floored at 1 ns: 0 is a step)."""
    return 1.0 / jnp.maximum(ramp_time, 1e-9)


def input_ramp(t, ramp_time, *, rate=None):
    """Smooth 0→1 ramp of the inputs at time ``t`` [s] from the braking onset (C¹
    smoothstep over ``ramp_time`` [s]; 0 = step): the factor every input of a
    :class:`~twqd_jax.Maneuver` is multiplied by. ``rate``: its :func:`ramp_rate` [1/s],
    when computed already (``ramp_time`` is not read)."""
    s = jnp.clip(t * (ramp_rate(ramp_time) if rate is None else rate), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def profile_value(profile: Profile, t):
    """The value of ``profile`` at time ``t`` [s]: linear between knots, held outside.

    Written for one history (knots on the last axis, k ≥ 1); batch with ``vmap``.
    Differentiable in the values, and in the times except where t is a knot.
    """
    times = jnp.asarray(profile.times)
    values = jnp.asarray(profile.values)
    k = times.shape[-1]
    if k == 1:
        return values[0] + jnp.zeros_like(t)
    i = jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, k - 2)
    t0, t1 = times[i], times[i + 1]
    v0, v1 = values[i], values[i + 1]
    w = jnp.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return v0 + w * (v1 - v0)


def input_at(x, t):
    """One input at time ``t`` [s] before the ramp: a constant as it is, a Profile evaluated."""
    return profile_value(x, t) if isinstance(x, Profile) else x


def driver_inputs(maneuver, t, *, rate=None):
    """The driver's inputs at time ``t`` [s] since onset: (steering-wheel angle [rad],
    demanded brake torque per front wheel, per rear wheel [N m]), each the input
    (:func:`input_at`) times the onset ramp (:func:`input_ramp`).

    For constant inputs these are the numbers ``ramp · input`` of the constant-input model,
    bit for bit. ``rate``: the ramp's :func:`ramp_rate`, when computed already.
    """
    ramp = input_ramp(t, maneuver.ramp_time, rate=rate)
    steer = ramp * input_at(maneuver.steering_wheel_angle, t)
    tb_f = ramp * input_at(maneuver.brake_torque_front, t)
    tb_r = ramp * input_at(maneuver.brake_torque_rear, t)
    return steer, tb_f, tb_r


def input_anchor_terms(maneuver) -> list:
    """The manoeuvre's leaves for :func:`~twqd_jax.carry_anchor`, each with the shape of a
    scalar input (a Profile's knot axis summed), so the anchor keeps the state's shapes."""
    terms = []
    for x in jax.tree_util.tree_leaves(maneuver, is_leaf=lambda z: isinstance(z, Profile)):
        if isinstance(x, Profile):
            terms.append(jnp.sum(jnp.asarray(x.times), axis=-1))
            terms.append(jnp.sum(jnp.asarray(x.values), axis=-1))
        else:
            terms.append(x)
    return terms


def check_profile(name: str, profile: Profile, lo: float, hi: float, closed_lo: bool,
                  range_text: str) -> None:  # fmt: skip
    """Raise ``ValueError`` naming ``maneuver.<name>`` if a concrete Profile is malformed:
    times not finite, negative or not strictly increasing; values not finite or outside
    [lo, hi] (``lo`` open unless ``closed_lo``); a knot count below 1 or unequal lengths.
    Traced leaves are left to the run's status."""
    where = f"maneuver.{name}"
    t, v = profile.times, profile.values
    t_traced = isinstance(t, jax.core.Tracer)
    v_traced = isinstance(v, jax.core.Tracer)
    if not t_traced:
        ta = np.asarray(t, dtype=float)
        if ta.ndim < 1 or ta.shape[-1] < 1:
            raise ValueError(f"{where}.times must hold at least one knot time [s], got {t}")
        if not np.all(np.isfinite(ta)):
            raise ValueError(f"{where}.times must be finite [s], got {t}")
        if np.any(ta < 0.0):
            raise ValueError(f"{where}.times must be >= 0 s (from the braking onset), got {t}")
        if np.any(np.diff(ta, axis=-1) <= 0.0):
            raise ValueError(f"{where}.times must be strictly increasing [s], got {t}")
    if not v_traced:
        va = np.asarray(v, dtype=float)
        if va.ndim < 1:
            raise ValueError(f"{where}.values must be an array with one value per knot, got {v}")
        if not t_traced and np.shape(t)[-1] != va.shape[-1]:
            raise ValueError(f"{where}: times and values must have the same number of knots, "
                             f"got {np.shape(t)[-1]} and {va.shape[-1]}")  # fmt: skip
        if not np.all(np.isfinite(va)):
            raise ValueError(f"{where}.values must be finite, got {v}")
        ok_lo = np.all(va >= lo) if closed_lo else np.all(va > lo)
        if not ok_lo or not np.all(va <= hi):
            raise ValueError(f"{where}.values must be in {range_text}, got {v}")
