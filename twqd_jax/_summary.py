"""Summaries of a run: one schema for a single run and for a sweep (docs/model.md §5).

:class:`ScenarioSummary` is the summary of a run (built from a stored
:class:`~twqd_jax.Trajectory` by :func:`summary_from_trajectory`, or from running
reductions by the sweep's integrator); :func:`flat_summary` names its scalar outputs and
:data:`OUTPUT_UNITS` gives their SI units, the one place output units are written.
:func:`summarize` is the same summary as plain Python numbers with wear in mg.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ._pytree import field_names, pytree_dataclass
from ._units import KG_TO_MG
from ._wear import DIFFERENCES, WHEELS, differences

SPIN_YAW = math.radians(45.0)  # rad: turning further than this counts as a spin
SPIN_SIDESLIP = math.radians(10.0)  # rad: body sideslip past this counts as a spin
SIDESLIP_MIN_SPEED = 1.0  # m/s: sideslip is only measured above this speed
CRAWL_SPEED = 2.0
"""CG speed [m/s] below which a run is in its last crawl before the stop; the per-wheel
peak slip ratio and slip angle of :func:`summarize` leave the crawl out. There the slips'
denominators approach their 0.1 m/s floor and the relaxation lengths lag the stopping
wheel: a locked wheel's slip ratio, −1 while the car slides, reads −1.65 at 0.05 m/s and
still −1.14 at 1.0 m/s, and is −1.00 again above 2 m/s. (Body sideslip has its own,
lower floor, :data:`SIDESLIP_MIN_SPEED`, part of the spin criterion.)"""


def sideslip_series(u, v):
    """Body sideslip |β| = |atan2(v, u)| [rad], zero where the speed is below 1 m/s."""
    moving = u * u + v * v > SIDESLIP_MIN_SPEED**2
    beta = jnp.arctan2(jnp.where(moving, v, 0.0), jnp.where(moving, u, 1.0))
    return jnp.where(moving, jnp.abs(beta), 0.0)


@pytree_dataclass
class ScenarioSummary:
    """Summary of one scenario (leading batch axis N when returned by :func:`sweep`).

    Attributes:
        total_wear: (4,) wear of each tire at the end of the run [kg], order FL, FR, RL, RR.
        max_abs_difference: (4,) max over time of |ΔW| for the differences front axle,
            rear axle, right side, left side (:data:`~twqd_jax.DIFFERENCES`) [kg].
        final_difference: (4,) signed differences at the end of the run [kg].
        stop_time: time in motion, the stop time [s].
        stopping_distance: CG path length [m].
        peak_yaw_rate: yaw rate at the instant of largest |r| (signed) [rad/s].
        max_sideslip: largest body sideslip |β| above 1 m/s [rad].
        max_abs_yaw: largest |heading change| [rad].
        spun: bool, turned more than 45° or sideslip above 10° (as :func:`simulate`).
        stopped: bool, the speed fell below the stop speed within the horizon.
        finite: bool, every state and summary of the run is finite.
    """

    total_wear: jax.Array
    max_abs_difference: jax.Array
    final_difference: jax.Array
    stop_time: jax.Array
    stopping_distance: jax.Array
    peak_yaw_rate: jax.Array
    max_sideslip: jax.Array
    max_abs_yaw: jax.Array
    spun: jax.Array
    stopped: jax.Array
    finite: jax.Array


SUMMARY_FIELDS = tuple(field_names(ScenarioSummary))
FLAG_FIELDS = ("spun", "stopped", "finite")


def _diff_vector(wear):
    d = differences(wear)
    return jnp.stack([d[k] for k in DIFFERENCES], axis=-1)


def stopped_at(final, vehicle):
    """Whether the vehicle of the final state has stopped: its speed is below
    v_stop + 2·v_gate (the stop latch has closed) [bool]."""
    speed_end = jnp.sqrt(final.u**2 + final.v**2)
    return speed_end < vehicle.v_stop + 2 * vehicle.v_gate


def run_summary(final, max_abs_diff, peak_r, max_beta, max_yaw, stopped) -> ScenarioSummary:
    """:class:`ScenarioSummary` from a run's final state and its running maxima (jit-safe).

    A run with any non-finite value reports NaN in every float field and is neither
    ``spun`` nor ``stopped``; ``finite`` says so.
    """
    spun = (max_yaw > SPIN_YAW) | (max_beta > SPIN_SIDESLIP)
    floats = dict(
        total_wear=final.wear,
        max_abs_difference=max_abs_diff,
        final_difference=_diff_vector(final.wear),
        stop_time=final.moving_time,
        stopping_distance=final.distance,
        peak_yaw_rate=peak_r,
        max_sideslip=max_beta,
        max_abs_yaw=max_yaw,
    )
    finite = all_finite((final, floats))
    # a non-finite run reports NaN in every float field (whatever the reductions made of it)
    floats = {k: jnp.where(finite, x, jnp.nan) for k, x in floats.items()}
    return ScenarioSummary(**floats, spun=spun & finite, stopped=stopped & finite, finite=finite)


def all_finite(tree):
    """True when every leaf of ``tree`` is finite (jit-safe scalar bool)."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


def summary_from_trajectory(traj, params=None) -> ScenarioSummary:
    """:class:`ScenarioSummary` of one (unbatched) :class:`~twqd_jax.Trajectory` (jit-safe;
    ``params`` is not needed and kept for callers that pass it)."""
    r = traj.yaw_rate
    i = jnp.argmax(jnp.abs(r))
    return run_summary(
        traj.final,
        jnp.max(jnp.abs(_diff_vector(traj.wear)), axis=0),
        r[i],
        traj.max_sideslip,
        jnp.max(jnp.abs(traj.yaw)),
        traj.stopped,
    )


def flat_summary(summary: ScenarioSummary, xp=jnp) -> dict:
    """Scalar outputs of a summary by flat name, SI (wear in kg): ``total_wear_FL`` …,
    ``max_abs_front_axle`` …, ``final_front_axle`` …, ``max_wear_front`` / ``max_wear_rear``
    (larger wheel of the axle, the paper's "maximum wear quantity" of an axle),
    ``total_wear_all`` (sum of the four tires), and the
    scalar fields. Works on batched summaries (each value then has shape (N,)); fields
    that are ``None`` (not requested from :func:`sweep`) are left out. ``xp`` is the array
    module (``jax.numpy`` or ``numpy``)."""
    out = {}
    wear = summary.total_wear
    if wear is not None:
        for i, w in enumerate(WHEELS):
            out[f"total_wear_{w}"] = wear[..., i]
    if summary.max_abs_difference is not None:
        for i, d in enumerate(DIFFERENCES):
            out[f"max_abs_{d}"] = summary.max_abs_difference[..., i]
    if summary.final_difference is not None:
        for i, d in enumerate(DIFFERENCES):
            out[f"final_{d}"] = summary.final_difference[..., i]
    if wear is not None:
        out["max_wear_front"] = xp.maximum(wear[..., 0], wear[..., 1])
        out["max_wear_rear"] = xp.maximum(wear[..., 2], wear[..., 3])
        out["total_wear_all"] = wear[..., 0] + wear[..., 1] + wear[..., 2] + wear[..., 3]
    for name in ("stop_time", "stopping_distance", "peak_yaw_rate", "max_sideslip", "max_abs_yaw"):
        if getattr(summary, name) is not None:
            out[name] = getattr(summary, name)
    return out


# units of the flat outputs (for tables and CSV headers)
OUTPUT_UNITS = {
    **{f"total_wear_{w}": "kg" for w in WHEELS},
    **{f"max_abs_{d}": "kg" for d in DIFFERENCES},
    **{f"final_{d}": "kg" for d in DIFFERENCES},
    "max_wear_front": "kg",
    "total_wear_all": "kg",
    "max_wear_rear": "kg",
    "stop_time": "s",
    "stopping_distance": "m",
    "peak_yaw_rate": "rad/s",
    "max_sideslip": "rad",
    "max_abs_yaw": "rad",
}
FLAT_OUTPUTS = tuple(OUTPUT_UNITS)


MARK_VISIBILITY = 0.05
"""A mark is visible where its deposit exceeds this fraction of the largest deposit."""


def mark_visible(deposit, peak, fraction: float = MARK_VISIBILITY):
    """Where a deposit [kg/m] (any shape) counts as a visible mark: above ``fraction`` of
    ``peak`` (the largest deposit of the run or file; nothing is visible when it is 0)."""
    deposit = np.asarray(deposit)
    return (deposit > fraction * peak) & (peak > 0)


def mark_length(trajectory, threshold=None) -> np.ndarray:
    """Length of each wheel's visible mark [m], shape (4,) (docs/model.md §5.3).

    The mark is visible where the deposit per metre exceeds ``threshold`` [kg/m]
    (default: :data:`MARK_VISIBILITY` = 5% of the largest deposit of the run over all
    wheels); the length is the wheel path travelled while it does.
    """
    dep = np.asarray(trajectory.deposit)
    path = np.asarray(trajectory.path_length)
    peak = float(dep.max()) if dep.size else 0.0
    mid = 0.5 * (dep[1:] + dep[:-1])
    if threshold is None:
        visible = mark_visible(mid, peak)
    else:
        visible = mid > threshold
    ds = np.diff(path, axis=0)
    return np.sum(np.where(visible, ds, 0.0), axis=0)


def summarize(trajectory) -> dict:
    """Summary of a run as plain Python numbers (SI, wear in mg where the key says so):
    the :class:`ScenarioSummary` of the run (the schema a sweep reports) with per-wheel
    loads, slips and mark lengths added.

    Returns:
        dict with ``wheels`` (per wheel: ``peak_load_N``, ``peak_slip_ratio`` (largest
        |slip ratio| [-]), ``peak_slip_angle_rad`` (largest |slip angle|), both above
        :data:`CRAWL_SPEED`, ``total_wear_mg``, ``mark_length_m``, ``path_length_m``),
        ``differences`` (per difference: ``final_mg``, ``max_abs_mg``), and
        ``stop_time_s``, ``stopping_distance_m``, ``max_sideslip_rad`` (above
        :data:`SIDESLIP_MIN_SPEED`), ``peak_yaw_rate_rad_s``, ``spun``, ``stopped``, and
        ``slip_min_speed_m_s`` (:data:`CRAWL_SPEED`, the speed the slip maxima start at).
        A run that never exceeds the crawl speed reports 0 for the slip maxima.
    """
    flat = {k: np.asarray(v) for k, v in flat_summary(summary_from_trajectory(trajectory), xp=np).items()}

    def mg(name):
        return float(flat[name] * KG_TO_MG)

    marks = mark_length(trajectory)
    moving = crawl_excluded(trajectory)

    def peak(series, i):
        return float(np.max(np.where(moving, np.abs(np.asarray(series)[:, i]), 0.0)))

    wheels = {}
    for i, w in enumerate(WHEELS):
        wheels[w] = dict(
            peak_load_N=float(np.max(np.asarray(trajectory.fz)[:, i])),
            peak_slip_ratio=peak(trajectory.slip_ratio, i),
            peak_slip_angle_rad=peak(trajectory.slip_angle, i),
            total_wear_mg=mg(f"total_wear_{w}"),
            mark_length_m=float(marks[i]),
            path_length_m=float(np.asarray(trajectory.path_length)[-1, i]),
        )
    diffs = {d: dict(final_mg=mg(f"final_{d}"), max_abs_mg=mg(f"max_abs_{d}")) for d in DIFFERENCES}
    return dict(
        wheels=wheels,
        differences=diffs,
        stop_time_s=float(flat["stop_time"]),
        stopping_distance_m=float(flat["stopping_distance"]),
        max_sideslip_rad=float(flat["max_sideslip"]),
        peak_yaw_rate_rad_s=float(flat["peak_yaw_rate"]),
        spun=bool(trajectory.spun),
        stopped=bool(trajectory.stopped),
        slip_min_speed_m_s=CRAWL_SPEED,
    )


def crawl_excluded(trajectory) -> np.ndarray:
    """(T,) bool: the samples of a run whose CG speed √(u² + v²) exceeds
    :data:`CRAWL_SPEED` (2 m/s), over which :func:`summarize` takes slip maxima."""
    u, v = np.asarray(trajectory.u), np.asarray(trajectory.v)
    return u * u + v * v > CRAWL_SPEED**2
