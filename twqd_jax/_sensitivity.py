"""Local sensitivities of the run summaries: forward-mode Jacobian and elasticities.

:func:`sensitivity` differentiates the summary-only integrator of :mod:`twqd_jax._sweep`
(the same RK4 step as :func:`~twqd_jax.simulate`) with ``jax.jacfwd`` — one forward pass
carrying one tangent per input, which is the cheap direction here (a handful of inputs,
tens of outputs) — with respect to manoeuvre inputs and any parameter leaves by path
(road roughness and rubber leaves flow through the friction table).

Elasticities ε_ij = ∂ log y_i / ∂ log x_j = (∂y_i/∂x_j)·x_j / y_i: the percentage change
of an output per percent change of an input, comparable across units.

:func:`tornado_table` is the finite counterpart a tornado chart shows: the relative change
of each output when each input alone is moved by ±10% (or any step), from real runs (one
:func:`~twqd_jax.sweep` of 2p + 1 scenarios), since the response is not linear over ±10%
(``rubber.wear_b`` changes the wear by +129% / −56%, where the elasticity says ±83%).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ._design import get_leaf, with_leaves
from ._friction import build_friction_table
from ._maneuver import MANEUVER_FIELDS, MANEUVER_TABLE, Maneuver, check_maneuver
from ._params import PARAM_INFO
from ._simulate import DEFAULT_DT, check_dt, friction_table, horizon, n_steps_for
from ._summary import FLAT_OUTPUTS, OUTPUT_UNITS, flat_summary
from ._sweep import TABLE_FREE, summary_run

# default inputs: the manoeuvre (but its input ramp) and the road / rubber leaves a
# reconstruction cares about
DEFAULT_WRT = (
    *(name for name in MANEUVER_FIELDS if name != "ramp_time"),
    "road.mu_scale",
    "road.h_rms",
    "road.hurst",
    "rubber.E0",
    "rubber.wear_a",
    "rubber.wear_b",
)
DEFAULT_OUTPUTS = (
    "total_wear_FL",
    "total_wear_FR",
    "total_wear_RL",
    "total_wear_RR",
    "max_abs_front_axle",
    "max_abs_rear_axle",
    "max_abs_right_side",
    "max_abs_left_side",
    "stop_time",
    "stopping_distance",
    "peak_yaw_rate",
)
INPUT_UNITS = {name: info.unit for name, info in MANEUVER_TABLE.items()}
"""SI unit of each manoeuvre input (from :data:`~twqd_jax._maneuver.MANEUVER_TABLE`)."""


@dataclasses.dataclass(frozen=True)
class SensitivityTable:
    """Labelled Jacobian of summaries (rows) with respect to inputs (columns).

    Attributes:
        inputs: (p,) input names (Maneuver fields, parameter paths).
        outputs: (m,) output names (flat summary names, SI: wear in kg).
        x: (p,) input values.  y: (m,) output values.
        jacobian: (m, p) ∂y_i/∂x_j in SI units of output per input.
        elasticity: (m, p) ∂ log y_i / ∂ log x_j (``nan`` where x_j or y_i is 0).
        spun, finite: flags of the run the derivatives were taken on.
    """

    inputs: tuple
    outputs: tuple
    x: np.ndarray
    y: np.ndarray
    jacobian: np.ndarray
    elasticity: np.ndarray
    spun: bool
    finite: bool

    def derivative(self, output: str, wrt: str) -> float:
        """∂output/∂wrt (SI)."""
        return float(self.jacobian[self.outputs.index(output), self.inputs.index(wrt)])

    def elasticity_of(self, output: str, wrt: str) -> float:
        """∂ log output / ∂ log wrt."""
        return float(self.elasticity[self.outputs.index(output), self.inputs.index(wrt)])

    def to_text(self, *, elasticity: bool = True) -> str:
        """Plain-text table (elasticities by default, else the SI Jacobian)."""
        data = self.elasticity if elasticity else self.jacobian
        w0 = max(len(o) for o in self.outputs) + 2
        cols = [c if len(c) <= 12 else c.split(".")[-1][:12] for c in self.inputs]
        head = "output".ljust(w0) + "".join(c.rjust(13) for c in cols)
        lines = [("elasticity d log y / d log x" if elasticity else "Jacobian dy/dx (SI)"), head]
        for i, o in enumerate(self.outputs):
            lines.append(o.ljust(w0) + "".join(f"{v:13.4g}" for v in data[i]))
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.to_text()


def _check_names(wrt, outputs, params):
    for name in wrt:
        if name not in MANEUVER_FIELDS:
            get_leaf(params, name)  # raises ValueError naming it
    bad = [o for o in outputs if o not in FLAT_OUTPUTS]
    if bad:
        raise ValueError(f"outputs: unknown name(s) {bad}; choose from {', '.join(FLAT_OUTPUTS)}")


def summary_function(params, maneuver, wrt, outputs, *, dt, n_steps):
    """``f(x) -> y``: the chosen outputs as a function of the chosen inputs (jit-able).

    Args:
        params, maneuver: the point (scalars).  wrt: input names.  outputs: output names.
        dt: step [s].  n_steps: static number of steps.

    Returns:
        (f, x0) with ``f`` mapping a (p,) array to an (m,) array and ``x0`` the (p,) point.
    """
    wrt, outputs = tuple(wrt), tuple(outputs)
    dtype = jnp.result_type(params.vehicle.m)
    x0 = jnp.asarray(
        [getattr(maneuver, n) if n in MANEUVER_FIELDS else get_leaf(params, n) for n in wrt],
        dtype=dtype,
    )
    needs_table = any(n.split(".")[0] in ("road", "rubber") and n not in TABLE_FREE for n in wrt)
    shared = None if needs_table else friction_table(params)
    dt_arr = jnp.asarray(dt, dtype)

    def f(x):
        man = maneuver.replace(**{n: x[i] for i, n in enumerate(wrt) if n in MANEUVER_FIELDS})
        leaves = {n: x[i] for i, n in enumerate(wrt) if n not in MANEUVER_FIELDS}
        p = with_leaves(params, leaves) if leaves else params
        if shared is None:
            table = build_friction_table(p.road, p.rubber)
        else:
            table = shared.replace(scale=p.road.mu_scale)
        s = summary_run(p, man, table, dt_arr, n_steps)
        flat = flat_summary(s)
        return jnp.stack([flat[o] for o in outputs]), (s.spun, s.finite)

    return f, x0


def sensitivity(
    params,
    maneuver: Maneuver,
    *,
    wrt=DEFAULT_WRT,
    outputs=DEFAULT_OUTPUTS,
    dt: float = DEFAULT_DT,
    duration=None,
) -> SensitivityTable:
    """Jacobian and elasticities of run summaries at one manoeuvre (forward mode).

    Args:
        params: :class:`~twqd_jax.Params` (scalar leaves).
        maneuver: :class:`~twqd_jax.Maneuver` (scalars).
        wrt: input names: Maneuver fields (``"v0"``, ``"brake_torque_front"``, …) and
            parameter paths (``"road.mu_scale"``, ``"rubber.wear_b"``, ``"vehicle.i_s"``).
        outputs: flat summary names (:data:`~twqd_jax.FLAT_OUTPUTS`).
        dt: RK4 step [s].  duration: horizon [s] (default: long enough to stop).

    Returns:
        :class:`SensitivityTable`.

    Example:
        >>> import twqd_jax as tj
        >>> t = tj.sensitivity(tj.default_params(), tj.Maneuver(10.0, -1.0, 700.0, 450.0),
        ...                    wrt=("v0",), outputs=("stopping_distance",), dt=2e-3)
        >>> t.derivative("stopping_distance", "v0") > 0
        True
    """
    check_maneuver(maneuver, constant_for="sensitivity")
    check_dt(dt)
    if any(np.ndim(getattr(maneuver, f)) for f in MANEUVER_FIELDS):
        raise ValueError("sensitivity takes one manoeuvre (scalar fields); use sweep for batches")
    wrt, outputs = tuple(wrt), tuple(outputs)
    if not wrt:
        raise ValueError("wrt must name at least one input")
    _check_names(wrt, outputs, params)
    if duration is None:
        duration = horizon(params, maneuver)
    n_steps = n_steps_for(duration, dt)
    f, x0 = summary_function(params, maneuver, wrt, outputs, dt=dt, n_steps=n_steps)

    def both(x):
        y, flags = f(x)
        return y, (y, flags)

    jac, (y, (spun, finite)) = jax.jit(jax.jacfwd(both, has_aux=True))(x0)
    jac, y, x = np.asarray(jac), np.asarray(y), np.asarray(x0)
    with np.errstate(divide="ignore", invalid="ignore"):
        el = jac * x[None, :] / y[:, None]
    el = np.where((y[:, None] != 0) & (x[None, :] != 0), el, np.nan)
    return SensitivityTable(
        inputs=wrt,
        outputs=outputs,
        x=x,
        y=y,
        jacobian=jac,
        elasticity=el,
        spun=bool(spun),
        finite=bool(finite),
    )


def units(name: str) -> str:
    """SI unit of an output name, a manoeuvre input or a parameter path (``"road.h_rms"``:
    ``"m"``); ``""`` for dimensionless or unknown names."""
    if name in OUTPUT_UNITS:
        return OUTPUT_UNITS[name]
    if name in INPUT_UNITS:
        return INPUT_UNITS[name]
    group, _, leaf = name.partition(".")
    info = PARAM_INFO.get(group, {}).get(leaf)
    return info.unit if info is not None else ""


@dataclasses.dataclass(frozen=True)
class TornadoTable:
    """Relative change of outputs (rows) when each input (column) alone moves by ±step.

    Attributes:
        inputs: (p,) input names.  outputs: (m,) output names (SI: wear in kg).
        step: the relative step (0.1: ±10%).
        x: (p,) input values.  y: (m,) outputs at the point.
        y_minus, y_plus: (m, p) outputs of the runs at x_j·(1 − step) and x_j·(1 + step).
        change_minus, change_plus: (m, p) relative changes y_±/y − 1 (``nan`` where y is
            0 or x_j is 0, which ±step does not move).
        linearised: (m, p) ε·step from :func:`sensitivity` (the first-order estimate of
            the same change, labelled as such), or ``None`` when not requested.
        spun, finite: (2p + 1,) flags of the runs (the point first, then −/+ per input).
    """

    inputs: tuple
    outputs: tuple
    step: float
    x: np.ndarray
    y: np.ndarray
    y_minus: np.ndarray
    y_plus: np.ndarray
    change_minus: np.ndarray
    change_plus: np.ndarray
    linearised: np.ndarray | None
    spun: np.ndarray
    finite: np.ndarray

    def change(self, output: str, wrt: str, sign: int = +1) -> float:
        """Relative change of ``output`` for ``wrt`` · (1 + sign·step)."""
        c = self.change_plus if sign > 0 else self.change_minus
        return float(c[self.outputs.index(output), self.inputs.index(wrt)])


def tornado_table(
    params,
    maneuver: Maneuver,
    *,
    wrt=DEFAULT_WRT,
    outputs=("total_wear_all", "stopping_distance"),
    step: float = 0.1,
    dt: float = DEFAULT_DT,
    duration=None,
    linearised: bool = False,
) -> TornadoTable:
    """Real ±``step`` runs of each input: the numbers of a tornado chart.

    One :func:`~twqd_jax.sweep` of 2p + 1 scenarios: the point, then x_j·(1 − step) and
    x_j·(1 + step) for each input j with the others at the point.

    Args:
        params: :class:`~twqd_jax.Params` (scalar leaves).
        maneuver: :class:`~twqd_jax.Maneuver` (scalars).
        wrt: input names, as for :func:`sensitivity`.
        outputs: flat summary names (:data:`~twqd_jax.FLAT_OUTPUTS`).
        step: relative step in (0, 1) (0.1: ±10%).
        dt: RK4 step [s].  duration: horizon [s] (default: every run stops).
        linearised: also compute ε·step from :func:`sensitivity` (one forward-mode pass).

    Returns:
        :class:`TornadoTable`.
    """
    from ._sweep import sweep

    check_maneuver(maneuver, constant_for="tornado_table")
    wrt, outputs = tuple(wrt), tuple(outputs)
    if not wrt:
        raise ValueError("wrt must name at least one input")
    if not (0.0 < float(step) < 1.0):
        raise ValueError(f"step must be a relative change in (0, 1), got {step}")
    _check_names(wrt, outputs, params)
    x = np.asarray(
        [float(getattr(maneuver, n)) if n in MANEUVER_FIELDS else float(get_leaf(params, n))
         for n in wrt]
    )  # fmt: skip
    p, n = len(wrt), 2 * len(wrt) + 1
    cols = np.tile(x, (n, 1))  # (n, p): row 0 the point, rows 2j+1 / 2j+2 input j −/+
    for j in range(p):
        cols[2 * j + 1, j] = x[j] * (1.0 - step)
        cols[2 * j + 2, j] = x[j] * (1.0 + step)
    man_fields = {f: np.full(n, float(getattr(maneuver, f))) for f in MANEUVER_FIELDS}
    leaves = {}
    for j, name in enumerate(wrt):
        if name in MANEUVER_FIELDS:
            man_fields[name] = cols[:, j]
        else:
            leaves[name] = cols[:, j]
    batched = with_leaves(params, leaves) if leaves else params
    res = sweep(batched, Maneuver(**man_fields), dt=dt, duration=duration, outputs=None)
    flat = res.outputs()
    ys = np.stack([np.asarray(flat[o], dtype=float) for o in outputs])  # (m, n)
    y = ys[:, 0]
    y_minus, y_plus = ys[:, 1::2], ys[:, 2::2]
    with np.errstate(divide="ignore", invalid="ignore"):
        moves = (x != 0)[None, :] & (y != 0)[:, None]
        c_minus = np.where(moves, y_minus / y[:, None] - 1.0, np.nan)
        c_plus = np.where(moves, y_plus / y[:, None] - 1.0, np.nan)
    lin = None
    if linearised:
        tab = sensitivity(params, maneuver, wrt=wrt, outputs=outputs, dt=dt, duration=duration)
        lin = tab.elasticity * step
    return TornadoTable(
        inputs=wrt, outputs=outputs, step=float(step), x=x, y=y, y_minus=y_minus,
        y_plus=y_plus, change_minus=c_minus, change_plus=c_plus, linearised=lin,
        spun=np.asarray(res.summary.spun), finite=np.asarray(res.summary.finite),
    )  # fmt: skip
