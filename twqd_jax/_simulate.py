"""The vehicle's step, :func:`simulate` and its result :class:`Trajectory` (docs/model.md §7)."""

from __future__ import annotations

import dataclasses
import functools
import math
import types
from collections import OrderedDict

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jax.flatten_util import ravel_pytree

from ._inputs import PROFILE_FIELDS, Profile, input_anchor_terms
from ._maneuver import Maneuver, check_maneuver
from ._pytree import pytree_dataclass
from ._summary import SPIN_SIDESLIP, SPIN_YAW, all_finite, sideslip_series, stopped_at
from ._friction import FrictionTable, build_friction_table
from ._integrate import run_steps, rk4, steps_bucket
from ._vehicle import (
    GATE_DONE,
    VehicleState,
    apply_latch,
    derivatives,
    field_constants,
    initial_state,
    mechanical_energy,
    update_stop_gate,
    vector_field,
)

DEFAULT_DT = 5e-3
"""Default RK4 step [s], chosen by accuracy (docs/model.md §7.1): stopping distance, stop time,
per-wheel wear and the deposit profile of the benchmark cases, locks and spins included,
stay within 0.1% of a 0.25 ms run (measured ≤ 1.5e-4)."""
MAX_STEPS = 2_000_000
MAX_AUTO_DURATION = 300.0  # s, longest horizon duration=None will choose


@pytree_dataclass
class Trajectory:
    """Result of :func:`simulate`: time series on n = steps + 1 points, then summaries.

    Time series, shape (n,): ``t`` [s], ``x``, ``y`` CG position [m], ``yaw`` [rad],
    ``u``, ``v`` body velocity [m/s], ``yaw_rate`` [rad/s], ``roll``, ``pitch`` [rad],
    ``moving`` (the stop gate, 1 while moving, 0 once stopped).

    Per wheel, shape (n, 4), order FL, FR, RL, RR: ``omega`` [rad/s], ``fx``, ``fy`` (wheel
    frame) and ``fz`` [N], ``slip_ratio`` [-], ``slip_angle`` [rad], ``mu`` [-],
    ``friction_power`` [W], ``wear_rate`` [kg/s], ``wear`` (cumulative) [kg],
    ``path_length`` [m], ``deposit`` (rubber per metre of the wheel's path) [kg/m],
    ``brake_torque`` (the torque the brake system applies to the wheel: the driver's
    ramped demand, or with ``anti_lock`` what the anti-lock modulator lets through; a
    locked wheel's brake holds it with less) [N m].

    Scalars: ``stop_time`` [s], ``stopping_distance`` (CG path) [m], ``max_sideslip``
    [rad], ``spun`` (bool: turned > 45° or sideslip > 10°), ``stopped`` (bool: the speed
    fell below the stop speed within the horizon) and ``finite`` (bool: every value of the
    run is finite — the run's status, which also holds under ``jit``/``vmap`` where no
    Python check can run; a non-finite run is neither ``spun`` nor ``stopped``). ``final`` is the last
    :class:`~twqd_jax._vehicle.VehicleState` (energy integrals included) and
    ``initial_energy`` [J] the mechanical energy at t = 0.
    """

    t: jax.Array
    x: jax.Array
    y: jax.Array
    yaw: jax.Array
    u: jax.Array
    v: jax.Array
    yaw_rate: jax.Array
    roll: jax.Array
    pitch: jax.Array
    moving: jax.Array
    omega: jax.Array
    fx: jax.Array
    fy: jax.Array
    fz: jax.Array
    slip_ratio: jax.Array
    slip_angle: jax.Array
    mu: jax.Array
    friction_power: jax.Array
    wear_rate: jax.Array
    wear: jax.Array
    path_length: jax.Array
    deposit: jax.Array
    brake_torque: jax.Array
    stop_time: jax.Array
    stopping_distance: jax.Array
    max_sideslip: jax.Array
    spun: jax.Array
    stopped: jax.Array
    finite: jax.Array
    final: VehicleState
    initial_energy: jax.Array


def model_step(maneuver, params, table, *, stage_loop: bool = False, hold=()):
    """The vehicle's step ``step(state, t, dt) -> (new state, aux at state)``
    (docs/model.md §7.2): one :func:`~twqd_jax._integrate.rk4` step of the vector field
    :func:`~twqd_jax.derivatives` with the stop latch applied as an event of the step —
    the latch (held over the step) scales the step's rates (:func:`apply_latch`) and is
    advanced after it (:func:`update_stop_gate`).

    Args:
        maneuver, params, table: the inputs of :func:`~twqd_jax.derivatives`.
        stage_loop: RK4 stages in an inner loop (see :func:`~twqd_jax._integrate.rk4`).
        hold: names of state leaves not integrated (their rates set to zero, so XLA drops
            their part of every stage), for callers that read none of them: the
            reconstruction holds position, heading, wear and energy integrals, on which
            the deposit along the marks does not depend.
    """

    # once per run: the parameter-only numbers, packed; the barrier keeps XLA from
    # unpacking them into one loop input per number (docs/model.md §7.7)
    consts = jax.lax.optimization_barrier(field_constants(params, table, maneuver))

    def field(t, y):
        rates, aux = apply_latch(*vector_field(y, t, maneuver, consts), y.gate)
        if hold:
            rates = rates.replace(**{n: jnp.zeros_like(getattr(rates, n)) for n in hold})
        return rates, aux

    def step(state, t, dt):
        new, aux = rk4(field, state, t, dt, stage_loop=stage_loop)
        return update_stop_gate(new, params, dt), aux

    return step


def rk4_step(state, t, dt, maneuver, params, table, *, stage_loop: bool = False, hold=()):
    """One step of :func:`model_step` of size ``dt`` [s]: (new state, aux at ``state``)."""
    return model_step(maneuver, params, table, stage_loop=stage_loop, hold=hold)(state, t, dt)


def _series(state: VehicleState, aux: dict) -> dict:
    return dict(
        x=state.x, y=state.y, yaw=state.yaw, u=state.u, v=state.v, yaw_rate=state.r,
        roll=state.roll, pitch=state.pitch, moving=aux["gate"], omega=state.omega,
        fx=aux["fx"], fy=aux["fy"], fz=aux["fz"], slip_ratio=aux["slip_ratio"],
        slip_angle=aux["slip_angle"], mu=aux["mu"], friction_power=aux["friction_power"],
        wear_rate=aux["wear_rate"], wear=state.wear, path_length=state.path,
        deposit=aux["deposit"], brake_torque=aux["brake_torque"],
    )  # fmt: skip


def still_moving(state, axis_name=None):
    """Whether a time loop must go on: the stop latch is above
    :data:`~twqd_jax._vehicle.GATE_DONE` (a NaN run counts as stopped). With ``axis_name``
    (an enclosing ``vmap`` axis) the answer is shared by the batch — true while any member
    moves — so a ``while_loop`` under that vmap keeps one unbatched trip count."""
    moving = (state.gate > GATE_DONE).astype(jnp.int32)
    if axis_name is not None:
        moving = jax.lax.pmax(moving, axis_name)
    return moving > 0


def carry_anchor(maneuver, table):
    """A zero that depends on every manoeuvre field and the friction scale. Added to a
    time loop's initial carry, it gives every leaf the tangent and batch structure it will
    have after one step, so ``jvp``/``vmap`` of nested loops need no fixpoint re-traces of
    the right-hand side (tracing the reconstruction's solver: 6.4 → 1.0 s). A
    :class:`~twqd_jax.Profile` contributes the sums over its knots (the anchor keeps the
    shape of a scalar input)."""
    return 0.0 * (sum(input_anchor_terms(maneuver)) + table.scale)


def _simulate_impl(params, maneuver, table, dt, n_steps, limit=None, *,
                   stage_loop: bool = False):  # fmt: skip
    """The jitted body of :func:`simulate` (static ``n_steps``; ``stage_loop`` as in
    :func:`model_step`: :func:`_simulate_core` takes its derivatives with it). With a
    traced ``limit`` ≤ ``n_steps`` the run ends there and the rows after it hold its
    final state (:func:`~twqd_jax._integrate.run_steps`; :func:`simulate` trims them).

    The time loop (:func:`~twqd_jax._integrate.run_steps` in reverse mode: blocks of
    steps, those after the stop skipped) stores only the state per step (one packed row);
    the per-wheel quantities of the series (forces, slips, μ, friction power, wear rate,
    deposit) are those of the latched vector field at each stored state, recomputed after
    the loop in one vectorised pass over all rows: the same numbers as the loop's own
    first RK4 stage, without writing ~110 floats per step from inside the loop (≈ 2×
    faster). Every transformation passes through (jvp, vjp/grad, vmap).
    """
    if table is None:
        table = build_friction_table(params.road, params.rubber)
    s0 = initial_state(params, maneuver.v0, anti_lock=maneuver.anti_lock)
    _, unravel = ravel_pytree(s0)
    final, _, rows, _ = run_steps(
        model_step(maneuver, params, table, stage_loop=stage_loop), s0, n_steps, dt,
        moving=still_moving, record=lambda state, aux: ravel_pytree(state)[0], reverse=True,
        small_body=not stage_loop,  # the values path (the derivatives' is slower with it)
        limit=limit,
    )  # fmt: skip
    states = jax.vmap(unravel)(rows)
    t = jnp.arange(n_steps + 1, dtype=dt.dtype) * dt

    def latched(state, tk):
        return apply_latch(*derivatives(state, tk, maneuver, params, table), state.gate)

    _, aux = jax.vmap(latched)(states, t)
    series = _series(states, aux)
    beta = sideslip_series(series["u"], series["v"])
    max_sideslip = jnp.max(beta)
    spun = (jnp.max(jnp.abs(series["yaw"])) > SPIN_YAW) | (max_sideslip > SPIN_SIDESLIP)
    finite = all_finite((final, series))
    return Trajectory(
        t=t, **series, stop_time=final.moving_time, stopping_distance=final.distance,
        max_sideslip=max_sideslip, spun=spun & finite,
        stopped=stopped_at(final, params.vehicle) & finite, finite=finite,
        final=final, initial_energy=mechanical_energy(s0, params),
    )  # fmt: skip


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def _simulate_core(params, maneuver, table, dt, n_steps, limit):
    """:func:`_simulate_impl` whose values come from the four inlined RK4 stages and whose
    derivatives (``jvp``, ``jacfwd``, ``grad``: reverse mode transposes this rule) from
    the program with the stages in an inner loop, one copy of the vector field. The two
    agree to rounding. Measured (``python -m benchmarks.derivatives``, paper case at
    2 ms, float64, 2 cores): ``jit(jacfwd)`` over 4 inputs compiles in 6.8 s and runs in
    0.12 s against 33.0 s and 0.37 s with the stages inlined throughout, ``jit(grad)``
    of one wear compiles in 10.7 s against 39.1 s; values run as fast as before
    (docs/model.md §7.7). ``limit``: the horizon in steps (an int32 array), ``n_steps``
    the static loop length (:func:`~twqd_jax.steps_bucket`)."""
    return _simulate_impl(params, maneuver, table, dt, n_steps, limit)


def _simulate_core_jvp(n_steps, primals, tangents):
    # only the inputs that carry a tangent are differentiated: the others (symbolic zeros)
    # are closed over, so the tangent program holds no products with zero tangents
    leaves, tree = jax.tree_util.tree_flatten(primals)
    zero = lambda t: isinstance(t, SymbolicZero)  # noqa: E731
    tleaves = jax.tree_util.tree_leaves(tangents, is_leaf=zero)
    live = [not zero(t) for t in tleaves]

    def impl(*xs):
        it = iter(xs)
        full = [next(it) if keep else x for x, keep in zip(leaves, live)]
        params, maneuver, table, dt, limit = tree.unflatten(full)
        return _simulate_impl(params, maneuver, table, dt, n_steps, limit, stage_loop=True)

    return jax.jvp(impl, [x for x, keep in zip(leaves, live) if keep],
                   [t for t, keep in zip(tleaves, live) if keep])  # fmt: skip


_simulate_core.defjvp(_simulate_core_jvp, symbolic_zeros=True)


_simulate_jit = jax.jit(_simulate_core, static_argnums=(4,))

# the fields of a Trajectory that are not time series (simulate trims the others)
_SUMMARY_FIELDS = ("stop_time", "stopping_distance", "max_sideslip", "spun", "stopped",
                   "finite", "final", "initial_energy")


def trim_series(traj: Trajectory, n_steps: int, axis: int = 0) -> Trajectory:
    """The first ``n_steps + 1`` rows (along ``axis``: 1 for a batch of trajectories) of
    every time series of ``traj``: a run of a longer compiled loop ended at ``n_steps``
    (:func:`~twqd_jax.steps_bucket`), whose rows after it only repeat its final state."""
    keep = (slice(None),) * axis + (slice(0, n_steps + 1),)
    cut = {f.name: getattr(traj, f.name)[keep] for f in dataclasses.fields(traj)
           if f.name not in _SUMMARY_FIELDS}  # fmt: skip
    return dataclasses.replace(traj, **cut)


# one dispatch for the ~23 slices (a small program per horizon, compiled in milliseconds)
_trim_jit = jax.jit(trim_series, static_argnums=(1, 2))


# ---------------------------------------------------------------------------------------
# boundary checks and helpers (plain Python, before any tracing)
# ---------------------------------------------------------------------------------------
def _is_concrete(tree) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def check_dt(dt) -> None:
    """``dt`` must be a finite step in (0, 0.01] s."""
    if isinstance(dt, jax.core.Tracer):
        raise ValueError("dt must be a concrete number of seconds, not a traced value")
    dtf = float(dt)
    if not (math.isfinite(dtf) and 0.0 < dtf <= 0.01):
        raise ValueError(f"dt must be in (0, 0.01] s, got {dt}")


def brake_deceleration(vehicle, brake_torque_front, brake_torque_rear):
    """Deceleration [m/s²] the brake torques [N m per wheel] would give if the tires
    carried them: 2 (T_front + T_rear) / (R_e m) (two wheels per axle; NumPy or JAX)."""
    return 2.0 * (brake_torque_front + brake_torque_rear) / (vehicle.R_e * vehicle.m)


def brake_torque_for(vehicle, deceleration):
    """Total torque T_front + T_rear [N m, one wheel of each axle] that gives the
    ``deceleration`` [m/s²] of :func:`brake_deceleration` (its inverse)."""
    return 0.5 * deceleration * vehicle.R_e * vehicle.m


def stop_time_estimates(params, maneuver) -> np.ndarray:
    """Conservative stop-time estimates [s] per scenario, from concrete values.

    Any field of ``maneuver`` and any parameter leaf may be batched (N,): deceleration is
    the smaller of the brake-limited one (:func:`brake_deceleration`) and 1.1 g times
    ``road.mu_scale`` (capped at 1), plus rolling resistance; the estimate adds 30% and the
    ramp. Returns an array of the broadcast batch shape (0-d for scalars).

    A brake torque given as a :class:`~twqd_jax.Profile`: the estimate is the time at
    which the integral of that deceleration along the history (the knots interpolated,
    the last value held) reaches 1.3 v0, plus the ramp — for constants the same number.
    A history that releases the brake early gives a long (rolling-resistance) estimate:
    conservative, as the horizon must be.
    """
    if any(isinstance(getattr(maneuver, n), Profile) for n in PROFILE_FIELDS[1:]):
        return _profile_stop_times(params, maneuver)
    veh = params.vehicle
    f = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    g = f(veh.g)
    # float64 copies of the two leaves (a veh.replace would re-run the parameter checks)
    decel_brake = brake_deceleration(
        types.SimpleNamespace(R_e=f(veh.R_e), m=f(veh.m)),
        f(maneuver.brake_torque_front), f(maneuver.brake_torque_rear),
    )  # fmt: skip
    mu_scale = np.minimum(f(params.road.mu_scale), 1.0)
    decel = np.minimum(decel_brake, 1.1 * g * mu_scale) + f(veh.f_r) * g
    return 1.3 * f(maneuver.v0) / np.maximum(decel, 1e-6) + f(maneuver.ramp_time)


def _profile_stop_times(params, maneuver) -> np.ndarray:
    """:func:`stop_time_estimates` when a brake torque is a Profile (concrete values)."""
    veh = params.vehicle
    f = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    front, rear = maneuver.brake_torque_front, maneuver.brake_torque_rear

    def knots(x):  # (times (.., k), values (.., k)); a constant is one knot at t = 0
        if isinstance(x, Profile):
            return f(x.times), f(x.values)
        return np.zeros(np.shape(x) + (1,)), f(x)[..., None]

    (tf, vf), (tr, vr) = knots(front), knots(rear)
    scal = [f(veh.g), f(veh.R_e), f(veh.m), f(veh.f_r), np.minimum(f(params.road.mu_scale), 1.0),
            f(maneuver.v0), f(maneuver.ramp_time)]  # fmt: skip
    shape = np.broadcast_shapes(*(x.shape for x in scal), tf.shape[:-1], vf.shape[:-1],
                                tr.shape[:-1], vr.shape[:-1])  # fmt: skip
    n = int(np.prod(shape))
    flat = lambda x: np.broadcast_to(x, shape).reshape(n)  # noqa: E731
    flat_k = lambda x: np.broadcast_to(x, shape + x.shape[-1:]).reshape(n, x.shape[-1])  # noqa: E731
    g, r_e, m, f_r, mu, v0, ramp = (flat(x) for x in scal)
    tf, vf, tr, vr = flat_k(tf), flat_k(vf), flat_k(tr), flat_k(vr)
    out = np.empty(n)
    sub = np.linspace(0.0, 1.0, 33)
    for j in range(n):
        nodes = np.union1d(np.concatenate([[0.0], tf[j], tr[j]]), [])
        t = np.unique(np.concatenate([a + (b - a) * sub for a, b in zip(nodes[:-1], nodes[1:])]
                                     or [nodes]))  # fmt: skip

        def decel(tt):
            tq = np.interp(tt, tf[j], vf[j]) + np.interp(tt, tr[j], vr[j])
            return np.minimum(2.0 * tq / (r_e[j] * m[j]), 1.1 * g[j] * mu[j]) + f_r[j] * g[j]

        d = decel(t)
        speed_lost = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(t))])
        need = 1.3 * v0[j]
        if speed_lost[-1] >= need:
            t_stop = float(np.interp(need, speed_lost, t))
        else:
            t_stop = t[-1] + (need - speed_lost[-1]) / max(float(d[-1]), 1e-6)
        out[j] = t_stop + ramp[j]
    return out.reshape(shape)


def estimate_stop_time(params, maneuver) -> float:
    """The largest :func:`stop_time_estimates` of a (possibly batched) input [s]."""
    return float(np.max(stop_time_estimates(params, maneuver)))


def horizon(params, maneuver) -> float:
    """Horizon [s] for concrete values: the stop estimate plus 1 s, rounded up to whole
    seconds (so nearby manoeuvres share a compiled loop), at most 300 s."""
    return float(min(MAX_AUTO_DURATION, math.ceil(estimate_stop_time(params, maneuver) + 1.0)))


def default_duration(params, maneuver) -> float:
    """Horizon [s] used by ``simulate(duration=None)`` (:func:`horizon`); needs concrete
    values."""
    if not _is_concrete((maneuver, params.vehicle, params.road)):
        raise ValueError(
            "duration=None needs concrete manoeuvre values to choose the horizon; pass "
            "duration= (s) when simulate is traced (jit, vmap, grad)"
        )
    return horizon(params, maneuver)


def _as_dtype(tree, dtype):
    """Every leaf as a non-weak array of ``dtype``: concrete numbers as NumPy arrays (a
    jitted call takes them as it takes device arrays, the same compiled program, without
    a dispatch per leaf: 10–30 µs a leaf otherwise), device arrays of that dtype as they
    are, traced values through ``jnp.asarray``."""
    np_dtype = np.dtype(dtype)

    def one(x):
        if isinstance(x, (float, int, np.ndarray, np.generic)):
            return np.asarray(x, dtype=np_dtype)
        if isinstance(x, jax.Array) and not isinstance(x, jax.core.Tracer):
            if x.dtype == np_dtype and not x.weak_type:
                return x
        return jnp.asarray(x, dtype=dtype)

    return jax.tree_util.tree_map(one, tree)


_TABLE_CACHE: OrderedDict = OrderedDict()  # the leaves' values -> table
_TABLE_BY_ID: OrderedDict = OrderedDict()  # ids of device-array leaves -> (the leaves, table)
_TABLE_CACHE_SIZE = 32
_build_table_jit = jax.jit(build_friction_table)


def _remember(cache: OrderedDict, key, value):
    """Put ``value`` under ``key``, the least recently used entry dropped past the size."""
    cache[key] = value
    cache.move_to_end(key)
    if len(cache) > _TABLE_CACHE_SIZE:
        cache.popitem(last=False)
    return value


def friction_table(params) -> FrictionTable:
    """The friction table of ``params`` (cached for concrete values; traced otherwise).

    The cache is keyed by the leaves' values; when every leaf is a device array (immutable,
    as in :func:`~twqd_jax.default_params`) the very same leaves are first looked up by
    identity, which needs no copy to the host (≈ 0.2 ms a call otherwise). The entry holds
    the leaves themselves, so their ids cannot be reused while it is kept."""
    road, rubber = params.road, params.rubber
    leaves = jax.tree_util.tree_leaves((road, rubber))
    ids = None
    if all(isinstance(x, jax.Array) and not isinstance(x, jax.core.Tracer) for x in leaves):
        ids = (road.model,) + tuple(id(x) for x in leaves)
        if ids in _TABLE_BY_ID:
            return _remember(_TABLE_BY_ID, ids, _TABLE_BY_ID[ids])[1]
    if not _is_concrete((road, rubber)) or any(np.ndim(x) for x in leaves):
        return build_friction_table(road, rubber)
    key = (road.model, str(jnp.result_type(road.q0)), tuple(float(x) for x in leaves))
    table = _TABLE_CACHE[key] if key in _TABLE_CACHE else _build_table_jit(road, rubber)
    _remember(_TABLE_CACHE, key, table)
    if ids is not None:
        _remember(_TABLE_BY_ID, ids, (tuple(leaves), table))
    return table


def n_steps_for(duration, dt) -> int:
    """Number of fixed steps covering ``duration`` [s] at ``dt`` [s] (validated)."""
    if isinstance(duration, jax.core.Tracer):
        raise ValueError("duration must be a concrete number of seconds")
    d = float(duration)
    if not (math.isfinite(d) and d > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration}")
    n = int(math.ceil(d / float(dt) - 1e-9))
    if n > MAX_STEPS:
        raise ValueError(f"duration/dt gives {n} steps; at most {MAX_STEPS} are allowed")
    return n


def simulate(params, maneuver: Maneuver, *, dt: float = DEFAULT_DT, duration=None) -> Trajectory:
    """Simulate one manoeuvre from brake/steer onset to rest with fixed-step RK4.

    The loop is a ``jax.lax.scan`` of ``ceil(duration/dt)`` steps, compiled for the
    bucket of horizons that holds it (:func:`~twqd_jax.steps_bucket`: at 5 ms every
    duration in 4.05–8 s shares one program) and trimmed to its own length; a smooth
    one-way gate on the speed √(u² + v²) freezes the vehicle below
    ``params.vehicle.v_stop`` (0.1 m/s), so shapes stay static and the stop time and
    distance are differentiable; blocks of steps after the vehicle is frozen are skipped
    (see ``_simulate_impl``), so a long horizon costs little. Jitted: new parameter or
    manoeuvre values of the same shapes reuse the compiled loop.

    Args:
        params: :class:`~twqd_jax.Params` (e.g. :func:`~twqd_jax.default_params`).
        maneuver: :class:`Maneuver` (m/s, rad of steering wheel, N m per wheel, s).
        dt: step [s], in (0, 0.01]; default :data:`DEFAULT_DT` = 5 ms, chosen by accuracy
            (docs/model.md §7.1).
        duration: horizon [s]; ``None`` picks one long enough to stop (an estimate in
            whole seconds, doubled until the run has stopped, at most 300 s; needs
            concrete manoeuvre values: pass it explicitly under ``jit``/``vmap``/``grad``).

    Returns:
        :class:`Trajectory` with n = ceil(duration/dt) + 1 samples.

    Raises:
        ValueError: a manoeuvre value out of range or NaN, a bad ``dt`` or ``duration``.

    Example:
        >>> import twqd_jax as tj
        >>> traj = tj.simulate(tj.default_params(), tj.Maneuver(20.0, -1.5, 700.0, 450.0))
        >>> float(traj.wear[-1, 0]) > 0
        True
    """
    check_maneuver(maneuver)
    check_dt(dt)
    auto = duration is None
    if auto:
        duration = default_duration(params, maneuver)
    dtype = jnp.result_type(params.vehicle.m)
    # one dtype, no weak types: a leaf replaced by a Python float must not recompile
    params = _as_dtype(params, dtype)
    maneuver = _as_dtype(maneuver, dtype)
    table = friction_table(params)
    while True:
        n_steps = n_steps_for(duration, dt)
        # one compiled loop per bucket of horizons (steps_bucket), run to this one
        traj = _simulate_jit(params, maneuver, table, np.asarray(dt, np.dtype(dtype)),
                             steps_bucket(n_steps), np.int32(n_steps))
        traj = _trim_jit(traj, n_steps, 0)
        # the horizon estimate can fall short (e.g. locked wheels on a slippery road):
        # double it until every scenario has stopped
        if not auto or duration >= MAX_AUTO_DURATION or bool(np.all(traj.stopped)):
            return traj
        duration = min(2 * duration, MAX_AUTO_DURATION)
