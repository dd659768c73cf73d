"""Weighted least-squares misfit between observed and simulated mark deposit.

Forward model. The manoeuvre is integrated with the engine's own step
(:func:`twqd_jax.model_step`, so the states are those of :func:`twqd_jax.simulate`) in
the engine's time loop (:func:`twqd_jax.run_steps`), keeping only each wheel's path
length and deposit per metre; every reading is then the mean deposit over its measurement cell
(:func:`inverse._observations.cell_means`).

Noise model. Without a ``sigma`` column a reading y of a cell whose true mean is f has
variance (ρ·f)² + a²: a multiplicative part ρ (default 5%) and an additive floor
a = φ·max(y) (φ default 2% of the largest reading). The residual is taken after the
variance-stabilising transform of that model,

    g(x) = asinh(ρ·x / a) / ρ,        r_i = g(y_i) − g(k·f_i),

which has unit variance to first order (g′(f) = 1/√((ρf)² + a²)) and a fixed objective
(the weights do not depend on the unknowns, so there is no bias from a prediction-
dependent weight). g is linear near zero and logarithmic above a/ρ, so zero readings past
a mark's end weigh in with the floor's large weight, and a simulated mark that runs past
the observed end (or stops short of it) pays in proportion, with a non-vanishing
gradient: that fixes the mark length, hence v0. Only ρ/φ matters for the estimate; the
overall noise level is estimated from the residuals (Gauss–Newton,
:mod:`inverse._uncertainty`). With a ``sigma`` column the residuals are the plain
r_i = (y_i − k·f_i)/σ_i.

Relative mode. When the intensity unit is arbitrary, the readings are y ≈ k·f with an
unknown scale k > 0 (observation units per kg/m). The scale is a nuisance parameter
eliminated in closed form, as the weighted least-squares scale for the current
prediction, k*(θ) = Σ w y f / Σ w f², w = 1/σ² (the given sigmas, or the noise model's
variance at the readings, 1/((ρy)² + a²)). With given sigmas this is the exact minimiser
over k (variable projection); with the noise model it is the weighted-LS scale, exact on
noise-free data and consistent with noise. The residuals are differentiated through
k*(θ), so the Jacobian and the covariance of the remaining unknowns account for the
eliminated scale (one degree of freedom is deducted from the residual variance).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

import twqd_jax as tj

from ._observations import cell_means

DEFAULT_REL = 0.05  # multiplicative part of the noise model (relative std of a reading)
DEFAULT_FLOOR = 0.02  # additive floor, fraction of the largest observed deposit
TINY = 1e-300
# state leaves the marks do not depend on: not integrated in the fit's time loop
HELD = ("x", "y", "yaw", "wear", "distance", "moving_time", "e_brake", "e_roll", "e_aero",
        "e_damp", "e_fric", "e_nc")


def simulate_marks(params, maneuver, table, wheel, lo, hi, *, dt, n_steps, axis_name=None,
                   stage_loop=True, impact_at=None, seen=None, anchor=0.0, reverse=False,
                   checkpoint="none", limit=None):  # fmt: skip
    """Simulated mean deposit over each measurement cell, and run diagnostics.

    Args:
        params: :class:`twqd_jax.Params`.  maneuver: :class:`twqd_jax.Maneuver` (scalars).
        table: friction table of ``params`` (its ``scale`` is the friction scale used).
        wheel: (M,) int wheel index per reading.  lo, hi: (M,) cell edges [m].
        dt: step [s] (traced scalar).  n_steps: number of steps (static, the horizon).
        limit: optional traced horizon in steps ≤ ``n_steps``, which then only sizes the
            compiled loop (:func:`twqd_jax.steps_bucket`: nearby horizons share it).
        axis_name: name of an enclosing ``vmap`` axis (the solver's starts), or None.
        stage_loop: RK4 stages in an inner loop (one RHS copy in the program: ~3× faster
            to compile under ``jacfwd``, what the solver uses) or inline (a faster
            primal run; the benchmarks' forward baseline).
        impact_at: distance of the point of impact along the path [m] (traced), or None
            (the marks end at rest). The vehicle is frozen at the first step whose state
            has passed it on the longest observed wheel path (an event of the step, per
            start, so the starts keep one shared trip count) and the loop ends there.
        seen: (4,) 1 for an observed wheel (with ``impact_at``).
        anchor: a zero that depends on every fitted input (:func:`twqd_jax.carry_anchor`
            and any fitted parameter leaf).
        reverse, checkpoint: the reverse-mode loop of :func:`twqd_jax.run_steps` (blocks
            of 50 steps, skipped once the vehicle is frozen, so ``jax.grad`` passes; the
            history fit, :mod:`inverse._histories`) and its memory mode; default the
            forward-mode ``while_loop`` described below.

    The time loop is a ``lax.while_loop`` that ends at the horizon or once the stop latch
    has fallen below ``GATE_DONE`` (the vehicle is frozen: every later step would leave
    the path and deposit unchanged to ~1e-13 relative), so a 4 s stop in a 7.5 s horizon
    costs 4 s of steps. Under the solver's ``vmap`` over starts the loop runs until the
    last start has stopped (``lax.pmax`` over ``axis_name``: one shared, unbatched trip
    count, so the series buffers are written in place and not selected per start).
    Forward-mode derivatives (``jax.jvp``/``jacfwd``, which the solver uses) pass through
    the loop; reverse mode does not (``while_loop`` has no transpose).

    Returns:
        (f, info): ``f`` (M,) cell means [kg/m]; ``info`` dict with ``gate`` (the stop
        latch at the end of the loop, ≈0 once stopped), ``path_end`` (4,) [m], ``steps``
        and ``speed_end`` (the speed at the end of the loop [m/s]: at an impact, the speed
        interpolated to the impact point itself (:func:`_end_at_impact`); ≈0 at rest).
    """
    step = tj.model_step(maneuver, params, table, stage_loop=stage_loop, hold=HELD)
    stop_when = None
    if impact_at is not None:
        model = step

        def passed(state):
            return jnp.max(jnp.where(seen > 0, state.path, 0.0)) >= impact_at

        def step(state, t, dt):
            new, aux = model(state, t, dt)
            hit = passed(state)
            return jax.tree_util.tree_map(lambda a, b: jnp.where(hit, a, b), state, new), aux

        stop_when = passed

    def speed_of(state):
        return jnp.sqrt(state.u**2 + state.v**2 + 1e-12)

    # the speed series only where it is read (at an impact): a stop's loop stays as it was
    extra = (lambda state: (speed_of(state),)) if impact_at is not None else (lambda state: ())
    final, _, rows, k_end = tj.run_steps(
        step, tj.initial_state(params, maneuver.v0, maneuver.anti_lock), n_steps, dt,
        moving=tj.still_moving,
        record=lambda state, aux: (state.path, aux["deposit"]) + extra(state),
        # after the last step the vehicle stands still: path held, no further deposit
        tail=lambda state: (state.path, jnp.zeros_like(state.path)) + extra(state),
        stop_when=stop_when, axis_name=axis_name, reverse=reverse, checkpoint=checkpoint,
        anchor=tj.carry_anchor(maneuver, table) + anchor,
        # forward mode: the step in a conditional keeps the loop body on the calling
        # thread (docs/model.md §7.6; the 4-unknown Jacobian 1.22x faster, equal to the
        # last bit); reverse mode runs slower with it
        small_body=not reverse, limit=limit,
    )  # fmt: skip
    path, dep = rows[0], rows[1]
    speed_end = speed_of(final)
    if impact_at is not None:
        dep, speed_end = _end_at_impact(path, dep, rows[2], final.path, seen, impact_at)
    f = cell_means(path, dep, wheel, lo, hi)
    return f, dict(gate=final.gate, path_end=final.path, steps=k_end, speed_end=speed_end)


def _end_at_impact(path, dep, speed, path_final, seen, impact_at):
    """The last step's deposit and the speed at the impact point, smooth in the unknowns.

    The loop ends at the first state past the impact (up to one step's travel past it).
    Its row would carry the tail's zero deposit (or, in a start of a vmapped batch that
    waits for the others, the frozen state's own): the trapezoid over the last step
    then depends on which step happens to cross the point, and the cell that ends at the
    impact jumps by up to ~20% as v0 moves by 0.02% (a rugged misfit with many false
    minima). Here the rows from the first frozen one on hold the last moving row's
    deposit (the last step's rate held to its end), and the speed is interpolated along
    the longest observed path to the impact point itself.

    Args:
        path, dep, speed: (n, 4), (n, 4), (n,) rows of the loop.  path_final: (4,) the
            final (frozen) path [m].  seen: (4,) observed wheels.  impact_at: [m].

    Returns:
        (dep, speed_at_impact): the corrected (n, 4) deposit rows and the speed [m/s].
    """
    n = path.shape[0]
    rows = jnp.arange(n)[:, None]
    first = jnp.argmax(path >= path_final[None, :], axis=0)  # first frozen row, per wheel
    d_prev = jnp.take_along_axis(dep, jnp.maximum(first - 1, 0)[None, :], axis=0)[0]
    dep = jnp.where(rows >= first[None, :], d_prev[None, :], dep)
    longest = jnp.max(jnp.where(seen[None, :] > 0, path, 0.0), axis=1)  # (n,) non-decreasing
    k = jnp.clip(jnp.searchsorted(longest, impact_at, side="left"), 1, n - 1)
    p0, p1 = longest[k - 1], longest[k]
    w = jnp.clip((impact_at - p0) / jnp.maximum(p1 - p0, 1e-12), 0.0, 1.0)
    return dep, speed[k - 1] + w * (speed[k] - speed[k - 1])


def vst(x, rel, a):
    """Variance-stabilising transform g(x) = asinh(ρx/a)/ρ of the noise model (x ≥ 0)."""
    return jnp.arcsinh(rel * x / a) / rel


def weighted_residuals(f, y, sigma, mask, *, use_sigma, relative, rel, floor):
    """Weighted residuals of the noise model (module docstring), shape (M,).

    Args:
        f: (M,) predicted cell means [kg/m].  y: (M,) readings.  sigma: (M,) given
            standard deviations (ignored unless ``use_sigma``).  mask: (M,) 1 for a real
            reading, 0 for padding.
        use_sigma, relative: booleans (may be traced).
        rel: multiplicative noise fraction ρ.  floor: floor fraction φ.

    Returns:
        (r, k): residuals (M,) (0 on padding) and the intensity scale k (observation
        units per kg/m; 1 in absolute mode).
    """
    f = f * mask
    y = y * mask
    a = floor * jnp.max(y)
    w = mask * jnp.where(use_sigma, 1.0 / sigma**2, 1.0 / ((rel * y) ** 2 + a**2))
    k_ls = jnp.sum(w * y * f) / jnp.maximum(jnp.sum(w * f * f), TINY)
    k = jnp.where(relative, k_ls, 1.0)
    r_sig = (y - k * f) / sigma
    r_vst = vst(y, rel, a) - vst(k * f, rel, a)
    r = jnp.where(use_sigma, r_sig, r_vst) * mask
    return r, k


def whiten(r, prev, has_prev, rho):
    """AR(1) whitening of residuals along each wheel's mark, shape (M,).

    With reading errors e_i = ρ e_{i−1} + innovation (ρ the correlation of neighbouring
    readings of one wheel), the innovations (r_i − ρ r_{i−1}) / √(1 − ρ²) (the first
    reading of a wheel as it is) are independent with the variance of r: a least-squares
    fit on them is generalised least squares with the AR(1) covariance, so correlated
    errors do not shrink the interval (docs/model.md §8.14).

    Args:
        r: (M,) residuals.  prev: (M,) index of the previous reading of the same wheel.
        has_prev: (M,) 1 where there is one, else 0.  rho: ρ in [0, 1).
    """
    rp = rho * has_prev
    return (r - rp * r[prev]) / jnp.sqrt(1.0 - rp * rp)
