"""Multi-start Levenberg–Marquardt on the mark misfit, and its start design (docs/model.md §8).

Optimiser choice. The misfit is a sum of squares of m ≈ 10²–10³ weighted residuals in
p ≤ 6 unknowns, and one forward-mode pass through the time loop (``jax.jacfwd``: p
tangents carried alongside the state) gives the full Jacobian for about the cost of a
few simulations. That is exactly the setting of Levenberg–Marquardt (Gauss–Newton with an
adaptive trust region, :mod:`twqd_jax`'s one solver, :func:`twqd_jax.lm_step`): it uses
the curvature JᵀJ that the residual structure provides for free, is invariant to the very
different scales of the unknowns, converges in ~5–20 iterations from a start within the
basin, and its final Jacobian is the one the Gauss–Newton covariance needs. A first-order
method (optax L-BFGS, Adam) sees only the gradient Jᵀr, needs tens to hundreds of
iterations each with a line search of extra simulations, and a reverse-mode pass through
a several-thousand-step time loop; on this problem it is 5–20× slower for the same
tolerance.

Layout. All starts run in one jitted ``lax.while_loop``; each pass evaluates the residuals
and Jacobian of every start once (vmapped over the starts, axis :data:`START_AXIS`, so that
the time loops of :func:`inverse._loss.simulate_marks` share one trip count) and then takes
one LM step per start. One evaluation per pass keeps a single copy of the forward-mode
simulation in the compiled program (half the compile time of an evaluate-then-iterate
layout). The search ends when every start has finished, or once ``AGREE`` starts have
converged to the same lowest loss.

Starts (:func:`start_design`). A fixed-seed Latin hypercube (:func:`twqd_jax.latin_hypercube`,
the design the sweeps use) around the skid-formula estimate, with torques that stop each
start's v0 within the observed mark and a front-biased brake balance. The design never
uses the truth; tests check that no start lies within 2% of it.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

import twqd_jax as tj

from ._problem import dtheta_dz, residuals_z, theta_from_z, z_from_theta

MAX_ITER = 40  # iteration cap of the final stage
GTOL = 1e-6  # scaled-gradient (cosine) tolerance
# relative loss change of an accepted step: 1e-6 of a loss that, weighted by the noise
# level, is ½χ² ≈ m/2 ≈ 100–200 moves the loss by ~1e-4, i.e. the estimate by ~0.01 of its
# standard deviation (a change of ½χ² by ½ is one standard deviation); 1e-10 made LM crawl
# along the mark-length valley to its cap (example: 34–40 iterations a refit, now 12–14)
FTOL = 1e-6
XTOL = 1e-9  # relative step in z
GUIDE_ITER = 25  # iteration cap of the guided first stage
GUIDE_TOL = dict(gtol=1e-5, ftol=1e-6, xtol=1e-7)  # looser tolerances of the first stage
START_AXIS = "start"  # name of the vmap over the starts (see inverse._loss.simulate_marks)
AGREE = 3  # starts converged to the same best loss that end the search
# relative loss difference within which converged starts agree: 1e-4 of ½χ² ≈ 100–200 is
# 0.01–0.02, the loss change of a step of ~0.15 standard deviations (at 1e-6, starts at the
# same optimum differed by more and the search ran on to the last start's cap)
AGREE_RTOL = 1e-4


# ---------------------------------------------------------------------------------------
# start design
# ---------------------------------------------------------------------------------------
def start_design(unknowns, bounds, v_skid, n_starts, seed, *, mark_length, vehicle,
                 known=None, centers=None, impact=None):  # fmt: skip
    """Starts (n_starts, p) in physical units, seeded around the skid-formula estimate.

    A fixed-seed Latin hypercube (:func:`twqd_jax.latin_hypercube`, points at 20–80% of
    their strata) over v0 ∈ [0.6, 1.05]·v_skid [m/s], the brake balance
    β = T_rear/T_front ∈ [0.35, 0.9] (rear brakes are proportioned lower: a start with more
    rear than front torque locks the rear and spins, where the misfit is rough), steering
    ∈ [−2, 2] rad and friction scale ∈ [0.8, 1.25]. The total torque T_F + T_R [N m] of a
    start is the one that stops that v0 within the longest mark d [m] at the brake-limited
    deceleration v0²/(2d) (:func:`twqd_jax.brake_torque_for`: m·R_e·v0²/(4d)), scaled by a
    factor in [0.8, 1.25]. Everything is clipped into the bounds; a design never contains
    the truth, except by a measure-zero coincidence (the tests check a 2% margin).

    Args:
        unknowns: names.  bounds: (p, 2) [units of ``inverse.UNITS``].
        v_skid: skid-to-stop v0 [m/s].  n_starts: number of starts.  seed: design seed.
        mark_length: longest mark [m].  vehicle: :class:`twqd_jax.VehicleParams`.
        known: dict of the known manoeuvre fields (``v0`` [m/s] and the torques [N m]
            are used when they are not unknowns).
        centers: dict name → prior mean [SI]: a quantity with a prior starts there.
        impact: None at rest; at an impact, ``(v_rest, prior)``: the skid-to-stop speed
            over the mark [m/s] and whether an impact-speed prior set ``v_skid``. The
            starts then brake at the full-slide deceleration v_rest²/(2d) = μg over the
            mark, with v0 ∈ [1, 1.6]·v_rest without a prior ([0.9, 1.15]·v_skid with one).
    """
    known = dict(known or {})
    rng_u = tj.latin_hypercube(np.random.default_rng(seed), n_starts, 5, jitter=(0.2, 0.8))
    col = {k: rng_u[:, i] for i, k in enumerate(("v0", "beta", "steer", "mu", "torque"))}
    v0 = (0.6 + 0.45 * col["v0"]) * v_skid
    decel = v0**2 / (2.0 * max(mark_length, 1.0))
    if impact is not None:
        v_rest, with_prior = impact
        v0 = (0.9 + 0.25 * col["v0"]) * v_skid if with_prior else (1.0 + 0.6 * col["v0"]) * v_rest
        decel = np.full(n_starts, v_rest**2 / (2.0 * max(mark_length, 1.0)))
    if "v0" not in unknowns:
        v0 = np.full(n_starts, float(known["v0"]))
        if impact is None:
            decel = v0**2 / (2.0 * max(mark_length, 1.0))
    beta = 0.35 + 0.55 * col["beta"]
    total = np.asarray(tj.brake_torque_for(vehicle, decel), float) * (0.8 + 0.45 * col["torque"])
    t_front = total / (1.0 + beta)
    t_rear = total - t_front
    if "brake_torque_front" not in unknowns and "brake_torque_rear" in unknowns:
        t_rear = np.maximum(total - float(known["brake_torque_front"]), 0.25 * total)
    if "brake_torque_rear" not in unknowns and "brake_torque_front" in unknowns:
        t_front = np.maximum(total - float(known["brake_torque_rear"]), 0.5 * total)
    pool = dict(
        v0=v0, brake_torque_front=t_front, brake_torque_rear=t_rear,
        steering_wheel_angle=-2.0 + 4.0 * col["steer"], mu_scale=0.8 + 0.45 * col["mu"],
    )  # fmt: skip
    pool.update({k: np.full(n_starts, float(v)) for k, v in (centers or {}).items()})
    out = np.empty((n_starts, len(unknowns)))
    for j, (u, (lo, hi)) in enumerate(zip(unknowns, bounds)):
        x = pool.get(u, lo + (0.1 + 0.4 * col["torque"]) * (hi - lo))
        pad = 1e-3 * (hi - lo)
        out[:, j] = np.clip(x, lo + pad, hi - pad)
    return out


def problem_starts(prob, n_starts, seed) -> np.ndarray:
    """Physical starts (n_starts, p) of :func:`start_design` for a :class:`Problem`."""
    known = {k: float(getattr(prob.base, k)) for k in tj.MANEUVER_FIELDS}
    impact = (prob.v_skid_rest, prob.impact_prior is not None) if prob.impact else None
    return start_design(prob.names, prob.bounds, prob.v_skid, n_starts, seed,
                        mark_length=prob.skid_distance, vehicle=prob.params.vehicle,
                        known=known, centers={pr.name: pr.mean for pr in prob.priors},
                        impact=impact)  # fmt: skip


# ---------------------------------------------------------------------------------------
# the vmapped solver
# ---------------------------------------------------------------------------------------
def _value_and_jac(z, data, names, n_steps, impact):
    """Residuals, Jacobian ∂r/∂z and diagnostics of one start, in one forward-mode pass
    (under the vmap over the starts: the time loops share one trip count). The
    diagnostics carry ``dspeed``, the gradient of the final speed (the impact speed) in z."""

    def f(zz):
        r, aux = residuals_z(zz, data, names=names, n_steps=n_steps, impact=impact,
                             axis_name=START_AXIS)  # fmt: skip
        return (r, aux["speed_end"]), (r, aux)

    (J, dspeed), (r, aux) = jax.jacfwd(f, has_aux=True)(z)
    return r, J, dict(aux, dspeed=dspeed)


@partial(jax.jit, static_argnames=("names", "n_steps", "impact"))
def _solve(z0, data, settings, *, names, n_steps, impact=False):
    """All starts (S, p) in one jitted loop, each pass vmapped over the starts.

    The first pass evaluates the starts; each further pass is one LM iteration of every
    start. The loop ends when every start has finished (converged, stalled or at the cap
    ``settings["max_iter"]``), or once ``AGREE`` starts (or all, if fewer) have converged
    to the same lowest loss (relative ``AGREE_RTOL``): further iterations of the others
    could only find that optimum again or a worse one; those are marked
    ``STOPPED_AGREED``. Tolerances, the cap, the guide weight and the noise weights are
    traced, so every stage shares one compile.
    """
    r_like, aux_like = jax.eval_shape(
        lambda z: residuals_z(z, data, names=names, n_steps=n_steps, impact=impact), z0[0]
    )
    aux_like = dict(aux_like, dspeed=jax.ShapeDtypeStruct(z0.shape[1:], z0.dtype))
    init = jax.vmap(lambda z: tj.lm_init(z, r_like, aux_like))(z0)
    n_agree = min(AGREE, z0.shape[0])

    def agreed(st):
        best = jnp.min(jnp.where(st.converged, st.loss, jnp.inf))
        same = st.converged & (st.loss <= best * (1 + AGREE_RTOL) + 1e-20)
        return jnp.sum(same) >= n_agree

    def cond(st):
        return jnp.any(~st.done) & ~agreed(st)

    def one(st):
        r, J, aux = _value_and_jac(st.z_try, data, names, n_steps, impact)
        return tj.lm_step(st, r, J, aux, **settings)

    st = jax.lax.while_loop(cond, jax.vmap(one, axis_name=START_AXIS), init)
    stopped = ~st.done & agreed(st)
    return st._replace(
        done=st.done | stopped,
        result=jnp.where(stopped, tj.LMResult.STOPPED_AGREED, st.result).astype(jnp.int32),
    )


def _settings(max_iter, gtol, ftol, xtol) -> dict:
    return dict(max_iter=jnp.asarray(max_iter, jnp.int32), gtol=jnp.asarray(gtol),
                ftol=jnp.asarray(ftol), xtol=jnp.asarray(xtol))  # fmt: skip


def solve(prob, theta0, *, max_iter=MAX_ITER, guide_iter=GUIDE_ITER, data=None,
          z0=None) -> dict:
    """Run the vmapped LM from physical starts ``theta0`` (S, p) of a :class:`Problem`.

    Two stages share one compiled loop. Stage 1 adds, per observed wheel, a guide
    residual (observed − simulated mark length)/(a tenth of the reading spacing): the loss
    alone sees the mark's end only through the one cell it lies in, so LM would move it
    about a cell per iteration; the guide moves it in one or two. Stage 2 drops the guide
    and converges on the loss itself, which alone defines the estimate and its
    covariance.

    Args:
        prob: the :class:`Problem`.  theta0: (S, p) physical starts.
        max_iter, guide_iter: iteration caps of the stages (``guide_iter`` 0: no guide).
        data: the data arrays of the final stage (default ``prob.with_guide(0)``; a refit
            passes :meth:`Problem.with_noise`).  z0: solver coordinates to start from
            instead of ``theta0``.

    Returns:
        dict of NumPy arrays over the starts: ``z`` (S, p) solver coordinates, ``theta``
        (S, p) physical unknowns, ``r`` (S, rows) residuals, ``J`` (S, rows, p) their
        Jacobian in z, ``aux`` (diagnostics of :func:`inverse._problem.residuals_theta`,
        with ``dspeed`` (S, p) the final speed's gradient in z), ``loss`` (S,) ½Σr²,
        ``it`` (S,) iterations of both stages, ``it_guide`` those of the first,
        ``converged`` (S,) and ``result`` (S,) :class:`twqd_jax.LMResult` codes of the
        final stage.
    """
    lo, hi = prob.bounds[:, 0], prob.bounds[:, 1]
    if z0 is None:
        z = jnp.asarray(z_from_theta(np.asarray(theta0, float), lo, hi))
    else:
        z = jnp.asarray(z0)
    static = dict(names=prob.names, n_steps=prob.n_loop, impact=prob.impact)
    it_guide = np.zeros(z.shape[0], int)
    if guide_iter > 0:
        st = _solve(z, prob.with_guide(1.0), _settings(guide_iter, **GUIDE_TOL), **static)
        z, it_guide = st.z, np.asarray(st.it)
    data = prob.with_guide(0.0) if data is None else data
    st = _solve(z, data, _settings(max_iter, GTOL, FTOL, XTOL), **static)
    st = jax.tree_util.tree_map(np.asarray, st)
    return dict(
        z=st.z, theta=theta_from_z(st.z, lo, hi), r=st.r, J=st.J, aux=st.aux, loss=st.loss,
        it=st.it + it_guide, it_guide=it_guide, converged=st.converged, result=st.result,
    )  # fmt: skip


def evaluate(prob, theta):
    """Loss ½Σr² (S,) and its gradient Jᵀr (S, p) per physical unit at physical points
    ``theta`` (S, p), computed by the optimiser's own compiled code (the solver run for
    zero iterations; with S = the number of starts, no recompilation)."""
    theta = np.atleast_2d(np.asarray(theta, float))
    out = solve(prob, theta, max_iter=0, guide_iter=0)
    g_z = np.einsum("smp,sm->sp", out["J"], out["r"])
    return out["loss"], g_z / dtheta_dz(out["z"], prob.bounds[:, 0], prob.bounds[:, 1])


def best_start(out) -> int:
    """Index of the best start: the lowest loss, preferring a converged start whose loss
    is within ``AGREE_RTOL`` of it (whether the best met a convergence test is reported
    separately; a start stuck at a bound "converges" trivially)."""
    loss = np.where(np.isfinite(out["loss"]), out["loss"], np.inf)
    i = int(np.argmin(loss))
    near = np.nonzero(np.asarray(out["converged"]) & (loss <= loss[i] * (1 + AGREE_RTOL) + 1e-20))[0]
    return int(near[np.argmin(loss[near])]) if near.size else i
