"""Tire: slip kinematics, transient slip and Fiala combined-slip forces (docs/model.md §3).

Sources: Fiala (1954); Pacejka, *Tire and Vehicle Dynamics*, §3.2 (brush model) and ch. 7
(relaxation length); Svendenius & Gäfvert, TFRT-7606 (2003) for combined slip.

Sign conventions (ISO 8855, wheel frame): V_x forward, V_y left; the ground force on the
tire F_x is along +x, so braking (V_sx > 0) gives F_x < 0.
"""

from __future__ import annotations

import jax.numpy as jnp


def slide_velocity(v_x, v_y, omega, r_e):
    """Slide velocity of the contact patch (docs/model.md §3.1): V_sx = V_x − R_e ω, V_sy = V_y [m/s].

    Args:
        v_x, v_y: wheel-centre velocity in the wheel frame [m/s], shape (4,) or any.
        omega: wheel spin [rad/s], same shape.  r_e: rolling radius [m].
    """
    return v_x - r_e * omega, v_y


def steady_slip(v_sx, v_sy, omega, r_e, eps2):
    """Theoretical slips σ = −V_s / (R_e|ω|) (docs/model.md §3.1), regularised as √((R_e ω)² + ε²).

    Args:
        v_sx, v_sy: slide velocity [m/s].  omega: spin [rad/s].  r_e: radius [m].
        eps2: the square of the regularising speed ε [m²/s²] (docs/model.md §10.6; ε = 0.1 m/s).

    Returns:
        (σ_x, σ_y), dimensionless, finite at ω = 0 (wheel lock).
    """
    inv = -1.0 / jnp.sqrt((r_e * omega) ** 2 + eps2)
    return v_sx * inv, v_sy * inv


SAT_WIDTH = 0.1  # relative half-width of the C¹ blend of soft_saturate


def saturation_knots(cap, width=SAT_WIDTH):
    """The pieces of :func:`soft_saturate` at ``cap``: (lo, hi, k) with the blend
    u − k (u − lo)² on (lo, hi), lo = (1 − w)·cap, hi = (1 + w)·cap, k = 1/(4 w cap) (its
    denominator floored at 1e-6 (1 + cap)). A cap that is a parameter gives numbers a time
    loop computes once."""
    w = width * cap
    return cap - w, cap + w, 1.0 / (4.0 * jnp.maximum(w, 1e-6 * (1.0 + cap)))


def soft_saturate(u, cap, width=SAT_WIDTH, *, knots=None):
    """C¹ saturation of a magnitude ``u`` ≥ 0 at ``cap`` ≥ 0: u below (1 − w)·cap, cap above
    (1 + w)·cap, a quadratic blend between (value and slope continuous; w = ``width``).
    ``cap`` = 0 gives 0 everywhere, with finite gradients. ``knots``: the
    :func:`saturation_knots` of ``cap``, when computed already."""
    lo, hi, k = saturation_knots(cap, width) if knots is None else knots
    blend = u - (u - lo) ** 2 * k
    return jnp.where(u >= hi, cap, jnp.where(u <= lo, u, blend))


def bounded_slip(sigma_x, sigma_y, fz, inv_cap, c_x, c_y, bound, knots=None):
    """Steady slips limited to ``bound`` × the Fiala full-sliding slip (docs/model.md §3.2).

    With ψ = √((C_x σ_x)² + (C_y σ_y)²)/(3 μ F_z) (ψ = 1 at full sliding), the slip vector is
    scaled by soft_saturate(ψ, bound)/ψ: its direction, hence the force of a sliding tire,
    is unchanged, but a locked wheel's slip (σ_x ≈ V/ε, ~100) no longer drives the relaxed
    slip far past saturation, from where it would take seconds to come back when the slide
    velocity reverses (keeping the force saturated against the motion: negative friction
    power). ``bound`` ≥ 1 + the blend width keeps every steady force below full sliding
    exact. ``inv_cap`` is 1/(3 μ F_z) (:func:`fiala_forces` uses the same); ``knots`` the
    :func:`saturation_knots` of ``bound`` when computed already.
    """
    psi = jnp.sqrt((c_x * sigma_x) ** 2 + (c_y * sigma_y) ** 2 + (1e-6 * fz) ** 2) * inv_cap
    scale = soft_saturate(psi, bound, knots=knots) / psi
    return scale * sigma_x, scale * sigma_y


def slip_relaxation_rate(sigma, sigma_ss, speed, inv_length):
    """First-order transient slip (docs/model.md §3.2): σ̇ = (|V| + v_r)/L · (σ_ss − σ) [1/s],
    from ``speed`` = √(V² + v_r²) [m/s] (:func:`relaxation_speed`) and ``inv_length`` = 1/L
    [1/m].

    The vehicle passes the wheel's whole ground speed √(V_x² + V_y²) as ``v_x`` (deviation
    from the published |V_x|, docs/model.md §11.8): with |V_x| a wheel sliding sideways (V_x ≈ 0 in a spin) builds its
    lateral force only at v_r/L ≈ 0.3 /s, and a spinning car slid on almost frictionless.

    The rate stays bounded as the wheel stops (the relaxation time L/(|V_x| + v_r) grows
    instead of the spin mode stiffening), which keeps fixed-step RK4 stable to rest.
    ``|V_x| + v_r`` is implemented as the smooth √(V_x² + v_r²), which equals it to within
    v_r at any speed and is differentiable at V_x = 0.
    """
    return speed * inv_length * (sigma_ss - sigma)


def relaxation_speed(v2, v_r2):
    """√(V² + v_r²) [m/s], the relaxation speed of :func:`slip_relaxation_rate`, from the
    squared ground speed ``v2`` and the squared floor ``v_r2`` [m²/s²]."""
    return jnp.sqrt(v2 + v_r2)


def fiala_forces(sigma_x, sigma_y, fz, mu, c_x, c_y, *, inv_cap=None):
    """Fiala combined-slip forces (docs/model.md §3.3) [N].

    ψ = √((C_x σ_x)² + (C_y σ_y)²) / (3 μ F_z); F̄(ψ) = 1 − (1 − ψ)³ below saturation and 1
    above. The force is (F̄/ψ)·(C_x σ_x, C_y σ_y)/3, with F̄/ψ written as 3 − 3ψ + ψ² for
    ψ < 1 so that ψ → 0 is finite, and 1/ψ above (C¹ at ψ = 1).

    Args:
        sigma_x, sigma_y: theoretical slips [-].  fz: normal load [N] (> 0).
        mu: friction coefficient at the current sliding speed [-].
        c_x: longitudinal slip stiffness [N].  c_y: cornering stiffness [N/rad].
        inv_cap: 1/(3 μ F_z), when computed already (then ``mu`` is not read).

    Returns:
        (F_x, F_y) [N], the ground force on the tire in the wheel frame.
    """
    kx = c_x * sigma_x
    ky = c_y * sigma_y
    if inv_cap is None:
        inv_cap = 1.0 / (3.0 * mu * fz)
    # √ with a tiny floor (1e-6 of the load): finite value and gradient at zero slip
    psi = jnp.sqrt(kx * kx + ky * ky + (1e-6 * fz) ** 2) * inv_cap
    low = psi < 1.0
    psi_lo = jnp.where(low, psi, 0.0)
    psi_hi = jnp.where(low, 1.0, psi)
    ratio = jnp.where(low, 3.0 - 3.0 * psi_lo + psi_lo**2, 1.0 / psi_hi)
    return ratio * kx / 3.0, ratio * ky / 3.0


def friction_power(fx, fy, v_sx, v_sy):
    """Friction power of a tire P = −(F_x V_sx + F_y V_sy) [W] (docs/model.md §3.4).

    Non-negative in steady state; briefly negative while a relaxing tire returns the
    energy it stored (the wear law floors it, :func:`twqd_jax._wear.wear_rate`).
    """
    return -(fx * v_sx + fy * v_sy)
