"""Calibration of parameter leaves to target run summaries (docs/model.md §9).

:func:`calibrate` fits any leaves of the parameter tree, named by path
(``"rubber.wear_a"``, ``"vehicle.i_s"``), to target values of run summaries — e.g. the
paper's Fig. 10 maximum wear — by least squares with the package's one
Levenberg–Marquardt solver (:mod:`twqd_jax._lm`, the reconstruction's) and forward-mode
Jacobians through the summary-only integrator of :mod:`twqd_jax._sweep`. Residuals are
in log space by default (the paper's values are order-of-magnitude targets), positive
leaves are fitted in log space too. The result carries the same uncertainty report as a
reconstruction (:func:`twqd_jax.gauss_newton_uncertainty`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys

import jax
import jax.numpy as jnp
import numpy as np

from ._design import get_leaf, with_leaves
from ._friction import build_friction_table
from ._lm import lm_init, lm_step
from ._maneuver import MANEUVER_FIELDS, Maneuver, check_maneuver
from ._simulate import DEFAULT_DT, check_dt, friction_table, horizon, n_steps_for
from ._summary import FLAT_OUTPUTS, flat_summary
from ._sweep import TABLE_FREE, summary_run
from ._uncertainty import gauss_newton_uncertainty

GTOL = 1e-8  # scaled-gradient (cosine) tolerance of the solver


@dataclasses.dataclass(frozen=True)
class Target:
    """One target value of a run summary.

    Attributes:
        maneuver: :class:`~twqd_jax.Maneuver` (scalars) of the run.
        output: flat summary name (:data:`~twqd_jax.FLAT_OUTPUTS`), e.g.
            ``"max_wear_front"``.
        value: target value, SI (kg for wear, rad/s for yaw rate).
        sigma: standard deviation of the residual — in log units (e.g. 0.4 ≈ a factor
            1.5) when the fit is in log space, else in the output's unit; ``None`` weighs
            it 1 and lets the residual variance be estimated.
        label: free text for reports.
    """

    maneuver: Maneuver
    output: str
    value: float
    sigma: float | None = None
    label: str = ""


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes:
        params: fitted :class:`~twqd_jax.Params`.
        names: fitted leaf paths.  values: (p,) fitted values and initial: (p,) start
            values, in the leaves' SI units.
        targets: the targets used (spinning runs excluded, see ``excluded``).
        excluded: targets left out, with the reason.
        model: (m,) model outputs at the fit (SI).  factors: (m,) model / target.
        residuals: (m,) weighted residuals at the fit.
        cost: ½ Σ residual² (dimensionless), and ``history`` its value at the start and
            after each accepted iteration.
        iterations: number of Levenberg–Marquardt iterations (trial steps, accepted or
            not).  converged: whether a convergence test of :class:`twqd_jax.LMResult`
            was met.
        spun: (m,) whether each target's run spins at the fit.
        uncertainty: :class:`twqd_jax.Uncertainty` (covariance, std, ci95, correlation,
            identifiability) in the leaves' physical units.
    """

    params: object
    names: tuple
    values: np.ndarray
    initial: np.ndarray
    targets: tuple
    excluded: tuple
    model: np.ndarray
    factors: np.ndarray
    residuals: np.ndarray
    cost: float
    history: tuple
    iterations: int
    converged: bool
    spun: np.ndarray
    uncertainty: object

    def report(self) -> str:
        """Plain-text report: fitted values with 95% intervals, and each target's factor."""
        u = self.uncertainty
        lines = ["fitted leaves:"]
        for i, n in enumerate(self.names):
            lo, hi = u.ci95[i] if u is not None else (math.nan, math.nan)
            std = u.std[i] if u is not None else math.nan
            lines.append(
                f"  {n:24s} = {self.values[i]:.6g}  (std {std:.3g}, 95% CI "
                f"{lo:.4g} … {hi:.4g}; start {self.initial[i]:.4g})"
            )
        lines.append("targets (model / target):")
        for t, y, f, s in zip(self.targets, self.model, self.factors, self.spun):
            lab = t.label or f"{t.output} @ v0={float(t.maneuver.v0):g}"
            lines.append(
                f"  {lab:34s} target {t.value:.4g}  model {y:.4g}  factor {f:.3f}"
                + ("  (spins)" if s else "")
            )
        for t, why in self.excluded:
            lines.append(f"  excluded: {t.label or t.output}: {why}")
        if u is not None and u.identifiability["poorly_determined"]:
            lines.append("poorly determined: " + "; ".join(u.identifiability["poorly_determined"]))
        lines.append(
            f"cost {self.cost:.4g} after {self.iterations} iterations"
            + ("" if self.converged else " (not converged)")
        )
        return "\n".join(lines)


def _group_maneuvers(targets):
    """Distinct manoeuvres (as tuples) and, per target, the index of its manoeuvre."""
    keys, index = [], []
    for t in targets:
        k = tuple(float(getattr(t.maneuver, f)) for f in MANEUVER_FIELDS)
        if k not in keys:
            keys.append(k)
        index.append(keys.index(k))
    return keys, np.asarray(index)


def _model_function(params, names, targets, *, log_space, log_params, dt, n_steps):
    keys, index = _group_maneuvers(targets)
    dtype = jnp.result_type(params.vehicle.m)
    man = Maneuver(
        **{f: jnp.asarray([k[i] for k in keys], dtype) for i, f in enumerate(MANEUVER_FIELDS)}
    )
    outputs = [t.output for t in targets]
    target = np.asarray([t.value for t in targets], dtype=float)
    sigma = np.asarray([1.0 if t.sigma is None else float(t.sigma) for t in targets])
    needs_table = any(n.split(".")[0] in ("road", "rubber") and n not in TABLE_FREE for n in names)
    shared = None if needs_table else friction_table(params)
    dt_arr = jnp.asarray(dt, dtype)
    idx = jnp.asarray(index)

    def to_theta(z):
        return jnp.where(jnp.asarray(log_params), jnp.exp(z), z)

    def model(z):
        theta = to_theta(z)
        p = with_leaves(params, {n: theta[i] for i, n in enumerate(names)})
        table = (
            build_friction_table(p.road, p.rubber)
            if shared is None
            else shared.replace(scale=p.road.mu_scale)
        )
        s = jax.vmap(lambda m: summary_run(p, m, table, dt_arr, n_steps))(man)
        flat = flat_summary(s)
        y = jnp.stack([flat[o][idx[i]] for i, o in enumerate(outputs)])
        return y, s.spun[idx]

    def residuals(z):
        y, spun = model(z)
        if log_space:
            r = jnp.log(jnp.abs(y)) - jnp.log(np.abs(target))
        else:
            r = y - target
        return r / sigma, (y, spun)

    return residuals, to_theta


def calibrate(
    params,
    leaves,
    targets,
    *,
    log_space: bool = True,
    log_params=None,
    dt: float = DEFAULT_DT,
    duration=None,
    bounds=None,
    exclude_spun: bool = True,
    max_iter: int = 30,
    tol: float = 1e-10,
    progress: bool = False,
) -> Calibration:
    """Fit parameter leaves to target summaries by Levenberg–Marquardt least squares.

    Residuals r_k = (log|y_k(θ)| − log|t_k|)/σ_k in log space (default), else
    (y_k − t_k)/σ_k; the Jacobian comes from ``jax.jacfwd`` through the simulation, and
    each trial step solves (JᵀJ + λ diag JᵀJ) Δ = −Jᵀr (:func:`twqd_jax.lm_step`:
    Marquardt's scaling, Nielsen's update of λ; one simulation batch per iteration).

    Args:
        params: start :class:`~twqd_jax.Params` (scalar leaves).
        leaves: paths of the leaves to fit, e.g. ``["rubber.wear_a", "rubber.wear_b"]``.
        targets: sequence of :class:`Target`.
        log_space: fit log outputs (targets must be non-zero and of the model's sign).
        log_params: per leaf (or one bool), fit log θ; default: True for positive leaves.
        dt: RK4 step [s].  duration: horizon [s] (default: long enough for every run).
        bounds: optional dict path → (low, high) in the leaf's SI unit; trial points are
            clipped into them.
        exclude_spun: leave out targets whose run spins at the start values (the paper's
            trends are read on runs that do not spin, docs/model.md §9); they are listed
            in ``excluded``.
        max_iter: iteration limit (trial steps, 1–1000).
        tol: stop when an accepted step lowers the cost by at most this relative, or
            moves the fitted (log) values by at most this relative, in (0, 1); the fit
            also stops on a scaled gradient (cosine) below ``GTOL`` = 1e-8 or a zero
            residual.
        progress: print each accepted iteration to stderr.

    Returns:
        :class:`Calibration`.

    Raises:
        ValueError: unknown leaf or output, a zero target in log space, no usable targets,
            or fewer targets than leaves without known sigmas.
    """
    names = tuple(leaves)
    if not names:
        raise ValueError("leaves must name at least one parameter leaf, e.g. 'rubber.wear_a'")
    if len(set(names)) != len(names):
        raise ValueError(f"leaves must be distinct, got {names}")
    theta0 = np.asarray([float(get_leaf(params, n)) for n in names])
    targets = tuple(targets)
    if not targets:
        raise ValueError("targets must hold at least one Target")
    for t in targets:
        if not isinstance(t, Target):
            raise ValueError(f"targets must be Target objects, got {type(t).__name__}")
        if t.output not in FLAT_OUTPUTS:
            raise ValueError(f"Target.output {t.output!r} is not one of {', '.join(FLAT_OUTPUTS)}")
        if log_space and not (math.isfinite(t.value) and t.value != 0):
            raise ValueError(
                f"Target {t.label or t.output}: value must be finite and non-zero "
                f"in log space, got {t.value}"
            )
        if t.sigma is not None and not (t.sigma > 0):
            raise ValueError(f"Target {t.label or t.output}: sigma must be positive, got {t.sigma}")
        check_maneuver(t.maneuver, constant_for="calibrate")
    check_dt(dt)
    if not (isinstance(max_iter, (int, np.integer)) and 1 <= max_iter <= 1000):
        raise ValueError(f"max_iter must be an integer in 1..1000, got {max_iter!r}")
    if not (0.0 < float(tol) < 1.0):
        raise ValueError(f"tol must be in (0, 1), got {tol}")
    if log_params is None:
        log_params = tuple(bool(x > 0) for x in theta0)
    elif isinstance(log_params, bool):
        log_params = (log_params,) * len(names)
    log_params = tuple(bool(x) for x in log_params)
    for n, lp, x in zip(names, log_params, theta0):
        if lp and not x > 0:
            raise ValueError(f"leaf {n} = {x} cannot be fitted in log space (must be positive)")
    bounds = dict(bounds or {})
    for k in bounds:
        if k not in names:
            raise ValueError(f"bounds names {k!r}, which is not among the fitted leaves {names}")
    if duration is None:
        man_all = Maneuver(
            **{
                f: np.asarray([float(getattr(t.maneuver, f)) for t in targets])
                for f in MANEUVER_FIELDS
            }
        )
        duration = horizon(params, man_all)
    n_steps = n_steps_for(duration, dt)

    z0 = np.where(log_params, np.log(np.abs(theta0) + (theta0 == 0)), theta0)

    def value_and_jacobian(tgts):
        res_fn, to_theta = _model_function(
            params, names, tgts, log_space=log_space, log_params=log_params, dt=dt, n_steps=n_steps
        )

        def with_aux(z):
            r, aux = res_fn(z)
            return r, (r, aux)

        jac = jax.jacfwd(with_aux, has_aux=True)

        def evaluate(z):
            J, (r, aux) = jac(z)
            return r, J, aux

        # one compiled function serves the start check and every trial step
        return jax.jit(evaluate), to_theta

    evaluate, to_theta = value_and_jacobian(targets)
    excluded = []
    at_start = evaluate(jnp.asarray(z0))  # (r, J, (y, spun)) at the start values
    if exclude_spun:
        spun0 = np.asarray(at_start[2][1])
        if np.any(spun0):
            excluded = [
                (t, "the run spins at the start values") for t, s in zip(targets, spun0) if s
            ]
            targets = tuple(t for t, s in zip(targets, spun0) if not s)
            if not targets:
                raise ValueError(
                    "every target's run spins; nothing left to fit "
                    "(exclude_spun=False to fit them anyway)"
                )
            evaluate, to_theta = value_and_jacobian(targets)
            at_start = None
    all_sigma = all(t.sigma is not None for t in targets)
    if not all_sigma and len(targets) <= len(names):
        raise ValueError(
            f"{len(targets)} target(s) for {len(names)} leaves: give every Target a "
            f"sigma, or more targets than leaves, to state an uncertainty"
        )

    lo = np.full(len(names), -np.inf)
    hi = np.full(len(names), np.inf)
    for i, n in enumerate(names):
        if n in bounds:
            b_lo, b_hi = (float(v) for v in bounds[n])
            lo[i], hi[i] = (
                ((math.log(b_lo) if b_lo > 0 else -np.inf), math.log(b_hi))
                if log_params[i]
                else (b_lo, b_hi)
            )

    z = np.clip(z0, lo, hi)
    if at_start is None or not np.array_equal(z, z0):
        at_start = evaluate(jnp.asarray(z))

    def report(state):
        theta = np.asarray(to_theta(state.z))
        print(
            f"twqd calibrate: iteration {int(state.it)}: cost {float(state.loss):.6g}, "
            + ", ".join(f"{n}={v:.6g}" for n, v in zip(names, theta)),
            file=sys.stderr,
        )

    bounded = bool(np.any(np.isfinite(lo)) or np.any(np.isfinite(hi)))
    state, history = _least_squares(
        evaluate, z, at_start, lower=lo if bounded else None, upper=hi if bounded else None,
        max_iter=max_iter, gtol=GTOL, ftol=tol, xtol=tol, on_accept=report if progress else None,
    )  # fmt: skip
    J, r, cost = state.J, state.r, float(state.loss)
    y, spun = state.aux
    theta = np.asarray(to_theta(jnp.asarray(state.z)))
    # Jacobian in physical units: ∂r/∂θ = ∂r/∂z · dz/dθ (dz/dθ = 1/θ for log leaves)
    dz_dtheta = np.where(log_params, 1.0 / np.where(theta != 0, theta, 1.0), 1.0)
    J_phys = J * dz_dtheta[None, :]
    uncertainty = gauss_newton_uncertainty(
        J_phys, r, names, theta, residual_variance=1.0 if all_sigma else None
    )
    fitted = with_leaves(params, {n: float(v) for n, v in zip(names, theta)})
    target = np.asarray([t.value for t in targets])
    return Calibration(
        params=fitted,
        names=names,
        values=theta,
        initial=theta0,
        targets=targets,
        excluded=tuple(excluded),
        model=y,
        factors=y / target,
        residuals=r,
        cost=cost,
        history=tuple(history),
        iterations=int(state.it),
        converged=bool(state.converged),
        spun=spun,
        uncertainty=uncertainty,
    )


def _least_squares(evaluate, z0, at_start, *, lower, upper, max_iter, gtol, ftol, xtol,
                   on_accept=None):  # fmt: skip
    """Levenberg–Marquardt (:func:`twqd_jax._lm.lm_step`) on one problem, from Python.

    ``evaluate(z)`` returns (r, J, aux) at a point; ``at_start`` is its value at ``z0``;
    ``lower``, ``upper``: (p,) bounds on z or None.
    Calibration drives the jitted step from a Python loop rather than a
    ``lax.while_loop``: the evaluation at the start values decides which targets are
    left out (spinning runs) before any iteration, and it is reused as the solver's first
    evaluation, so one compiled residual + Jacobian function serves the check and every
    trial; an iteration costs a batch of simulations (~0.1–1 s), next to which the
    Python step is negligible; and progress prints as iterations complete.

    Returns:
        (final :class:`~twqd_jax._lm.LMState` as NumPy, the loss after the start and
        after each accepted iteration).
    """
    box = {k: jnp.asarray(v) for k, v in dict(lower=lower, upper=upper).items() if v is not None}
    step = jax.jit(functools.partial(lm_step, **box))
    tols = dict(gtol=gtol, ftol=ftol, xtol=xtol, max_iter=max_iter)
    r, J, aux = at_start
    state = step(lm_init(jnp.asarray(z0), r, aux), r, J, aux, **tols)
    history = [float(state.loss)]
    while not bool(state.done):
        state = step(state, *evaluate(state.z_try), **tols)
        if float(state.loss) < history[-1]:
            history.append(float(state.loss))
            if on_accept is not None:
                on_accept(state)
    return jax.tree_util.tree_map(np.asarray, state), history
