"""The 9-DOF vehicle: u, v, r, roll, pitch and four wheel spins (docs/model.md §4).

The equations of docs/model.md §4.2–4.8, written for one vehicle at one instant (batch with ``vmap``). The state
also carries the path (X, Y, ψ), the relaxation slips (docs/model.md §3.2), the lagged accelerations of
the load transfer (docs/model.md §4.3), and running integrals: wear, wheel path length, CG distance,
time in motion, and every energy term of the balance (docs/model.md §6).

Axes ISO 8855 (x forward, y left, z up); wheel order FL, FR, RL, RR.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._abs import abs_applied, abs_rate
from ._inputs import driver_inputs, ramp_rate
from ._pytree import pytree_dataclass
from ._friction import FrictionTable, lookup_floor2, series_friction
from ._params import static_loads
from ._tire import (
    bounded_slip,
    fiala_forces,
    friction_power,
    relaxation_speed,
    saturation_knots,
    slide_velocity,
    slip_relaxation_rate,
    soft_saturate,
    steady_slip,
)
from ._wear import deposit_per_metre, wear_rate

SPEED_EPS = 1e-3  # m/s, floor inside √(u² + v²) for distances and the stop gate
GATE_TIME = 0.01  # s, time constant of the one-way stop latch (see update_stop_gate)
# latch below this: the vehicle is frozen (every later step changes the state by less than
# this fraction of its rates), so a time loop may end there (loops with early exit)
GATE_DONE = 1e-13


@pytree_dataclass
class VehicleState:
    """State of the vehicle and its running integrals (scalars unless shape given).

    Attributes:
        u, v: body-frame longitudinal / lateral velocity [m/s].  r: yaw rate [rad/s].
        roll, roll_rate: φ [rad], φ̇ [rad/s].  pitch, pitch_rate: θ [rad], θ̇ [rad/s].
        omega: (4,) wheel spin [rad/s].
        x, y: CG position in the ground frame [m].  yaw: heading ψ [rad].
        slip_x, slip_y: (4,) relaxed theoretical slips [-].
        ax_lag, ay_lag: lagged accelerations used for load transfer [m/s²].
        wear: (4,) cumulative wear [kg].  path: (4,) wheel path length [m].
        distance: CG path length [m].  moving_time: ∫ gate dt, the stop time [s].
        e_brake, e_roll, e_aero, e_damp: energy dissipated by brakes, rolling resistance,
            aero drag and suspension damping [J].  e_fric: (4,) friction energy [J].
        e_nc: work of the non-conservative coupling terms of docs/model.md §4.5 [J].
        gate: the one-way stop latch in [0, 1] (1 while moving); the step scales every
            rate by it (:func:`apply_latch`) and advances it after the step
            (:func:`update_stop_gate`); it is not integrated.
        abs_release: (4,) brake torque the anti-lock modulator withholds from the driver's
            demand [N m] (docs/model.md §4.11); ``None`` (no leaf) unless the state was
            made for ``anti_lock=True``, so a run without ABS has exactly the leaves above.
    """

    u: jax.Array
    v: jax.Array
    r: jax.Array
    roll: jax.Array
    roll_rate: jax.Array
    pitch: jax.Array
    pitch_rate: jax.Array
    omega: jax.Array
    x: jax.Array
    y: jax.Array
    yaw: jax.Array
    slip_x: jax.Array
    slip_y: jax.Array
    ax_lag: jax.Array
    ay_lag: jax.Array
    wear: jax.Array
    path: jax.Array
    distance: jax.Array
    moving_time: jax.Array
    e_brake: jax.Array
    e_roll: jax.Array
    e_aero: jax.Array
    e_damp: jax.Array
    e_fric: jax.Array
    e_nc: jax.Array
    gate: jax.Array
    abs_release: jax.Array | None = None


def initial_state(params, v0, anti_lock: bool = False) -> VehicleState:
    """Initial state (docs/model.md §4.1): u = v0 [m/s], ω_i = v0/R_e, everything else zero.

    ``anti_lock`` (static bool, the manoeuvre's ``anti_lock``) adds the modulator's state
    ``abs_release`` = 0 N m (the demand passes unchanged at the onset)."""
    v0 = jnp.asarray(v0)
    z = jnp.zeros_like(v0)
    z4 = jnp.zeros((4,), v0.dtype)
    omega = jnp.full((4,), 1.0, v0.dtype) * v0 / params.vehicle.R_e
    return VehicleState(
        u=v0, v=z, r=z, roll=z, roll_rate=z, pitch=z, pitch_rate=z, omega=omega,
        x=z, y=z, yaw=z, slip_x=z4, slip_y=z4, ax_lag=z, ay_lag=z,
        wear=z4, path=z4, distance=z, moving_time=z,
        e_brake=z, e_roll=z, e_aero=z, e_damp=z, e_fric=z4, e_nc=z, gate=jnp.ones_like(v0),
        abs_release=z4 if anti_lock else None,
    )  # fmt: skip


def wheel_geometry(vehicle):
    """Wheel positions relative to the CG (x_i, y_i), each (4,) [m] (docs/model.md §4.2)."""
    a, b, tf, tr = vehicle.a, vehicle.b, vehicle.t_f, vehicle.t_r
    xs = jnp.stack([a, a, -b, -b])
    ys = jnp.stack([0.5 * tf, -0.5 * tf, 0.5 * tr, -0.5 * tr])
    return xs, ys


def normal_loads(vehicle, ax, ay):
    """Normal loads (4,) [N] with load transfer from accelerations ``ax``, ``ay`` (docs/model.md §4.3).

    Deviation from the published load transfer (docs/model.md §11.10): the lateral load transfer
    m a_y h / t is split between the axles by ``vehicle.lt_front_share`` χ_f (the front
    roll-stiffness share, docs/model.md §9.5) instead of the fixed b/L; χ_f = b/L reproduces
    the published split exactly. Per wheel: front ∓ m a_y h χ_f / t_f, rear ∓ m a_y h (1 − χ_f) / t_r.

    Floored smoothly at ``vehicle.fz_floor`` (no lift-off); Σ F_z = m g while no wheel is
    at the floor.
    """
    k = load_coefficients(vehicle)
    return _loads(ax, ay, k["fz0"], k["long"], k["lat"], vehicle.fz_floor, k["inv_floor"])


def load_coefficients(vehicle) -> dict:
    """The parameter-only numbers of :func:`normal_loads`: static loads ``fz0`` (4,), the
    load each wheel gains per m/s² of longitudinal (``long``, (4,)) and lateral (``lat``,
    (4,)) acceleration [N s²/m], and 1/floor ``inv_floor`` [1/N]."""
    m, h = vehicle.m, vehicle.h
    L = vehicle.a + vehicle.b
    share = vehicle.lt_front_share
    lon = m * h / (2 * L)
    lat_f = m * h * share / vehicle.t_f
    lat_r = m * h * (1.0 - share) / vehicle.t_r
    return dict(fz0=static_loads(vehicle), long=jnp.stack([-lon, -lon, lon, lon]),
                lat=jnp.stack([-lat_f, lat_f, -lat_r, lat_r]),
                inv_floor=1.0 / vehicle.fz_floor)  # fmt: skip


def _loads(ax, ay, fz0, k_long, k_lat, floor, inv_floor):
    raw = fz0 + (k_long * ax + k_lat * ay)
    return floor + floor * jax.nn.softplus((raw - floor) * inv_floor)


def resisting_torque(t_brake, t_roll, t_tire, omega, inertia, tau_lock, *, lock_gain=None):
    """Torque the brake and rolling resistance apply against a wheel's spin [N m]
    (docs/model.md §4.7): a regularised stick–slip (Karnopp) law.

    The brake can resist with at most its capacity T_cap = T_b + T_roll. The torque that
    would hold the wheel — cancel the tire's torque ``t_tire`` = −R_e F_x and bring the
    spin to rest with time constant τ_lock — is T_hold = t_tire + I_w ω/τ_lock. The applied
    torque is T_hold saturated (C¹, :func:`~twqd_jax._tire.soft_saturate`) at ±T_cap:

    * a spinning wheel (|T_hold| > T_cap) gets the full capacity against its spin, at any
      speed — the brake does not fade as the wheel slows;
    * a wheel the brake can hold (|T_hold| < T_cap: the brake torque exceeds the tire's)
      obeys ω̇ = −ω/τ_lock: it locks and stays locked, and the lock no longer sets a
      stiffness proportional to T_b (the rate is 1/τ_lock whatever the torque).

    ``lock_gain``: I_w/τ_lock [N m s], when computed already (``inertia`` and ``tau_lock``
    are not read).

    Returns:
        (T_res, brake share): the applied torque (sign of T_hold) and the share of it that
        is the brake's, T_b/T_cap (for the energy integrals).
    """
    if lock_gain is None:
        lock_gain = inertia / tau_lock
    t_cap = t_brake + t_roll
    t_hold = t_tire + omega * lock_gain
    mag = soft_saturate(jnp.abs(t_hold), t_cap)
    t_res = jnp.where(t_hold >= 0.0, mag, -mag)
    share = t_brake / jnp.maximum(t_cap, 1e-9)
    return t_res, share


# The vector field's parameter-only numbers, packed (docs/model.md §7.7): a time loop gets
# them as three small arrays computed once before it, instead of one loop input per
# derived number (XLA:CPU passes every input of a kernel separately; past 12 a kernel
# launch allocates), and nothing in the loop body combines parameters alone.
_SCALARS = (
    "inv_i_s", "ramp_rate", "floor", "inv_floor", "R_e", "eps_slip2", "bound", "bound_lo",
    "bound_hi", "bound_k", "v_r2", "inv_L_x", "inv_L_y", "aero", "a11", "a12", "a22",
    "inv_det", "pitch_k", "C_theta", "b11", "b12", "b22", "inv_det_r", "roll_k", "C_phi",
    "inv_I_z", "roll_res", "lock_gain", "inv_I_w", "inv_tau_z", "wear_a", "wear_b", "p_eps",
    "p_eps_b", "v_eps_dep2", "mu_scale", "mu_floor2", "ms_hp", "ms_hr",
)  # fmt: skip
_WHEEL_ROWS = ("xs", "ys", "fz0", "long", "lat", "c_x", "c_y", "front", "rear")
_SCALAR_AT = {n: i for i, n in enumerate(_SCALARS)}
_WHEEL_AT = {n: i for i, n in enumerate(_WHEEL_ROWS)}


@pytree_dataclass
class FieldConstants:
    """The parameter-only numbers of :func:`vector_field` (:func:`field_constants`):
    ``scalars`` (n,) and per-wheel ``wheels`` (m, 4), read by name as attributes, and the
    friction series ``coeffs`` (of the :class:`~twqd_jax.FrictionTable`)."""

    scalars: jax.Array
    wheels: jax.Array
    coeffs: jax.Array

    def __getattr__(self, name):
        if name in _SCALAR_AT:
            return self.scalars[..., _SCALAR_AT[name]]
        if name in _WHEEL_AT:
            return self.wheels[..., _WHEEL_AT[name], :]
        raise AttributeError(name)


def field_constants(params, table: FrictionTable, maneuver) -> FieldConstants:
    """Everything :func:`vector_field` needs that depends on neither the state nor the time:
    derived numbers of ``params``, the friction series of ``table`` and the manoeuvre's
    ramp rate, packed into a :class:`FieldConstants` (a time loop computes it once)."""
    veh, tire, rub = params.vehicle, params.tire, params.rubber
    ms, g, hp, hr = veh.m_s, veh.g, veh.h_p, veh.h_r
    a11, a12, a22 = veh.m, ms * hp, veh.I_y + ms * hp * hp
    b11, b12, b22 = veh.m, -ms * hr, veh.I_x + ms * hr * hr
    bound_lo, bound_hi, bound_k = saturation_knots(tire.slip_bound)
    loads = load_coefficients(veh)
    xs, ys = wheel_geometry(veh)
    fz0 = loads["fz0"]
    one, zero = jnp.ones_like(veh.m), jnp.zeros_like(veh.m)
    vals = dict(
        inv_i_s=1.0 / veh.i_s, ramp_rate=ramp_rate(maneuver.ramp_time), floor=veh.fz_floor,
        inv_floor=loads["inv_floor"], R_e=veh.R_e, eps_slip2=tire.eps_slip**2,
        bound=tire.slip_bound, bound_lo=bound_lo, bound_hi=bound_hi, bound_k=bound_k,
        v_r2=tire.v_r**2, inv_L_x=1.0 / tire.L_x, inv_L_y=1.0 / tire.L_y,
        aero=0.5 * veh.rho * veh.C_d * veh.A_f, a11=a11, a12=a12, a22=a22,
        inv_det=1.0 / (a11 * a22 - a12 * a12), pitch_k=ms * g * hp - veh.K_theta,
        C_theta=veh.C_theta, b11=b11, b12=b12, b22=b22,
        inv_det_r=1.0 / (b11 * b22 - b12 * b12), roll_k=ms * g * hr - veh.K_phi,
        C_phi=veh.C_phi, inv_I_z=1.0 / veh.I_z, roll_res=veh.f_r * veh.R_e,
        lock_gain=veh.I_w / tire.tau_lock, inv_I_w=1.0 / veh.I_w, inv_tau_z=1.0 / veh.tau_z,
        wear_a=rub.wear_a, wear_b=rub.wear_b, p_eps=rub.p_eps, p_eps_b=rub.p_eps**rub.wear_b,
        v_eps_dep2=rub.v_eps_deposit**2, mu_scale=table.scale,
        mu_floor2=lookup_floor2(table.v_floor), ms_hp=ms * hp, ms_hr=ms * hr,
    )  # fmt: skip
    rows = dict(
        xs=xs, ys=ys, fz0=fz0, long=loads["long"], lat=loads["lat"], c_x=tire.cx_coef * fz0,
        c_y=jnp.stack([tire.cy_coef_front] * 2 + [tire.cy_coef_rear] * 2) * fz0,
        front=jnp.stack([one, one, zero, zero]), rear=jnp.stack([zero, zero, one, one]),
    )  # fmt: skip
    dtype = jnp.result_type(*vals.values(), *rows.values())
    return FieldConstants(
        scalars=jnp.stack([jnp.asarray(vals[n], dtype) for n in _SCALARS], axis=-1),
        wheels=jnp.stack([jnp.asarray(rows[n], dtype) for n in _WHEEL_ROWS], axis=-2),
        coeffs=jnp.asarray(table.coeffs, dtype),
    )


def computed_once(*xs):
    """``xs`` (arrays of one shape) unchanged, computed once in a kernel of their own.

    XLA counts cos, sin, products and sums as cheap and recomputes them, with everything
    they are built from, inside every kernel that reads them: cos and sin of δ and of the
    heading (on a CPU a call per element, which also keeps those kernels from being
    vectorised) and the chassis accelerations, which every RK4 stage after them reads. A
    sum over a stacked axis is an operation XLA does not duplicate (an optimization
    barrier does not survive to its fusion pass); adding exact zeros (0·x) leaves every
    value as it is (x + 0 = x)."""
    stacked = jnp.stack([jnp.stack(xs), jnp.stack([0.0 * x for x in xs])])
    return tuple(jnp.sum(stacked, axis=0))


def derivatives(state: VehicleState, t, maneuver, params, table: FrictionTable):
    """The vector field of the moving vehicle: time derivative of the state and the
    per-wheel quantities at this instant (docs/model.md §4). The stop latch is not applied
    here: the step applies it (:func:`apply_latch`), so ``aux["wear_rate"]`` and
    ``aux["deposit"]`` are those of a moving wheel.

    :func:`vector_field` of :func:`field_constants` (a time loop computes the constants
    once, :func:`~twqd_jax.model_step`).

    Args:
        state: :class:`VehicleState`.  t: time since onset [s].
        maneuver: :class:`~twqd_jax.Maneuver`.  params: :class:`~twqd_jax.Params`.
        table: friction table of ``params`` (:func:`~twqd_jax._friction.build_friction_table`).

    Returns:
        (d_state, aux): ``d_state`` a :class:`VehicleState` of rates; ``aux`` a dict of
        per-wheel (4,) arrays ``fx``, ``fy`` (wheel frame) [N], ``fz`` [N], ``slip_ratio``,
        ``slip_angle`` [rad], ``mu``, ``friction_power`` [W], ``wear_rate`` [kg/s],
        ``deposit`` [kg/m], ``wheel_speed`` [m/s], ``brake_torque`` (the torque the brake
        system applies: the driver's demand, or with ``maneuver.anti_lock`` what the
        anti-lock modulator lets through) [N m], and the scalar ``gate``.
    """
    return vector_field(state, t, maneuver, field_constants(params, table, maneuver))


def vector_field(state: VehicleState, t, maneuver, k: FieldConstants):
    """:func:`derivatives` from the packed constants ``k`` (:func:`field_constants`):
    the equations of docs/model.md §4, every parameter-only number read from ``k``."""
    s = state
    # the driver's inputs at t (docs/model.md §4.2, §4.10): constants or Profiles, ramped
    steer, tb_f, tb_r = driver_inputs(maneuver, t, rate=k.ramp_rate)
    delta = steer * k.inv_i_s
    t_brake = tb_f * k.front + tb_r * k.rear

    # kinematics (docs/model.md §4.2): the front wheels steered by δ, the rear ones not
    # (cos and sin of the one angle, not of [δ, δ, 0, 0]: the same numbers, half the calls)
    xs, ys = k.xs, k.ys
    u_i = s.u - ys * s.r
    v_i = s.v + xs * s.r
    c_delta, s_delta = computed_once(jnp.cos(delta), jnp.sin(delta))
    cd = c_delta * k.front + k.rear
    sd = s_delta * k.front
    vx = u_i * cd + v_i * sd
    vy = -u_i * sd + v_i * cd
    if maneuver.anti_lock:  # static: runs without ABS trace none of this (docs/model.md §4.11)
        if s.abs_release is None:
            raise ValueError("anti_lock=True needs a state with the modulator's leaf: "
                             "initial_state(params, v0, anti_lock=True)")  # fmt: skip
        t_demand = t_brake
        t_brake = abs_applied(t_demand, s.abs_release)
    wheel_speed = jnp.sqrt(u_i * u_i + v_i * v_i + SPEED_EPS**2)

    # loads and slips
    fz = _loads(s.ax_lag, s.ay_lag, k.fz0, k.long, k.lat, k.floor, k.inv_floor)
    c_x, c_y = k.c_x, k.c_y
    v_sx, v_sy = slide_velocity(vx, vy, s.omega, k.R_e)
    # |V_s|², floored (finite gradient at 0): the friction lookup takes the square
    mu = series_friction(k.coeffs, k.mu_scale, k.mu_floor2, v_sx * v_sx + v_sy * v_sy + SPEED_EPS**2)
    inv_cap = 1.0 / (3.0 * mu * fz)  # 1/(3 μ F_z): the bound of the slips and the Fiala forces
    sx_ss, sy_ss = bounded_slip(
        *steady_slip(v_sx, v_sy, s.omega, k.R_e, k.eps_slip2), fz, inv_cap, c_x, c_y,
        k.bound, (k.bound_lo, k.bound_hi, k.bound_k),
    )  # fmt: skip
    # relaxation speed: the wheel's whole ground speed (deviation from the published |V_x|, docs/model.md §11.8, see
    # tire.slip_relaxation_rate), so a wheel sliding sideways builds its force
    v_relax = relaxation_speed(vx * vx + vy * vy + SPEED_EPS**2, k.v_r2)
    d_slip_x = slip_relaxation_rate(s.slip_x, sx_ss, v_relax, k.inv_L_x)
    d_slip_y = slip_relaxation_rate(s.slip_y, sy_ss, v_relax, k.inv_L_y)
    fx, fy = fiala_forces(s.slip_x, s.slip_y, fz, None, c_x, c_y, inv_cap=inv_cap)

    # body forces (docs/model.md §4.4) and equations of motion (docs/model.md §4.5–4.6)
    big_x = fx * cd - fy * sd
    big_y = fx * sd + fy * cd
    f_aero = k.aero * s.u * jnp.sqrt(s.u * s.u + SPEED_EPS**2)
    # [m, ms hp; ms hp, Iy + ms hp²] [ax; θ̈] = [ΣX − F_a; ms g hp θ − Kθ θ − Cθ θ̇]
    r1 = jnp.sum(big_x) - f_aero
    r2 = k.pitch_k * s.pitch - k.C_theta * s.pitch_rate
    ax = (k.a22 * r1 - k.a12 * r2) * k.inv_det
    pitch_acc = (k.a11 * r2 - k.a12 * r1) * k.inv_det
    # [m, −ms hr; −ms hr, Ix + ms hr²] [ay; φ̈] = [ΣY; ms g hr φ − Kφ φ − Cφ φ̇]
    q1 = jnp.sum(big_y)
    q2 = k.roll_k * s.roll - k.C_phi * s.roll_rate
    ay = (k.b22 * q1 - k.b12 * q2) * k.inv_det_r
    roll_acc = (k.b11 * q2 - k.b12 * q1) * k.inv_det_r
    r_dot = jnp.sum(xs * big_y - ys * big_x) * k.inv_I_z
    ax, ay, pitch_acc, roll_acc, r_dot = computed_once(ax, ay, pitch_acc, roll_acc, r_dot)
    u_dot = ax + s.v * s.r
    v_dot = ay - s.u * s.r

    # wheels (docs/model.md §4.7)
    t_tire = -(k.R_e * fx)
    t_res, brake_share = resisting_torque(t_brake, k.roll_res * fz, t_tire, s.omega, None, None,
                                          lock_gain=k.lock_gain)  # fmt: skip
    omega_dot = (t_tire - t_res) * k.inv_I_w
    if maneuver.anti_lock:  # the modulator's rate (docs/model.md §4.11)
        d_release = abs_rate(t_demand, s.abs_release, vx, s.omega, u_dot, omega_dot, k.R_e)
    else:  # a state made for ABS run without it: the modulator's leaf stays as it is
        d_release = None if s.abs_release is None else jnp.zeros_like(s.abs_release)

    # path (docs/model.md §4.8), wear (docs/model.md §3.4–5.4), energy terms (docs/model.md §6)
    cy, sy = computed_once(jnp.cos(s.yaw), jnp.sin(s.yaw))
    power = friction_power(fx, fy, v_sx, v_sy)
    w_rate = wear_rate(power, None, coefficients=(k.wear_a, k.wear_b, k.p_eps, k.p_eps_b))
    speed = jnp.sqrt(s.u * s.u + s.v * s.v + SPEED_EPS**2)

    d = VehicleState(
        u=u_dot, v=v_dot, r=r_dot, roll=s.roll_rate, roll_rate=roll_acc,
        pitch=s.pitch_rate, pitch_rate=pitch_acc, omega=omega_dot,
        x=s.u * cy - s.v * sy, y=s.u * sy + s.v * cy, yaw=s.r,
        slip_x=d_slip_x, slip_y=d_slip_y,
        ax_lag=(ax - s.ax_lag) * k.inv_tau_z, ay_lag=(ay - s.ay_lag) * k.inv_tau_z,
        wear=w_rate, path=wheel_speed, distance=speed, moving_time=jnp.ones_like(speed),
        e_brake=jnp.sum(brake_share * t_res * s.omega),
        e_roll=jnp.sum((1.0 - brake_share) * t_res * s.omega),
        e_aero=f_aero * s.u,
        e_damp=k.C_theta * s.pitch_rate**2 + k.C_phi * s.roll_rate**2,
        e_fric=power,
        e_nc=k.ms_hp * s.pitch_rate * s.v * s.r + k.ms_hr * s.roll_rate * s.u * s.r,
        gate=jnp.zeros_like(speed), abs_release=d_release,
    )  # fmt: skip
    eps2 = k.eps_slip2
    slip_ratio = -v_sx / jnp.sqrt(vx * vx + eps2)
    slip_angle = jnp.arctan2(vy, jnp.sqrt(vx * vx + eps2))
    aux = dict(
        fx=fx, fy=fy, fz=fz, slip_ratio=slip_ratio, slip_angle=slip_angle, mu=mu,
        friction_power=power, wear_rate=w_rate,
        deposit=deposit_per_metre(w_rate, wheel_speed, None, v_eps2=k.v_eps_dep2),
        wheel_speed=wheel_speed, brake_torque=t_brake, gate=s.gate,
    )  # fmt: skip
    return d, aux


def apply_latch(rates: VehicleState, aux: dict, gate):
    """The stop latch as an event of the step (docs/model.md §7.2): the rates of every
    state and the friction power, wear rate and deposit of ``aux`` scaled by the latch
    ``gate`` ∈ [0, 1]
    (1 while moving, 0 once stopped), which the vehicle field itself does not know.
    Returns ``(rates, aux)``."""
    rates = jax.tree_util.tree_map(lambda x: gate * x, rates)
    aux = dict(aux, friction_power=gate * aux["friction_power"], wear_rate=gate * aux["wear_rate"],
               deposit=gate * aux["deposit"], gate=gate)  # fmt: skip
    return rates, aux


def update_stop_gate(state: VehicleState, params, dt) -> VehicleState:
    """Advance the one-way stop latch over a step of ``dt`` [s] (docs/model.md §7).

    ℓ ← ℓ · exp(dt/τ_g · log σ((|V| − v_stop)/v_gate)), τ_g = 10 ms. While the speed is well
    above v_stop the factor is 1 to machine precision; below it the latch decays to 0 within
    a few τ_g and, being one-way, never reopens. (A memoryless gate σ(·) does reopen: the
    relaxed tire forces persist for L/v_r ≈ 3 s after the stop and push the car backwards
    through the gate's residual, which lengthened a locked-wheel stop by ~0.8 m.) The update
    is smooth, so stop time and distance stay differentiable.
    """
    veh = params.vehicle
    speed = jnp.sqrt(state.u**2 + state.v**2 + SPEED_EPS**2)
    log_open = jax.nn.log_sigmoid((speed - veh.v_stop) / veh.v_gate)
    return state.replace(gate=state.gate * jnp.exp(dt / GATE_TIME * log_open))


def mechanical_energy(state: VehicleState, params) -> jax.Array:
    """Kinetic plus stored energy of the model [J] (docs/model.md §6.1).

    ½m(u² + v²) + ½I_z r² + ½(I_y + m_s h_p²)θ̇² + ½(I_x + m_s h_r²)φ̇² + m_s h_p θ̇ u
    − m_s h_r φ̇ v + ½ΣI_w ω² + ½(K_θ − m_s g h_p)θ² + ½(K_φ − m_s g h_r)φ².
    """
    veh = params.vehicle
    s = state
    ms, hp, hr, g = veh.m_s, veh.h_p, veh.h_r, veh.g
    kin = (
        0.5 * veh.m * (s.u**2 + s.v**2)
        + 0.5 * veh.I_z * s.r**2
        + 0.5 * (veh.I_y + ms * hp**2) * s.pitch_rate**2
        + 0.5 * (veh.I_x + ms * hr**2) * s.roll_rate**2
        + ms * hp * s.pitch_rate * s.u
        - ms * hr * s.roll_rate * s.v
        + 0.5 * veh.I_w * jnp.sum(s.omega**2, axis=-1)
    )
    stored = (
        0.5 * (veh.K_theta - ms * g * hp) * s.pitch**2 + 0.5 * (veh.K_phi - ms * g * hr) * s.roll**2
    )
    return kin + stored
