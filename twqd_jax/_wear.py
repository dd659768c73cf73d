"""Tire wear from friction power, TWQD differences and mark deposit (docs/model.md §5).

The wear law is a power function of friction power, w = a·P^b (docs/model.md §5.1; the paper's Table 3
"rubber 1"), written as a·((P₊ + P_ε)^b − P_ε^b) with P₊ a C¹ floor of P at zero, so that
zero slip gives exactly zero wear and the gradient stays finite at P = 0 for any b.
Wear is in kg inside the code; reports convert to mg.
"""

from __future__ import annotations

import jax.numpy as jnp

WHEELS = ("FL", "FR", "RL", "RR")
WHEEL_ALIASES = {"LF": "FL", "RF": "FR", "LR": "RL"}
"""Other spellings of the wheel names: the usual US ones (left front, right front, left
rear; right rear is RR in both). :func:`wheel_name` accepts them, in any case."""
DIFFERENCES = ("front_axle", "rear_axle", "right_side", "left_side")
FLOOR_WIDTH = 1.0  # W, width of the C¹ floor of P at 0


def wheel_name(name, arg: str = "wheel") -> str:
    """The canonical name (one of :data:`WHEELS`) of a wheel written ``FL``/``FR``/``RL``/``RR``
    or ``LF``/``RF``/``LR``/``RR`` (:data:`WHEEL_ALIASES`), in any case.

    Raises:
        ValueError: naming ``arg`` and the accepted names, for anything else.
    """
    key = str(name).strip().upper()
    key = WHEEL_ALIASES.get(key, key)
    if key not in WHEELS:
        raise ValueError(
            f"{arg}: unknown wheel {name!r}; use FL, FR, RL, RR (or LF, RF, LR, RR)"
        )
    return key


def wheel_index(name, arg: str = "wheel") -> int:
    """Index 0…3 in :data:`WHEELS` of a wheel name or alias (:func:`wheel_name`)."""
    return WHEELS.index(wheel_name(name, arg))


def positive_part(p, width=FLOOR_WIDTH):
    """C¹ floor of ``p`` at zero: 0 for p ≤ 0, p²/(2w) on (0, w), p − w/2 above [W]."""
    pos = jnp.maximum(p, 0.0)
    return jnp.where(pos < width, pos * pos / (2.0 * width), pos - 0.5 * width)


def wear_rate(power, rubber, *, coefficients=None):
    """Wear rate w = a·((P₊ + P_ε)^b − P_ε^b) [kg/s] (docs/model.md §5.1) from friction power ``power`` [W].

    Args:
        power: friction power per wheel [W], any shape.
        rubber: :class:`~twqd_jax._params.RubberParams` (``wear_a`` [kg/(s·W^b)],
            ``wear_b`` [-], ``p_eps`` [W]).
        coefficients: (a, b, P_ε, P_ε^b) when computed already (``rubber`` is not read).
    """
    if coefficients is None:
        coefficients = (rubber.wear_a, rubber.wear_b, rubber.p_eps, rubber.p_eps**rubber.wear_b)
    a, b, p_eps, p_eps_b = coefficients
    p = positive_part(power)
    # (P₊ + P_ε)^b as exp(b·log(·)): XLA:CPU evaluates exp and log inline and vectorised,
    # a power by a call per element (same value to a few ulp; P₊ + P_ε > 0)
    return a * (jnp.exp(b * jnp.log(p + p_eps)) - p_eps_b)


def deposit_per_metre(rate, wheel_speed, rubber, *, v_eps2=None):
    """Rubber laid per metre of the wheel's own path λ = w / √(|V|² + v_ε²) [kg/m] (docs/model.md §5.4).
    ``v_eps2``: v_ε² when computed already (``rubber`` is not read)."""
    if v_eps2 is None:
        v_eps2 = rubber.v_eps_deposit**2
    return rate / jnp.sqrt(wheel_speed**2 + v_eps2)


def differences(wear):
    """The four TWQD differences (docs/model.md §5.3) of wear [..., 4] (order FL, FR, RL, RR) [kg].

    Returns:
        dict ``front_axle`` = W_FL − W_FR, ``rear_axle`` = W_RL − W_RR,
        ``right_side`` = W_FR − W_RR, ``left_side`` = W_FL − W_RL, each of shape [...].
    """
    w = jnp.asarray(wear)
    return {
        "front_axle": w[..., 0] - w[..., 1],
        "rear_axle": w[..., 2] - w[..., 3],
        "right_side": w[..., 1] - w[..., 3],
        "left_side": w[..., 0] - w[..., 2],
    }


def wear_differences(trajectory):
    """The four TWQD difference series of a :class:`~twqd_jax.Trajectory` [kg], shape (n,).

    Signed differences; the paper's "biggest difference" is ``max(abs(series))``.
    """
    return differences(trajectory.wear)
