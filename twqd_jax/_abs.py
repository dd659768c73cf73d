"""Anti-lock braking: a smooth slip-threshold controller per wheel (docs/model.md §4.11).

The scheme is the threshold logic of the ABS control cycle in the Bosch *Automotive
Handbook* (the chapter on antilock braking systems): the hydraulic modulator of each wheel
*reduces* brake pressure while the wheel's brake slip is above an upper threshold,
*holds* it between the thresholds and *re-applies* it (towards the driver's pressure)
below the lower one, each at a limited rate; brake slip is the regulated variable, as in
the slip-control designs of Savaresi & Tanelli, *Active Braking Control Systems Design for
Vehicles* (Springer, 2010). Here the three phases are blended by sigmoids of the slip, so
the vector field is smooth and the run differentiable; the wheel-deceleration thresholds of
production systems are left out (docs/model.md §11).

The modulator's state is the torque it withholds from the driver's demand, ``release`` ≥ 0
[N m] per wheel (0: the demand passes unchanged): the applied torque is
T = T_d − min(release, T_d), never more than the demand, so a pedal released while the
modulator holds still lowers the torque at once (the driver's master cylinder is upstream).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ._tire import soft_saturate


class AntiLockSettings(NamedTuple):
    """Constants of the anti-lock controller (fixed, not fitted; docs/model.md §4.11).

    Attributes:
        slip_lo, slip_hi: the slip band [-]: pressure is re-applied fast below
            ``slip_lo``, slowly (probing for the force peak) between, and reduced above
            ``slip_hi`` while the slip still grows. The band brackets the peak of the
            model's longitudinal force against slip (0.09–0.14 on the road presets).
        slip_width: width of the sigmoids that blend the phases [-].
        slip_rate_width: width of the sigmoid of the slip rate that ends a reduction once
            the wheel recovers (the "+a" hold of the Bosch cycle) [1/s].
        rate_build: fast re-apply rate limit [N m/s per wheel] (≈ 260 bar/s at ≈ 38 N m/bar).
        rate_probe: slow re-apply inside the band [N m/s per wheel].
        rate_dump: pressure-reduction rate limit [N m/s per wheel] (≈ 1600 bar/s).
        torque_width: torque scale of the smooth rate limits [N m].
        v_off: wheel speed below which the controller hands the brake back to the driver
            [m/s] (production systems switch off near walking pace: the wheels lock in
            the last metre).
        v_width: width of that cut-out [m/s].
        v_eps: regularising speed of the controller's slip estimate [m/s].
    """

    slip_lo: float = 0.06
    slip_hi: float = 0.14
    slip_width: float = 0.01
    slip_rate_width: float = 0.2
    rate_build: float = 10000.0
    rate_probe: float = 2000.0
    rate_dump: float = 60000.0
    torque_width: float = 20.0
    v_off: float = 2.0
    v_width: float = 0.25
    v_eps: float = 0.5


ABS_SETTINGS = AntiLockSettings()
"""The controller constants every run with ``anti_lock=True`` uses."""


def abs_slip(vx, omega, r_e, v_eps):
    """The controller's brake-slip estimate λ = (V_x − R_e ω)/√(V_x² + v_eps²) [-] per
    wheel (positive while braking), from the wheel-frame speed ``vx`` [m/s] and spin
    ``omega`` [rad/s]; finite at standstill."""
    return (vx - r_e * omega) / jnp.sqrt(vx * vx + v_eps * v_eps)


def abs_applied(demand, release):
    """Applied brake torque T = T_d − soft_min(release, T_d) [N m] (never above the
    driver's demand ``demand`` [N m], never below 0), from the modulator's state
    ``release`` [N m]; both (4,)."""
    rel = jnp.maximum(release, 0.0)
    return demand - soft_saturate(rel, jnp.maximum(demand, 0.0))


def abs_rate(demand, release, vx, omega, vx_dot, omega_dot, r_e,
             settings: AntiLockSettings = ABS_SETTINGS):  # fmt: skip
    """The modulator's rate d release/dt [N m/s] per wheel (docs/model.md §4.11).

    With λ the slip estimate (:func:`abs_slip`), λ̇ ≈ ((1 − λ) V̇_x − R_e ω̇)/√(V_x² + v_eps²)
    its rate, a = σ((|V_x| − v_off)/v_w) the speed cut-out and s(x) = σ(x / slip_width):

        reduce  = a · s(λ − λ_hi) · σ(λ̇ / λ̇_w)                   (slip high and growing)
        reapply = R_build · (1 − a s(λ − λ_lo)) + R_probe · a s(λ − λ_lo) (1 − s(λ − λ_hi))
        d release/dt = reduce · R_dump · σ((T_d − release)/ΔT) − reapply · tanh(release/ΔT)

    so the reduction stops once the whole demand is withheld or the wheel recovers, the
    re-apply once nothing is withheld, and every rate is limited (R_dump, R_build,
    R_probe). Above λ_hi with the slip falling, the pressure is held.

    Args:
        demand: (4,) the driver's brake torque [N m].  release: (4,) the state [N m].
        vx: (4,) wheel-frame longitudinal speed [m/s].  omega: (4,) spin [rad/s].
        vx_dot: longitudinal acceleration [m/s²] (the body's, for every wheel).
        omega_dot: (4,) spin acceleration [rad/s²].  r_e: rolling radius [m].
        settings: :class:`AntiLockSettings`.
    """
    c = settings
    den = jnp.sqrt(vx * vx + c.v_eps * c.v_eps)
    lam = (vx - r_e * omega) / den
    lam_dot = ((1.0 - lam) * vx_dot - r_e * omega_dot) / den
    awake = jax.nn.sigmoid((jnp.abs(vx) - c.v_off) / c.v_width)
    above_lo = awake * jax.nn.sigmoid((lam - c.slip_lo) / c.slip_width)
    above_hi = awake * jax.nn.sigmoid((lam - c.slip_hi) / c.slip_width)
    reduce = above_hi * jax.nn.sigmoid(lam_dot / c.slip_rate_width)
    reapply = c.rate_build * (1.0 - above_lo) + c.rate_probe * (above_lo - above_hi)
    rel = jnp.maximum(release, 0.0)
    return (reduce * c.rate_dump * jax.nn.sigmoid((demand - rel) / c.torque_width)
            - reapply * jnp.tanh(rel / c.torque_width))  # fmt: skip
