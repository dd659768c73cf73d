"""Kinetic sliding friction of rubber on a rough road (docs/model.md §2).

Three interchangeable models sit behind one interface, chosen by the static field
``RoadParams.model``:

* ``"persson"`` — the paper's simplified kinetic model: a self-affine road power spectrum
  (docs/model.md §2.1), the scale-dependent real contact area P(q) (docs/model.md §2.3) and the hysteresis (docs/model.md §2.4) plus
  adhesion (docs/model.md §2.4) friction of a Cole–Cole rubber (docs/model.md §2.2). Source: Persson, J. Chem. Phys. 115
  (2001) 3840 and J. Phys.: Condens. Matter 18 (2006) 7789.
* ``"savkoor"`` — Savkoor's empirical law (docs/model.md §2.6), the paper's validation reference
  (Savkoor, Wear 8 (1965) 222; Braghin et al., Meccanica 41 (2006) 143).
* ``"constant"`` — a speed-independent coefficient for textbook checks.

Because the nominal contact pressure σ0 is fixed, μ_k depends on the sliding speed only:
once per parameter set it is replaced by a Chebyshev series in log10 speed
(:func:`build_friction_table`, docs/model.md §2.8), whose coefficients are a fixed matrix
times μ_k at the Chebyshev nodes, and the vehicle dynamics evaluate that series by
Clenshaw's recurrence (:func:`table_friction`). The builder is a pure JAX function, so
gradients with respect to road and rubber parameters flow through the coefficients.

All speeds are in m/s, pressures and moduli in Pa, wavenumbers in 1/m, lengths in m.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ._pytree import pytree_dataclass

# Regularisations (docs/model.md §10.6).
V_EPS = 1e-4  # m/s, floor of the sliding speed inside log()
G_EPS = 1e-12  # keeps erf(1/(2√G)) differentiable where G = 0

# Closed form of μ_k (docs/model.md §2.8): a Chebyshev series in x = log10(v / (1 m/s)) on
# [log10 V_EPS, log10 50]. The lower end is the smallest lookup speed √(v² + v_floor² +
# V_EPS²) of any floor v_floor ≥ 0 (so the coefficients do not depend on v_floor); above
# 50 m/s the lookup is clamped.
FRICTION_LOG10_V_MIN = math.log10(V_EPS)
FRICTION_LOG10_V_MAX = math.log10(50.0)
FRICTION_TERMS = 48  # 384 B of float64 coefficients, below XLA:CPU's 512 B small-buffer bound

# Quadrature defaults (docs/model.md §2.8): q clustered at q0, Gauss–Legendre in φ on [0, π/2].
N_Q = 400
N_PHI = 24
XI_MIN = 1e-12

MODELS = ("persson", "savkoor", "constant")


@pytree_dataclass
class FrictionTable:
    """μ_k as a Chebyshev series in log10 sliding speed (docs/model.md §2.8).

    μ(v) = scale · Σ_j coeffs[j] T_j(t), t = (2x − x_min − x_max)/(x_max − x_min) clamped
    to [−1, 1], x = log10 √(v² + v_floor² + V_EPS²) with speeds in m/s, x_min = log10 V_EPS,
    x_max = log10 50.

    Attributes:
        coeffs: (n,) Chebyshev coefficients of μ_k before ``scale``, dimensionless.
        scale: () multiplier applied to the series (``RoadParams.mu_scale``), dimensionless.
        v_floor: () sliding-speed floor of the lookup, √(v² + v_floor²) [m/s]
            (``RoadParams.v_slide_min``); the coefficients do not depend on it.
    """

    coeffs: jax.Array
    scale: jax.Array
    v_floor: jax.Array


def log10_speed_nodes(n: int = FRICTION_TERMS) -> np.ndarray:
    """The n Chebyshev nodes (first kind) of the series, as log10 of the speed in m/s.

    x_k = ½(x_min + x_max) + ½(x_max − x_min)·cos(π(k + ½)/n), k = 0 … n−1 (descending).
    """
    theta = np.pi * (np.arange(n) + 0.5) / n
    mid = 0.5 * (FRICTION_LOG10_V_MIN + FRICTION_LOG10_V_MAX)
    half = 0.5 * (FRICTION_LOG10_V_MAX - FRICTION_LOG10_V_MIN)
    return mid + half * np.cos(theta)


def chebyshev_matrix(n: int = FRICTION_TERMS) -> np.ndarray:
    """The fixed (n, n) map from μ at :func:`log10_speed_nodes` to the series coefficients.

    M[j, k] = (2 − δ_j0)/n · cos(π j (k + ½)/n): by the discrete orthogonality of T_j on
    the nodes, the n-term series interpolates μ at the n nodes (a NumPy constant,
    dimensionless).
    """
    theta = np.pi * (np.arange(n) + 0.5) / n
    m = (2.0 / n) * np.cos(np.outer(np.arange(n), theta))
    m[0] *= 0.5
    return m


# ---------------------------------------------------------------------------------------
# Road roughness (docs/model.md §2.1)
# ---------------------------------------------------------------------------------------
def psd_prefactor(road) -> jax.Array:
    """C0 of docs/model.md §2.1 [m⁴], so that h_rms² = 2π ∫ q C(q) dq over q0…q1."""
    H, q0, q1, h = road.hurst, road.q0, road.q1, road.h_rms
    return H * h**2 / (jnp.pi * q0**2 * (1.0 - (q1 / q0) ** (-2.0 * H)))


def roughness_psd(q, road) -> jax.Array:
    """Isotropic surface-roughness power spectrum C(q) [m⁴] of a self-affine road (docs/model.md §2.1).

    Args:
        q: wavenumbers [1/m], any shape.
        road: :class:`~twqd_jax._params.RoadParams`.

    Returns:
        C(q) with the shape of ``q``; zero outside q0 ≤ q ≤ q1.
    """
    q = jnp.asarray(q)
    inside = (q >= road.q0) & (q <= road.q1)
    qs = jnp.where(inside, q, road.q0)
    c = psd_prefactor(road) * (qs / road.q0) ** (-2.0 * (1.0 + road.hurst))
    return jnp.where(inside, c, 0.0)


def rms_slope(road) -> jax.Array:
    """Root-mean-square slope ξ of the road (docs/model.md §2.1), dimensionless; closed form of 2π∫q³C dq."""
    H, q0, q1 = road.hurst, road.q0, road.q1
    c0 = psd_prefactor(road)
    # ∫ q³ (q/q0)^(-2-2H) dq = q0^(2+2H) (q1^(2-2H) - q0^(2-2H)) / (2 - 2H)
    integral = q0 ** (2 + 2 * H) * (q1 ** (2 - 2 * H) - q0 ** (2 - 2 * H)) / (2 - 2 * H)
    return jnp.sqrt(2 * jnp.pi * c0 * integral)


# ---------------------------------------------------------------------------------------
# Rubber (docs/model.md §2.2)
# ---------------------------------------------------------------------------------------
def cole_cole_modulus(omega, rubber):
    """Complex Young's modulus of a Cole–Cole rubber, E(ω) = E0 + ΔE (iωτ)^n / (1 + (iωτ)^n).

    Args:
        omega: angular frequency [rad/s], any shape; evaluated at |ω| with Im E odd in ω.
        rubber: :class:`~twqd_jax._params.RubberParams`.

    Returns:
        (Re E, Im E) [Pa], each with the shape of ``omega``.
    """
    omega = jnp.asarray(omega)
    w = jnp.abs(omega)
    wt = jnp.maximum(w * rubber.tau, 1e-30)
    z = jnp.exp(rubber.n * jnp.log(wt))
    c = jnp.cos(0.5 * jnp.pi * rubber.n)
    s = jnp.sin(0.5 * jnp.pi * rubber.n)
    den = 1.0 + 2.0 * z * c + z * z
    d_e = rubber.E_inf - rubber.E0
    re = rubber.E0 + d_e * (z * c + z * z) / den
    im = d_e * z * s / den
    return re, jnp.sign(omega) * im


# ---------------------------------------------------------------------------------------
# Persson-type simplified kinetic friction (docs/model.md §2.3, §2.4)
# ---------------------------------------------------------------------------------------
def _quadrature(n_q: int, n_phi: int):
    xi = np.logspace(math.log10(XI_MIN), 0.0, n_q)
    x, w = np.polynomial.legendre.leggauss(n_phi)
    phi = 0.25 * np.pi * (x + 1.0)
    w_phi = 0.25 * np.pi * w
    return xi, phi, w_phi


def _trapezoid_weights(x):
    """Weights of the trapezoid rule on nodes ``x`` (1-D)."""
    dx = x[1:] - x[:-1]
    return jnp.concatenate([0.5 * dx[:1], 0.5 * (dx[1:] + dx[:-1]), 0.5 * dx[-1:]])


def persson_components(v, road, rubber, *, n_q: int = N_Q, n_phi: int = N_PHI):
    """Hysteresis and adhesion friction and the real contact area at sliding speed ``v``.

    Quadrature (docs/model.md §2.8): q = q0 + (q1 − q0)·ξ with ξ log-spaced from 1e-12 to 1, which
    resolves the (q − q0)^(−½) fall of P(q) just above q0; the offsets (q1 − q0)·ξ are used
    directly for the interval widths so that float32 keeps them. φ uses Gauss–Legendre on
    [0, π/2] and the symmetries of the integrands (×4 for the full circle).

    Args:
        v: sliding speeds [m/s], shape (k,) (or a scalar).
        road, rubber: parameter groups; ``road.sigma0`` [Pa] is the nominal pressure.
        n_q, n_phi: quadrature sizes (static).

    Returns:
        dict with ``mu_hys``, ``mu_adh``, ``mu`` (dimensionless) and ``contact_ratio``
        P(q1) = A/A0 at the finest scale, each with the shape of ``v``.
    """
    v = jnp.asarray(v)
    scalar = v.ndim == 0
    v = jnp.atleast_1d(v)
    xi, phi, w_phi = _quadrature(n_q, n_phi)
    dq = (road.q1 - road.q0) * jnp.asarray(xi, dtype=v.dtype)
    q = road.q0 + dq
    c = psd_prefactor(road) * (q / road.q0) ** (-2.0 * (1.0 + road.hurst))
    q3c = q**3 * c  # [m]
    w_q = _trapezoid_weights(dq)
    cos_phi = jnp.asarray(np.cos(phi), dtype=v.dtype)
    w_phi = jnp.asarray(w_phi, dtype=v.dtype)
    scale = 1.0 / ((1.0 - rubber.nu**2) * road.sigma0)

    def one_speed(vk):
        omega = q[:, None] * vk * cos_phi[None, :]  # (n_q, n_phi)
        re, im = cole_cole_modulus(omega, rubber)
        abs2 = (re * re + im * im) * scale**2
        g_inner = 4.0 * jnp.sum(abs2 * w_phi, axis=-1)
        h_inner = 4.0 * jnp.sum(im * scale * cos_phi * w_phi, axis=-1)
        g_integrand = 0.125 * q3c * g_inner
        # cumulative trapezoid of G from q0
        incr = 0.5 * (g_integrand[1:] + g_integrand[:-1]) * (dq[1:] - dq[:-1])
        g = jnp.concatenate([jnp.zeros((1,), v.dtype), jnp.cumsum(incr)])
        p = jax.scipy.special.erf(1.0 / (2.0 * jnp.sqrt(g + G_EPS)))
        mu_hys = 0.5 * jnp.sum(w_q * q3c * p * h_inner)
        return mu_hys, p[-1]

    mu_hys, p_q1 = jax.vmap(one_speed)(v)
    v_eff = jnp.sqrt(v * v + V_EPS**2)
    l10 = jnp.log10(v_eff / road.v_a)
    mu_adh = road.tau_f0 * jnp.exp(-road.c_a * l10**2) * p_q1 / road.sigma0
    out = {"mu_hys": mu_hys, "mu_adh": mu_adh, "mu": mu_hys + mu_adh, "contact_ratio": p_q1}
    if scalar:
        out = {k: x[0] for k, x in out.items()}
    return out


def contact_area_small_load(road, rubber) -> jax.Array:
    """Small-load real-contact ratio A_r/A0 ≈ (8/π)^½ σ0 (1 − ν²) / (E ξ) (docs/model.md §2.3), using E = E0."""
    return (
        jnp.sqrt(8.0 / jnp.pi) * road.sigma0 * (1.0 - rubber.nu**2) / (rubber.E0 * rms_slope(road))
    )


def savkoor_friction(v, road) -> jax.Array:
    """Savkoor's law μ(v) = μ_s + (μ_m − μ_s)·exp(−h² log10²(v/v_m)) (docs/model.md §2.6), dimensionless.

    Args:
        v: sliding speed [m/s], any shape (floored at 1e-4 m/s inside the log).
        road: :class:`~twqd_jax._params.RoadParams` (``mu_s``, ``mu_m``, ``h_sav``, ``v_m``).
    """
    v = jnp.asarray(v)
    v_eff = jnp.sqrt(v * v + V_EPS**2)
    l10 = jnp.log10(v_eff / road.v_m)
    return road.mu_s + (road.mu_m - road.mu_s) * jnp.exp(-(road.h_sav**2) * l10**2)


def kinetic_friction(v, road, rubber, **quadrature) -> jax.Array:
    """μ_k at sliding speed ``v`` [m/s] for the model ``road.model``, before ``mu_scale``.

    Evaluates the model directly (no closed form); use :func:`build_friction_table` and
    :func:`table_friction` inside time loops.
    """
    v = jnp.asarray(v)
    if road.model == "persson":
        return persson_components(v, road, rubber, **quadrature)["mu"]
    if road.model == "savkoor":
        return savkoor_friction(v, road)
    if road.model == "constant":
        return jnp.broadcast_to(road.mu_const, v.shape).astype(v.dtype)
    raise ValueError(f"friction model must be one of {MODELS}, got {road.model!r}")


def build_friction_table(road, rubber, *, n: int = FRICTION_TERMS) -> FrictionTable:
    """Chebyshev series of μ_k(log10 v) over V_EPS … 50 m/s for ``road.model`` (jit-safe).

    The coefficients are :func:`chebyshev_matrix` times :func:`kinetic_friction` at the n
    speeds 10^x_k of :func:`log10_speed_nodes` (docs/model.md §2.8); for ``"constant"``
    they are exactly (μ_const, 0, …, 0), so that the lookup returns μ_const to the last bit.

    Args:
        road: :class:`~twqd_jax._params.RoadParams`.
        rubber: :class:`~twqd_jax._params.RubberParams`.
        n: number of terms (static, ≥ 1); n ≤ 64 keeps the float64 coefficients within
            XLA:CPU's 512-byte bound for running a loop body on the calling thread.

    Returns:
        :class:`FrictionTable`; differentiable in every road and rubber leaf.
    """
    if n < 1:
        raise ValueError(f"the friction series needs n >= 1 terms, got {n}")
    dtype = jnp.result_type(road.q0, float)
    if road.model == "constant":
        mu_const = jnp.asarray(road.mu_const, dtype)
        coeffs = jnp.concatenate([mu_const[None], jnp.zeros((n - 1,), dtype)])
    else:
        v = jnp.asarray(10.0 ** log10_speed_nodes(n), dtype=dtype)
        coeffs = jnp.asarray(chebyshev_matrix(n), dtype) @ kinetic_friction(v, road, rubber)
    return FrictionTable(
        coeffs=coeffs,
        scale=jnp.asarray(road.mu_scale),
        v_floor=jnp.asarray(road.v_slide_min),
    )


def table_friction(table: FrictionTable, v_slide) -> jax.Array:
    """μ_k(|V_s|) from the Chebyshev series ``table``, by Clenshaw's recurrence (no gather).

    The lookup speed is √(|V_s|² + v_floor² + V_EPS²); its log10 is mapped linearly from
    [log10 V_EPS, log10 50] to t ∈ [−1, 1] and clamped there (docs/model.md §2.8). Then
    b_n = b_{n+1} = 0, b_j = c_j + 2t·b_{j+1} − b_{j+2} for j = n−1 … 1, and
    μ = scale·(c_0 + t·b_1 − b_2).

    Deviation from the published model (docs/model.md §11.6; it floors at 1e-4 m/s only
    against log 0): below the friction peak (≈ 0.01–0.03 m/s) both the simplified model and
    Savkoor's law fall steeply towards zero speed (dμ/dv ≈ 500 s/m at 1e-4 m/s). Inside the
    tire that slope acts as a stiffness of thousands per second on the wheel spin as the
    car comes to rest, which makes fixed-step RK4 chatter there and the gradients through
    the stop meaningless. Flooring the lookup at v_floor = 0.02 m/s (default
    ``RoadParams.v_slide_min``) holds μ at its peak plateau for creeping contact, where the
    brush model's adhesion region carries the force anyway.

    Args:
        table: from :func:`build_friction_table`.
        v_slide: sliding speed magnitude [m/s], any shape; clamped to at most 50 m/s.

    Returns:
        μ (dimensionless) with the shape of ``v_slide``, multiplied by ``table.scale``.
    """
    v_slide = jnp.asarray(v_slide)
    return series_friction(table.coeffs, table.scale, lookup_floor2(table.v_floor),
                           v_slide * v_slide)  # fmt: skip


def lookup_floor2(v_floor):
    """v_floor² + V_EPS² [m²/s²]: what :func:`table_friction` adds to the squared sliding
    speed before the lookup (a parameter-only number: a time loop computes it once)."""
    return v_floor**2 + V_EPS**2


def series_friction(coeffs, scale, floor2, v2):
    """μ of the series ``coeffs`` × ``scale`` at the squared sliding speed ``v2`` [m²/s²]
    with the squared floor ``floor2`` (:func:`lookup_floor2`): the one evaluation of the
    closed form, used by :func:`table_friction` and by the vehicle's vector field (which
    has |V_s|² at hand and the parameter-only numbers packed).

    x = log10 √(v2 + floor2) mapped linearly from [log10 V_EPS, log10 50] to t ∈ [−1, 1]
    and clamped, then Clenshaw's recurrence: b_n = b_{n+1} = 0,
    b_j = (c_j − b_{j+2}) + 2t·b_{j+1} for j = n−1 … 1, μ = scale·((c_0 − b_2) + t·b_1).
    """
    c = coeffs
    n = c.shape[-1]
    x = jnp.log10(jnp.sqrt(v2 + floor2))
    t = (2.0 * x - (FRICTION_LOG10_V_MIN + FRICTION_LOG10_V_MAX)) / (
        FRICTION_LOG10_V_MAX - FRICTION_LOG10_V_MIN
    )
    t = jnp.clip(t, -1.0, 1.0)
    two_t = 2.0 * t
    b1 = jnp.zeros_like(t)  # b_{j+1}
    b2 = jnp.zeros_like(t)  # b_{j+2}
    # static unroll: XLA fuses it into one elementwise kernel. c_j − b_{j+2} is ready
    # before b_{j+1}: the dependency chain is one multiply-add per term, not three ops
    for j in range(n - 1, 0, -1):
        b1, b2 = (c[j] - b2) + two_t * b1, b1
    return scale * ((c[0] - b2) + t * b1)
