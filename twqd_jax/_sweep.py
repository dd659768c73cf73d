"""Batched execution of many scenarios: :func:`sweep` (docs/model.md §9.6).

:func:`sweep` runs a batched :class:`~twqd_jax.Maneuver` — and, optionally, parameter
leaves with a leading batch axis such as ``road.mu_scale`` or ``road.h_rms`` — through
the same step and time loop as :func:`~twqd_jax.simulate`, vectorised with ``jax.vmap``
and sharded over every local JAX device when more than one is present.

By default it uses a *summary-only* run: the time loop's carry holds the vehicle state
plus running maxima (wear differences, yaw rate, sideslip, yaw angle), so a scenario costs
a few hundred bytes whatever its length. Scenarios are run as a *work queue*: a fixed
number of slots (``batch_size``) is advanced in segments of at most K steps (K planned
from the stop-time estimates, :func:`plan_segments`; :func:`segment_run`, the driver
:func:`~twqd_jax._integrate.run_steps` continuing from the carried state); between
segments the scenarios that have stopped (or reached the horizon, or turned non-finite)
leave their slot and not-yet-started scenarios take it, longest estimated stop first. One
compiled segment function serves the whole sweep, and a slow scenario holds only its own
slot, not a whole chunk. ``full_series=True`` returns every time series as a batched
:class:`~twqd_jax.Trajectory` instead (memory ∝ steps × scenarios; memory-bounded chunks).

The steering-wheel angle and brake torques may be :class:`~twqd_jax.Profile` histories
(shared, or one per scenario with the same knot count) and ``anti_lock=True`` runs every
scenario with ABS (docs/model.md §9.6, "Input histories and ABS"); the knots travel in a
slot's input row like any other field.

A scenario whose integration produces a non-finite value is flagged (``finite`` is
False) and kept out of the reductions of :meth:`SweepResult.describe`; the other
scenarios are unaffected, because scenarios never interact.

With ``distributed=True`` each process of a ``jax.distributed`` run takes its share of the
design and returns its part (:mod:`twqd_jax._distributed`: :func:`gather_sweep`,
:meth:`SweepResult.save` / :meth:`SweepResult.load`).

Designs (:func:`~twqd_jax.grid`, :func:`~twqd_jax.random_design`, parameter leaves by
path) are in :mod:`twqd_jax._design`; the result type in :mod:`twqd_jax._sweep_result`.
"""

from __future__ import annotations

import functools
import math
import sys
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ._design import get_leaf, leaf_paths, profile_level
from ._distributed import arranged_cpu_devices, design_id, process_share
from ._friction import build_friction_table
from ._inputs import Profile
from ._integrate import run_steps, steps_bucket
from ._maneuver import MANEUVER_FIELDS, Maneuver, check_maneuver
from ._simulate import (
    DEFAULT_DT,
    MAX_STEPS,
    _simulate_impl,
    carry_anchor,
    check_dt,
    friction_table,
    horizon,
    model_step,
    n_steps_for,
    still_moving,
    stop_time_estimates,
    trim_series,
)
from ._summary import (
    FLAG_FIELDS,
    SUMMARY_FIELDS,
    ScenarioSummary,
    _diff_vector,
    run_summary,
    sideslip_series,
    stopped_at,
    summary_from_trajectory,
)
from ._sweep_result import SweepResult
from ._vehicle import initial_state

# leaves that do not enter the friction table: batching them keeps one shared table
TABLE_FREE = {
    "road.mu_scale",
    "rubber.wear_a",
    "rubber.wear_b",
    "rubber.p_eps",
    "rubber.v_eps_deposit",
}

# slots of the summary-only work queue (and of a table-building chunk): 2048 against 1024
# ran 1.06-1.24x more scenarios/s on 2 CPU cores at 2 000, 5 000 and 10 000 scenarios of the
# benchmark's narrow and wide designs (docs/model.md §9.6); 4096 was slower again
DEFAULT_CHUNK = 2048
MIN_SLOTS_PER_DEVICE = 256  # default slots per device when there are many devices
SEGMENT_STEPS = None  # steps per segment of the work queue; None: planned (plan_segments)
SEGMENT_CHOICES = (50, 100, 200, 400)  # the segment lengths the plan weighs [steps] …
SEGMENT_OVERHEAD_STEPS = 10.0  # … each costing this many batch steps more (sync, host; fitted)
EST_MARGIN = 1.3  # T_est ≈ 1.3 × the stop time (docs/model.md §7.5): the plan expects T_est/1.3
PROGRESS_EVERY = 2.0  # s between progress lines
SERIES_CHUNK_BYTES = 512 * 2**20  # memory bound of one full-series chunk [bytes]
_SERIES_FLOATS_PER_STEP = 160  # ≈ floats a Trajectory stores per step and scenario


# ---------------------------------------------------------------------------------------
# running reductions: one definition for summary_run and the segments of the work queue
# ---------------------------------------------------------------------------------------
def _acc_init(s0):
    """Initial running maxima: (|ΔW| max (4,), |r| max, r at it, β max, |ψ| max), zeros."""
    z = jnp.zeros_like(s0.u)
    return (jnp.zeros((4,), z.dtype), z, z, z, z)


def _acc_update(acc, new):
    """Running maxima after a step to the state ``new`` (docs/model.md §9.6)."""
    mdiff, peak_abs_r, peak_r, max_beta, max_yaw = acc
    mdiff = jnp.maximum(mdiff, jnp.abs(_diff_vector(new.wear)))
    bigger = jnp.abs(new.r) > peak_abs_r
    peak_r = jnp.where(bigger, new.r, peak_r)
    peak_abs_r = jnp.where(bigger, jnp.abs(new.r), peak_abs_r)
    max_beta = jnp.maximum(max_beta, sideslip_series(new.u, new.v))
    max_yaw = jnp.maximum(max_yaw, jnp.abs(new.yaw))
    return mdiff, peak_abs_r, peak_r, max_beta, max_yaw


def _acc_summary(final, acc, vehicle) -> ScenarioSummary:
    mdiff, _, peak_r, max_beta, max_yaw = acc
    return run_summary(final, mdiff, peak_r, max_beta, max_yaw, stopped_at(final, vehicle))


def summary_run(params, maneuver, table, dt, n_steps: int, *, axis_name=None) -> ScenarioSummary:
    """Integrate one scenario keeping only running summaries (no per-step series).

    The same RK4 step as :func:`~twqd_jax.simulate` (so the results agree with
    ``summarize(simulate(...))`` to rounding). The loop is a ``lax.while_loop`` of at most
    ``n_steps`` steps that ends once the stop latch has fallen below
    :data:`~twqd_jax._vehicle.GATE_DONE` (the vehicle is frozen: later steps would change
    nothing but rounding), so a 4 s stop in a 6 s horizon costs 4 s of steps. Written for
    one scenario; batch with ``vmap(..., axis_name=name)`` and pass ``axis_name=name``: the
    batch then shares one trip count (``lax.pmax`` of the latch over the batch), which
    ends when its last scenario has stopped and keeps the loop state unselected. (Without
    ``axis_name`` a vmapped loop still works, selecting every carry leaf per scenario.)
    Forward-mode differentiable (``jax.jvp``/``jacfwd``, what :func:`sensitivity` and
    :func:`calibrate` use); reverse mode is not available through a while loop.

    Args:
        params: :class:`~twqd_jax.Params`.  maneuver: :class:`~twqd_jax.Maneuver` (scalars).
        table: friction table of ``params``.  dt: step [s] (array).  n_steps: static int.
        axis_name: name of the enclosing ``vmap`` axis, or None.

    The RK4 stages run in an inner loop (:func:`~twqd_jax.rk4`, the same values to
    rounding): both callers take ``jacfwd`` through this loop, where one copy of the
    vector field compiles about 5× and runs about 2.5× faster than four inlined ones
    (docs/model.md §7.7).

    Returns:
        :class:`ScenarioSummary`.
    """
    s0 = initial_state(params, maneuver.v0, anti_lock=maneuver.anti_lock)
    final, acc, _, _ = run_steps(
        model_step(maneuver, params, table, stage_loop=True), s0, n_steps, dt,
        moving=still_moving, reduce=_acc_update, acc0=_acc_init(s0), axis_name=axis_name,
        anchor=carry_anchor(maneuver, table),
    )  # fmt: skip
    return _acc_summary(final, acc, params.vehicle)


def start_carry(params, maneuver):
    """The carry of a scenario before its first step: (initial state, zero running maxima,
    steps done = 0) — the ``carry`` :func:`segment_run` starts a ``fresh`` slot from
    (with ``maneuver.anti_lock`` the state holds the modulator's, 0 N m)."""
    s0 = initial_state(params, maneuver.v0, anti_lock=maneuver.anti_lock)
    return s0, _acc_init(s0), jnp.zeros_like(s0.u)


def segment_run(params, maneuver, table, dt, carry, fresh, active, seg_len, n_steps, *,
                axis_name=None):  # fmt: skip
    """Advance one slot of the sweep's work queue by at most ``seg_len`` steps.

    The carry is ``(state, acc, k)``: the vehicle state, the running maxima of
    :func:`summary_run` and the number of steps done (a float holding an integer, so the
    time of step k is ``k·dt`` exactly as in one uninterrupted loop). A ``fresh`` slot
    starts from :func:`start_carry` instead (a new scenario took it). The loop
    (:func:`~twqd_jax._integrate.run_steps`, forward mode) ends after ``seg_len`` steps,
    at the horizon ``n_steps``, or — shared over ``axis_name`` — once no ``active`` member
    of the batch moves; the running maxima carry over exactly, so a run split into
    segments gives the reductions of an unsplit one.

    Args:
        params, maneuver, table, dt: as :func:`summary_run` (one scenario; dt [s]).
        carry: ``(state, acc, k)`` from the previous segment (ignored when ``fresh``).
        fresh: bool, start from the initial state.  active: bool, the slot holds a
            scenario (an empty slot never keeps the loop going).
        seg_len: most steps of this segment (traced int; no recompilation per value).
        n_steps: horizon in steps (the same for every scenario; traced int: one compiled
            segment serves every horizon).
        axis_name: the enclosing ``vmap`` axis (shared trip count), or None.

    Returns:
        ``(carry, summary, going)``: the carry after the segment, the
        :class:`ScenarioSummary` of the run so far, and whether the scenario still needs
        steps (it moves and is short of the horizon).
    """
    start = start_carry(params, maneuver)
    state, acc, k = jax.tree_util.tree_map(lambda a, b: jnp.where(fresh, a, b), start, carry)
    step = model_step(maneuver, params, table)
    seg_len = jnp.asarray(seg_len, k.dtype)

    def step_k(y, t, dt_):
        s, kk, j = y
        new, aux = step(s, kk * dt_, dt_)
        return (new, kk + 1.0, j + 1.0), aux

    # the loop ends at seg_len steps or at the horizon (stop_when); its own static bound
    # only has to hold them
    (final, k, _), acc, _, _ = run_steps(
        step_k, (state, k, jnp.zeros_like(k)), MAX_STEPS, dt,
        moving=lambda y: still_moving(y[0]) & active,
        stop_when=lambda y: (y[2] >= seg_len) | (y[1] >= n_steps),
        reduce=lambda a, y: _acc_update(a, y[0]), acc0=acc, axis_name=axis_name,
        anchor=carry_anchor(maneuver, table),
    )  # fmt: skip
    going = still_moving(final) & (k < n_steps)
    return (final, acc, k), _acc_summary(final, acc, params.vehicle), going


def _batch_size_of(tree, where: str) -> set:
    sizes = set()
    for path, x in jax.tree_util.tree_flatten_with_path(tree)[0]:
        nd = np.ndim(x)
        if nd > 1:
            raise ValueError(
                f"{where}{jax.tree_util.keystr(path)} must be a scalar or a 1-D "
                f"batch, got shape {np.shape(x)}"
            )
        if nd == 1:
            sizes.add(int(np.shape(x)[0]))
    return sizes


def _maneuver_batch_sizes(maneuver) -> set:
    """The batch lengths of a manoeuvre's fields: a number (0-d) or (N,) per field; a
    :class:`~twqd_jax.Profile`'s times and values each (k,) (shared by every scenario)
    or (N, k) (one history per scenario)."""
    sizes = set()
    for f in MANEUVER_FIELDS:
        x = getattr(maneuver, f)
        if not isinstance(x, Profile):
            sizes |= _batch_size_of(x, f"maneuvers.{f}")
            continue
        for leaf in ("times", "values"):
            shape = np.shape(getattr(x, leaf))
            if len(shape) not in (1, 2):
                raise ValueError(
                    f"maneuvers.{f}.{leaf} must be (k,) knots shared by every scenario or "
                    f"(N, k), one history per scenario; got shape {shape}"
                )
            if len(shape) == 2:
                sizes.add(int(shape[0]))
    return sizes


def _maneuver_batch(maneuver, n: int, dtype) -> Maneuver:
    """The manoeuvre with every field broadcast to the batch (host arrays): numbers to
    (N,), a Profile's times and values to (N, k); ``anti_lock`` kept."""
    fields = {}
    for f in MANEUVER_FIELDS:
        x = getattr(maneuver, f)
        if isinstance(x, Profile):
            k = np.shape(x.values)[-1]
            fields[f] = Profile(np.broadcast_to(np.asarray(x.times, dtype=dtype), (n, k)),
                                np.broadcast_to(np.asarray(x.values, dtype=dtype), (n, k)))
        else:
            fields[f] = np.broadcast_to(np.asarray(x, dtype=dtype), (n,))
    return Maneuver(**fields, anti_lock=bool(maneuver.anti_lock))


def _maneuver_layout(maneuver) -> tuple:
    """The static structure of a batched manoeuvre for the compiled segment function:
    (which fields are Profiles, anti_lock)."""
    return (tuple(isinstance(getattr(maneuver, f), Profile) for f in MANEUVER_FIELDS),
            bool(maneuver.anti_lock))


def _maneuver_columns(maneuver) -> list:
    """The batched manoeuvre's per-scenario arrays in field order: a number's (N,), a
    Profile's times then values (N, k) (the inverse of :func:`_maneuver_of`)."""
    cols = []
    for f in MANEUVER_FIELDS:
        x = getattr(maneuver, f)
        cols += [x.times, x.values] if isinstance(x, Profile) else [x]
    return [np.asarray(c) for c in cols]


def _maneuver_of(pieces, layout) -> Maneuver:
    """One scenario's :class:`~twqd_jax.Maneuver` from its pieces in the order of
    :func:`_maneuver_columns` and the ``layout`` of :func:`_maneuver_layout`."""
    profiles, anti_lock = layout
    it = iter(pieces)
    fields = [Profile(next(it), next(it)) if p else next(it) for p in profiles]
    return Maneuver(*fields, anti_lock=anti_lock)


def input_columns(maneuver) -> dict:
    """The table columns of a batched manoeuvre (N scenarios; :attr:`SweepResult.inputs`).

    Every field by name, (N,) in its unit: a number as it is, a
    :class:`~twqd_jax.Profile` its level (:func:`~twqd_jax._design.profile_level`: the
    knot value of largest magnitude, sign kept) followed by its knots, ``name[j]`` (the
    value at knot j, the field's unit) and ``name.times[j]`` (the time of knot j, s),
    j = 0 … k−1; with ``anti_lock`` a column ``anti_lock`` (True in every row)."""
    cols = {}
    for f in MANEUVER_FIELDS:
        x = getattr(maneuver, f)
        if not isinstance(x, Profile):
            cols[f] = np.asarray(x)
            continue
        t, v = np.asarray(x.times), np.asarray(x.values)
        cols[f] = profile_level(v)
        cols.update({f"{f}[{j}]": v[:, j] for j in range(v.shape[1])})
        cols.update({f"{f}.times[{j}]": t[:, j] for j in range(t.shape[1])})
    if maneuver.anti_lock:
        cols["anti_lock"] = np.ones(np.shape(cols[MANEUVER_FIELDS[0]]), bool)
    return cols


def _batched_paths(params) -> list[str]:
    return [p for p in leaf_paths(params) if np.ndim(get_leaf(params, p)) == 1]


SCENARIO_AXIS = "scenario"  # name of the vmap axis over a batch of scenarios
_B = "batch"  # mesh axis of the local devices


def _specs(treedef, flags):
    from jax.sharding import PartitionSpec as P

    return jax.tree_util.tree_unflatten(treedef, [P(_B) if b else P() for b in flags])


def _unpack(x, shapes):
    """Split the last axis of ``x`` into arrays of ``shapes`` (row-major, in order)."""
    out, off = [], 0
    for shape in shapes:
        size = math.prod(shape)
        out.append(x[..., off : off + size].reshape(x.shape[:-1] + tuple(shape)))
        off += size
    return out


def _summary_shapes(params, flags, man_np):
    """Per-scenario shapes of the :class:`ScenarioSummary` fields (by tracing only)."""
    p0 = _take(params, 0, flags)
    m0 = _take(man_np, 0)

    def f():
        s0, acc0, _ = start_carry(p0, m0)
        return _acc_summary(s0, acc0, p0.vehicle)

    summ = jax.eval_shape(f)
    return tuple(tuple(getattr(summ, name).shape) for name in SUMMARY_FIELDS)


@functools.lru_cache(maxsize=64)
def _segment_fn(treedef, batched_flags, table_layout, in_shapes, mesh=None,
                man_layout=((False,) * len(MANEUVER_FIELDS), False)):
    """Jitted vmapped :func:`segment_run` over the slots (cached per structure; the
    horizon is traced, so sweeps of any duration share it).

    Every per-slot input travels in one (slots, C) array, one row per slot: the manoeuvre
    fields (a Profile's times and values, ``man_layout`` of :func:`_maneuver_layout`
    saying which fields are Profiles and whether the run has ABS), the batched parameter
    leaves, the slot's friction table when tables are per
    scenario (``table_layout`` = its tree structure and leaf shapes; None: one shared
    table, the friction scale per scenario), then ``fresh`` and ``active`` (0/1); every
    output but the carry comes back in one (slots, S) array (the summary fields raveled,
    then ``going``). One transfer each way per segment. The unbatched parameter leaves
    (``fixed``) and a shared table stay on the devices. With a ``mesh`` the slots are
    split over its devices by ``shard_map``: each device runs its own loop over its
    slots, ending when its own active scenarios have stopped.
    """
    from jax.sharding import PartitionSpec as P

    n_m = len(MANEUVER_FIELDS) + sum(man_layout[0])  # a Profile takes two pieces
    n_b = sum(batched_flags)

    def one(fixed, table_shared, dt, carry, x, seg_len, n_steps):
        pieces = _unpack(x, in_shapes)
        maneuver = _maneuver_of(pieces[:n_m], man_layout)
        batched, fixed = iter(pieces[n_m : n_m + n_b]), iter(fixed)
        params = jax.tree_util.tree_unflatten(
            treedef, [next(batched) if b else next(fixed) for b in batched_flags]
        )
        if table_layout is None:  # one shared table; the friction scale is per scenario
            table = table_shared.replace(scale=params.road.mu_scale)
        else:
            table = jax.tree_util.tree_unflatten(table_layout[0], pieces[n_m + n_b : -2])
        fresh, active = pieces[-2] > 0.5, pieces[-1] > 0.5
        carry, summ, going = segment_run(params, maneuver, table, dt, carry, fresh, active,
                                         seg_len, n_steps, axis_name=SCENARIO_AXIS)  # fmt: skip
        out = [jnp.ravel(getattr(summ, f)).astype(x.dtype) for f in SUMMARY_FIELDS]
        return carry, jnp.concatenate([*out, going.astype(x.dtype)[None]])

    f = jax.vmap(one, in_axes=(None, None, None, 0, 0, None, None), axis_name=SCENARIO_AXIS)
    if mesh is not None:
        f = jax.shard_map(f, mesh=mesh, in_specs=(P(), P(), P(), P(_B), P(_B), P(), P()),
                          out_specs=P(_B), check_vma=False)  # fmt: skip
    return jax.jit(f)


@functools.lru_cache(maxsize=64)
def _series_fn(treedef, batched_flags, shared_table: bool, n_steps: int, mesh=None):
    """Jitted vmapped full-series runner for one chunk (cached per structure; ``n_steps``
    the loop's static length, :func:`~twqd_jax.steps_bucket`, run to a traced horizon)."""
    from jax.sharding import PartitionSpec as P

    p_axes = jax.tree_util.tree_unflatten(treedef, [0 if b else None for b in batched_flags])

    def one(params, maneuver, table_shared, dt, limit):
        if shared_table:
            table = table_shared.replace(scale=params.road.mu_scale)
        else:
            table = build_friction_table(params.road, params.rubber)
        traj = _simulate_impl(params, maneuver, table, dt, n_steps, limit)
        return summary_from_trajectory(traj, params), traj

    f = jax.vmap(one, in_axes=(p_axes, 0, None, None, None), axis_name=SCENARIO_AXIS)
    if mesh is not None:
        f = jax.shard_map(f, mesh=mesh,
                          in_specs=(_specs(treedef, batched_flags), P(_B), P(), P(), P()),
                          out_specs=P(_B), check_vma=False)  # fmt: skip
    return jax.jit(f)


@functools.lru_cache(maxsize=16)
def _table_fn(treedef, batched_flags):
    """Jitted vmapped friction-table builder over scenarios (per-scenario tables)."""
    p_axes = jax.tree_util.tree_unflatten(treedef, [0 if b else None for b in batched_flags])
    return jax.jit(jax.vmap(lambda p: build_friction_table(p.road, p.rubber), in_axes=(p_axes,)))


def _take(tree, idx, flags=None):
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    if flags is None:
        flags = [True] * len(leaves)
    out = [np.asarray(x)[idx] if b else x for x, b in zip(leaves, flags)]
    return jax.tree_util.tree_unflatten(treedef, out)


def _mesh():
    """A 1-D mesh of this process's devices (``jax.local_devices()``), or None for one."""
    devices = jax.local_devices()
    if len(devices) < 2:
        return None
    return jax.sharding.Mesh(np.asarray(devices), (_B,))


def _put(mesh, tree, flags=None):
    """``tree`` on the mesh: leaves with ``flags`` True split over it, the rest replicated
    (``flags`` one bool per leaf, one bool for all, or None: all split)."""
    if mesh is None:
        return tree
    from jax.sharding import NamedSharding, PartitionSpec

    batch = NamedSharding(mesh, PartitionSpec(_B))
    repl = NamedSharding(mesh, PartitionSpec())
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    if flags is None or isinstance(flags, bool):
        flags = [True if flags is None else flags] * len(leaves)
    leaves = [jax.device_put(x, batch if b else repl) for x, b in zip(leaves, flags)]
    return jax.tree_util.tree_unflatten(treedef, leaves)


def _say(progress, text):
    if progress:
        print(f"twqd sweep: {text}", file=sys.stderr, flush=True)


def sweep(
    params,
    maneuvers: Maneuver,
    *,
    dt: float = DEFAULT_DT,
    outputs=None,
    batch_size=None,
    duration=None,
    full_series: bool = False,
    progress: bool = False,
    shard: bool = True,
    distributed: bool = False,
) -> SweepResult:
    """Run every scenario of a batched manoeuvre (and batched parameter leaves).

    Summaries run as a work queue (docs/model.md §9.6): ``batch_size`` slots advance in
    segments of at most K steps (K of 50 … 400, or the horizon, whichever the host's plan
    from the stop-time estimates finds cheapest); a scenario that has stopped, reached
    the horizon or turned non-finite leaves its slot between segments and the next
    scenario (longest estimated stop time first) takes it, so a slow scenario does not
    hold the others. The results equal one uninterrupted run per scenario to rounding.

    Devices: the slots are sharded over every local device (``jax.local_devices()``,
    CPU or GPU) when more than one is present. On a CPU the library arranges N CPU
    devices so sweeps use every core; set JAX_NUM_CPU_DEVICES / jax_num_cpu_devices
    yourself to override. (``import twqd_jax`` sets ``jax_num_cpu_devices`` to N, the
    cores the process may use, only while JAX's backend has not started and neither
    ``XLA_FLAGS``' ``--xla_force_host_platform_device_count`` nor
    ``jax_num_cpu_devices`` / ``JAX_NUM_CPU_DEVICES`` is set; it changes no other
    setting; :func:`twqd_jax.arranged_cpu_devices` says what it set.)

    Args:
        params: :class:`~twqd_jax.Params`; any leaf may carry a leading batch axis (N,)
            (see :func:`with_leaves`, :func:`stack_params`); leaves that enter the friction
            table (road roughness, rubber modulus) then build one table per scenario.
        maneuvers: :class:`~twqd_jax.Maneuver` whose fields are scalars or (N,) arrays
            (see :func:`grid`, :func:`random_design`). The steering-wheel angle and the
            brake torques may each be a :class:`~twqd_jax.Profile` (docs/model.md §4.10):
            with times and values (k,) one history shared by every scenario; with values
            (N, k) and times (k,) or (N, k) one history per scenario (the same knot count
            k for all; batch Profiles of different knot counts in separate sweeps). A
            design varies a Profile field by its level (:func:`grid` with a Profile
            ``base``). ``anti_lock=True`` runs every scenario with the ABS controller
            (§4.11; a static switch, one value per sweep). The table
            (:attr:`SweepResult.inputs`) gives a Profile field's level and its knots
            (``name[j]``, ``name.times[j]``) and, with ABS, an ``anti_lock`` column.
        dt: RK4 step [s], in (0, 0.01]; default :data:`~twqd_jax.DEFAULT_DT` (5 ms).
        outputs: names of :class:`ScenarioSummary` fields to return (default all); the
            flags ``finite``, ``spun``, ``stopped`` are always returned.
        batch_size: scenarios in flight (slots of the work queue; with ``full_series``
            scenarios per chunk), a positive integer; default 2048 (at least 256 per
            device) for summaries, and what fits in 512 MiB with ``full_series``. Rounded
            up to a multiple of the device count; never more than the scenarios to run.
        duration: horizon [s], > 0; default :func:`horizon` (long enough for all to stop).
        full_series: also return every time series (a batched Trajectory).
        progress: print progress lines to stderr (every 2 s, and per full-series chunk).
        shard: shard the slots over all local devices when more than one is present.
        distributed: run only this process's share of the design in a
            ``jax.distributed`` run (``jax.process_index()`` of ``jax.process_count()``:
            every ``process_count``-th scenario in order of estimated stop time, so the
            shares take about equally long) and return that part (its ``indices``);
            merge the parts with :func:`gather_sweep` or :meth:`SweepResult.load`.
            With one process the part is the whole design.

    Returns:
        :class:`SweepResult` (host NumPy arrays, input order).

    Raises:
        ValueError: inconsistent batch sizes, an out-of-range manoeuvre value or a
            malformed Profile (a leaf of more than two axes), a bad
            ``dt``/``duration``/``outputs``/``batch_size``.

    Example:
        >>> import twqd_jax as tj
        >>> res = tj.sweep(tj.default_params(), tj.grid(v0=[10.0, 12.0]), dt=2e-3)
        >>> res.summary.total_wear.shape
        (2, 4)
    """
    t_start = time.perf_counter()
    if not isinstance(maneuvers, Maneuver):
        raise ValueError(f"maneuvers must be a twqd_jax.Maneuver, got {type(maneuvers).__name__}")
    check_maneuver(maneuvers)
    check_dt(dt)
    if outputs is None:
        outputs = SUMMARY_FIELDS
    outputs = tuple(outputs)
    bad = [o for o in outputs if o not in SUMMARY_FIELDS]
    if bad:
        raise ValueError(f"outputs: unknown name(s) {bad}; choose from {', '.join(SUMMARY_FIELDS)}")
    sizes = _maneuver_batch_sizes(maneuvers) | _batch_size_of(params, "params")
    if len(sizes) > 1:
        raise ValueError(
            f"every batched manoeuvre field and parameter leaf must have the same "
            f"length; got lengths {sorted(sizes)}"
        )
    n = sizes.pop() if sizes else 1
    if batch_size is not None and (int(batch_size) != batch_size or int(batch_size) < 1):
        raise ValueError(f"batch_size must be a positive integer (≥ 1), got {batch_size}")
    dtype = jnp.result_type(params.vehicle.m)
    man_np = _maneuver_batch(maneuvers, n, dtype)
    if duration is None:
        duration = horizon(params, man_np)
    n_steps = n_steps_for(duration, dt)

    batched = _batched_paths(params)
    p_leaves, treedef = jax.tree_util.tree_flatten(params)
    flags = tuple(np.ndim(x) == 1 for x in p_leaves)  # which leaves carry the batch axis
    # batched leaves as host arrays once (slots gather rows from them every segment)
    params = jax.tree_util.tree_unflatten(
        treedef, [np.asarray(x) if b else x for x, b in zip(p_leaves, flags)]
    )
    shared_table = not any(
        p not in TABLE_FREE for p in batched if p.split(".")[0] in ("road", "rubber")
    )
    inputs = input_columns(man_np)
    for p in batched:
        inputs[p] = np.asarray(get_leaf(params, p))
    structure = np.frombuffer(str(treedef).encode(), np.uint8)  # the friction model too
    did = design_id(inputs, dt, duration, dtype, [structure, *jax.tree_util.tree_leaves(params)])

    # Longest estimated stop first: the work queue then ends with its shortest scenarios
    # (the slots finish together), and a process share of every P-th one is balanced.
    est = np.broadcast_to(stop_time_estimates(params, man_np), (n,))
    order = np.argsort(-est, kind="stable")
    p_index, p_count = process_share() if distributed else (0, 1)
    if n < p_count:
        raise ValueError(
            f"distributed: {n} scenario(s) for {p_count} processes; a distributed sweep "
            f"needs at least one scenario per process (N ≥ {p_count})"
        )
    todo = order[p_index::p_count]
    mesh = _mesh() if shard else None
    n_dev = 1 if mesh is None else mesh.devices.size
    if progress and arranged_cpu_devices():
        _say(True, f"{arranged_cpu_devices()} CPU devices arranged by twqd_jax "
                   "(set JAX_NUM_CPU_DEVICES to override)")  # fmt: skip
    if p_count > 1:
        _say(progress, f"process {p_index} of {p_count}: {todo.size} of {n} scenarios")

    dt_arr = jnp.asarray(dt, dtype)
    ids = np.sort(todo)  # the rows returned: this share's scenarios in input order
    args = (params, flags, treedef, man_np, shared_table, todo, ids, n_steps, dtype, dt_arr,
            batch_size, mesh, progress)  # fmt: skip
    if full_series:
        rows, series = _run_series(*args)
    else:  # the queue plans its segments on the expected steps of each scenario
        expected = np.ceil(est[todo] / EST_MARGIN / float(dt))  # steps to each stop
        rows, series = _run_queue(*args, expected, t_start)
    keep = set(outputs) | set(FLAG_FIELDS)
    summary = ScenarioSummary(**{f: (rows[f] if f in keep else None) for f in SUMMARY_FIELDS})
    unstopped = int(np.sum(summary.finite & ~summary.stopped))
    if unstopped:
        warnings.warn(
            f"sweep: {unstopped} of {ids.size} finite scenario(s) had not stopped within the "
            f"{float(duration):g} s horizon (see summary.stopped); pass a longer duration=",
            stacklevel=2,
        )
    part = ids if p_count > 1 else None
    if part is not None:
        inputs = {k: v[part] for k, v in inputs.items()}
    return SweepResult(
        inputs=inputs,
        summary=summary,
        series=series,
        dt=float(dt),
        duration=float(duration),
        seconds=time.perf_counter() - t_start,
        n_devices=n_dev,
        indices=part,
        n_total=n,
        process_index=p_index,
        process_count=p_count,
        design_id=did,
    )


def _slots_for(batch_size, default, n_todo, n_dev):
    b = default if batch_size is None else int(batch_size)
    b = min(b, n_todo)
    return n_dev * math.ceil(b / n_dev)


def _fill_rank(slots, n_dev):
    """Order in which free slots are filled: alternating the devices (slot s lives on
    device s // (slots / n_dev)), so each device holds a similar mix."""
    per_dev = slots // n_dev
    rank = np.arange(slots)
    return (rank % per_dev) * n_dev + rank // per_dev


def plan_segments(steps, slots, n_dev, n_steps, segment_steps, overhead=SEGMENT_OVERHEAD_STEPS):
    """Cost of the work queue with segments of at most ``segment_steps`` steps, in steps
    of the slot batch (docs/model.md §9.6), simulated on the host.

    Mirrors :func:`sweep`'s queue: ``steps`` [steps] is each scenario's expected length in
    the order they start, ``slots`` split over ``n_dev`` devices, each device's loop
    ending when its slots have stopped, segments cut at the horizon ``n_steps``, and
    ``overhead`` steps added per segment (the host's part: sync, refill, transfers).
    """
    steps = np.minimum(np.maximum(np.asarray(steps, np.int64), 1), n_steps)
    fill = _fill_rank(slots, n_dev)
    per_dev = slots // n_dev
    left = np.zeros(slots, np.int64)  # expected steps to the stop; 0: empty slot
    room = np.zeros(slots, np.int64)  # steps to the horizon
    q, cost = 0, 0.0
    while True:
        free = np.flatnonzero(left == 0)
        free = free[np.argsort(fill[free], kind="stable")][: steps.size - q]
        left[free], room[free] = steps[q : q + free.size], n_steps
        q += free.size
        busy = left > 0
        if not busy.any():
            return cost
        seg = int(room[busy].min())
        if q < steps.size:
            seg = min(seg, segment_steps)
        trip = np.minimum(left.reshape(n_dev, per_dev).max(axis=1), seg)  # per device
        cost += float(trip.max()) + overhead
        ran = np.repeat(trip, per_dev)
        left = np.where(busy, np.maximum(left - ran, 0), 0)
        room = room - ran
        left[room <= 0] = 0


def _segment_steps(steps, slots, n_dev, n_steps):
    """The segment length of least planned cost (:func:`plan_segments`) among
    :data:`SEGMENT_CHOICES` and the horizon (one wave to its last stop, then a refill of
    every slot: the chunked run), or :data:`SEGMENT_STEPS` when that is set."""
    if SEGMENT_STEPS is not None:
        return int(SEGMENT_STEPS)
    if steps.size <= slots:  # one wave: segments could only add host time
        return n_steps
    choices = sorted({min(k, n_steps) for k in SEGMENT_CHOICES} | {n_steps})
    costs = [plan_segments(steps, slots, n_dev, n_steps, k) for k in choices]
    return choices[int(np.argmin(costs))]


def _run_queue(params, flags, treedef, man_np, shared_table, todo, ids, n_steps, dtype, dt_arr,
               batch_size, mesh, progress, steps, t_start):  # fmt: skip
    """The work queue of the summary-only sweep (docs/model.md §9.6).

    ``todo``: design indices in the order they are to start; ``ids``: the same sorted, the
    order of the returned rows; ``steps``: the expected steps of each scenario of
    ``todo`` (from T_est, for the segment plan). Returns ({summary field: rows}, None).
    """
    n_dev = 1 if mesh is None else mesh.devices.size
    slots = _slots_for(batch_size, max(DEFAULT_CHUNK, MIN_SLOTS_PER_DEVICE * n_dev),
                       todo.size, n_dev)  # fmt: skip
    fill_rank = _fill_rank(slots, n_dev)
    k_max = _segment_steps(steps, slots, n_dev, n_steps)
    p_leaves = jax.tree_util.tree_leaves(params)

    # the per-scenario inputs of every scenario to run as one host matrix, a row per id
    cols = [c[ids] for c in _maneuver_columns(man_np)]
    cols += [np.asarray(x)[ids] for x, b in zip(p_leaves, flags) if b]
    table_shared, table_layout = None, None
    if shared_table:
        p0 = _take(params, 0, flags) if any(flags) else params
        table_shared = _put(mesh, friction_table(p0), False)
    else:
        _say(progress, f"building {ids.size} friction tables (one per scenario)")
        tables = _tables(params, flags, treedef, ids, slots)
        t_leaves, t_def = jax.tree_util.tree_flatten(tables)
        table_layout = (t_def, tuple(tuple(x.shape[1:]) for x in t_leaves))
        cols += list(t_leaves)
    in_shapes = tuple(tuple(c.shape[1:]) for c in cols) + ((), ())  # + fresh, active
    design = np.concatenate([c.reshape(ids.size, -1).astype(dtype) for c in cols], axis=1)
    fixed = _put(mesh, [x for x, b in zip(p_leaves, flags) if not b], False)
    fn = _segment_fn(treedef, flags, table_layout, in_shapes, mesh, _maneuver_layout(man_np))
    out_shapes = _summary_shapes(params, flags, man_np)

    # the carry before any segment: the start carry of the first scenario in every slot
    first = np.full(slots, todo[0])
    p_axes = jax.tree_util.tree_unflatten(treedef, [0 if b else None for b in flags])
    carry = jax.vmap(start_carry, in_axes=(p_axes, 0))(
        _take(params, first, flags), _take(man_np, first)
    )
    carry = _put(mesh, jax.tree_util.tree_map(np.asarray, carry))

    slot_of = np.full(slots, -1, np.int64)  # design index in each slot (-1: empty)
    k_done = np.zeros(slots, np.int64)  # steps done by each slot's scenario
    x = np.zeros((slots, design.shape[1] + 2), dtype)  # the slots' input rows
    x[:, :-2] = design[np.searchsorted(ids, todo[0])]  # valid inputs in never-used slots
    rows = {}
    q = finished = 0  # next position in todo; scenarios done
    t_last = time.perf_counter()
    while True:
        free = np.flatnonzero(slot_of < 0)
        free = free[np.argsort(fill_rank[free], kind="stable")][: todo.size - q]
        fresh = np.zeros(slots, bool)
        slot_of[free] = todo[q : q + free.size]
        fresh[free] = True
        k_done[free] = 0
        q += free.size
        active = slot_of >= 0
        if not active.any():
            break
        # at most k_max steps while scenarios wait; never past any slot's horizon (the
        # batch shares one trip count)
        seg = int(np.min(n_steps - k_done[active]))
        if q < todo.size:
            seg = min(seg, k_max)
        if free.size:  # an empty slot keeps its row and restarts it: never a stale state
            x[free, :-2] = design[np.searchsorted(ids, slot_of[free])]
        x[:, -2] = fresh | ~active
        x[:, -1] = active
        carry, out = fn(fixed, table_shared, dt_arr, carry, _put(mesh, x), np.int32(seg),
                        np.int32(n_steps))
        out = np.asarray(out)
        going = out[:, -1] > 0.5
        k_done[active & going] += seg  # a moving slot's device ran the whole segment
        done = active & ~going
        if done.any():
            at = np.searchsorted(ids, slot_of[done])
            for f, piece in zip(SUMMARY_FIELDS, _unpack(out[done, :-1], out_shapes)):
                if f not in rows:
                    kind = bool if f in FLAG_FIELDS else dtype
                    rows[f] = np.zeros((ids.size,) + piece.shape[1:], kind)
                rows[f][at] = piece > 0.5 if f in FLAG_FIELDS else piece
            finished += int(done.sum())
            slot_of[done] = -1
        now = time.perf_counter()
        if progress and (now - t_last >= PROGRESS_EVERY or finished == todo.size):
            t_last = now
            el = now - t_start
            _say(True, f"{finished}/{todo.size} scenarios done, {int(np.sum(slot_of >= 0))} "
                       f"running ({el:.1f} s, {finished / max(el, 1e-9):.1f} per s)")  # fmt: skip
    return rows, None


def _tables(params, flags, treedef, ids, chunk):
    """Per-scenario friction tables of the design indices ``ids`` (host arrays, one row
    each), built in padded chunks of ``chunk`` by one compiled function."""
    fn = _table_fn(treedef, flags)
    parts = []
    for c in range(0, ids.size, chunk):
        pos = np.minimum(np.arange(c, c + chunk), ids.size - 1)  # pad: repeat the last
        parts.append(jax.tree_util.tree_map(np.asarray, fn(_take(params, ids[pos], flags))))
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[: ids.size], *parts)


def _run_series(params, flags, treedef, man_np, shared_table, todo, ids, n_steps, dtype, dt_arr,
                batch_size, mesh, progress):  # fmt: skip
    """Full-series chunks (memory-bounded; each chunk's loop ends at its last stop).
    Returns ({summary field: rows}, batched Trajectory), rows in the order of ``ids``."""
    n_dev = 1 if mesh is None else mesh.devices.size
    n_loop = steps_bucket(n_steps)  # horizons of one bucket share the compiled chunk
    per = (n_loop + 1) * _SERIES_FLOATS_PER_STEP * np.dtype(dtype).itemsize
    b = _slots_for(batch_size, max(1, int(SERIES_CHUNK_BYTES // per)), todo.size, n_dev)
    table_shared = None
    if shared_table:
        p0 = _take(params, 0, flags) if any(flags) else params
        table_shared = friction_table(p0)
    fn = _series_fn(treedef, flags, shared_table, n_loop, mesh)
    run = todo[::-1]  # shortest first: chunks of similar stops
    chunks_s, chunks_t, chunks_i = [], [], []
    n_chunks = math.ceil(run.size / b)
    for c in range(n_chunks):
        t0 = time.perf_counter()
        pos = np.minimum(np.arange(c * b, (c + 1) * b), run.size - 1)  # pad: repeat the last
        pos = pos.reshape(-1, n_dev).T.ravel()  # device d gets every n_dev-th scenario
        idx = run[pos]
        p_c = _put(mesh, _take(params, idx, flags), flags)
        m_c = _put(mesh, _take(man_np, idx))
        summ, traj = fn(p_c, m_c, table_shared, dt_arr, np.int32(n_steps))
        chunks_i.append(idx)
        chunks_s.append(jax.tree_util.tree_map(np.asarray, summ))
        chunks_t.append(trim_series(jax.tree_util.tree_map(np.asarray, traj), n_steps, axis=1))
        _say(progress, f"chunk {c + 1}/{n_chunks}: {min((c + 1) * b, run.size)}/{run.size} "
                       f"scenarios ({time.perf_counter() - t0:.1f} s)")  # fmt: skip
    at = np.searchsorted(ids, np.concatenate(chunks_i))  # row of every run (padding repeats)

    def in_order(*xs):
        r = np.concatenate(xs)
        out = np.empty((ids.size,) + r.shape[1:], r.dtype)
        out[at] = r
        return out

    summ = jax.tree_util.tree_map(in_order, *chunks_s)
    series = jax.tree_util.tree_map(in_order, *chunks_t)
    return {f: getattr(summ, f) for f in SUMMARY_FIELDS}, series
