"""Reconstruction: multi-start Levenberg–Marquardt on the mark misfit, then uncertainty.

The entry point :func:`reconstruct` (docs/model.md §8): set up the :class:`Problem`, seed
the starts, run the solver (:mod:`inverse._solver`), redo it with a longer observation
horizon if the fitted vehicle had not stopped, refit with the noise level and the AR(1)
correlation estimated from the residuals (:mod:`inverse._diagnostics`), profile the
misfit in v0 (:mod:`inverse._profile`: v0's interval and estimate), and report the
estimate with its Gauss–Newton (Laplace) uncertainty marginal over the priors
(:func:`twqd_jax.gauss_newton_uncertainty`), the uncertainty budget, the misfit verdict
and the skid-formula baseline.
"""

from __future__ import annotations

import math
import time

import jax
import numpy as np

import twqd_jax as tj

from ._diagnostics import misfit
from ._loss import DEFAULT_FLOOR, DEFAULT_REL
from ._observations import DEFAULT_DT
from ._priors import IMPACT_SPEED
from ._histories import check_profiles, fit_histories, merge
from ._profile import along_valley, profile_interval, profile_v0, unconverged_ends
from ._problem import DEFAULT_UNKNOWNS, FRICTION_SCALE, NOISE, Problem, _assemble, dtheta_dz, \
    sigmoid_np, theta_from_z, z_from_theta
from ._result import Reconstruction
from ._solver import MAX_ITER, best_start, problem_starts, solve

MAX_HORIZON = 150.0  # s: the observation horizon is doubled at most up to this
NOISE_REFITS = 3  # refits with the estimated noise level and correlation, at most
STAGE_B_V0 = (1.0, 0.86, 0.93, 1.07, 1.14)  # v0 factors of stage B's starts
Z95 = 1.959963984540054


def _short(prob, out, best) -> bool:
    """Whether the best start's vehicle neither stopped nor passed the last reading."""
    if prob.impact or float(out["aux"]["gate"][best]) < 0.5:
        return False
    path_end = out["aux"]["path_end"][best][np.unique(prob.obs.wheel)]
    return bool(np.min(path_end) < np.max(prob.obs.cell_edges()[1]))


def _noise(prob, out, best, p):
    """(s², ρ, whitened residuals, dof) of the best start's readings
    (:meth:`Problem.noise_estimate`)."""
    return prob.noise_estimate(out["aux"]["r_data"][best], p)


def _budget(J_groups, cov, grad=None) -> dict:
    """Share of the variance of each unknown (or of ``grad``·θ) from each row group:
    C Hₖ C with C the covariance and Hₖ = JₖᵀJₖ, which sum to C (exact for the linearised
    problem: C = C (Σₖ Hₖ) C)."""
    C = np.asarray(cov)
    if not np.all(np.isfinite(C)):
        return {k: np.full(C.shape[0] if grad is None else 1, np.nan) for k in J_groups}
    out = {}
    for name, Jk in J_groups.items():
        Hk = Jk.T @ Jk
        if grad is None:
            out[name] = np.diag(C @ Hk @ C)
        else:
            g = C @ grad
            out[name] = np.array([float(g @ Hk @ g)])
    total = sum(out.values())
    with np.errstate(invalid="ignore", divide="ignore"):
        return {k: np.where(total > 0, v / total, np.nan) for k, v in out.items()}


def _weighted_groups(prob, out, best, w_noise) -> dict:
    """The Jacobian in physical units at start ``best`` of ``out``, by row group
    (:meth:`Problem.row_groups`), the readings' rows reweighted by ``w_noise`` (the fit
    weighted them by 1/√s2_used; √(s2_used/s2) puts them at the final noise estimate)."""
    lo, hi = prob.bounds[:, 0], prob.bounds[:, 1]
    J = out["J"][best] / np.maximum(dtheta_dz(out["z"][best], lo, hi), 1e-300)[None, :]
    return {g: J[sl] * (w_noise if g == NOISE else 1.0) for g, sl in prob.row_groups().items()}


def _v0_sd(prob, out, best, w_noise) -> float:
    """Gauss–Newton (Laplace) std of v0 [m/s] at start ``best`` of ``out`` (the first step
    of the profile)."""
    J = np.concatenate(list(_weighted_groups(prob, out, best, w_noise).values()))
    try:
        cov = np.linalg.pinv(J.T @ J)
    except np.linalg.LinAlgError:
        return float("nan")
    return float(np.sqrt(max(cov[prob.names.index("v0"), prob.names.index("v0")], 0.0)))


def _stage_b_starts(prob, theta):
    """Starts of stage B (S, p): stage A's best point with v0 scaled by each factor f of
    :data:`STAGE_B_V0` and both torques by f² (the same mark length at the brake-limited
    deceleration, :func:`twqd_jax.brake_torque_for`); with the friction scale fitted,
    each f ≠ 1 once more with the friction scale also scaled by f² (the same mark length
    where the wheels slide and friction limits the deceleration), inside the bounds.
    With the nuisances free, the misfit along the mark-length valley has several minima;
    stage A's point, fitted with the nuisances at their means, need not be in the best
    one (measured on validation cases: the truth's loss below that of the minimum
    reached from stage A alone, 10% away in v0; with the friction-scaled starts two of
    seven missed cases were recovered, docs/model.md §8.12)."""
    sliding = (False, True) if FRICTION_SCALE in prob.names else (False,)
    rows = [along_valley(theta, prob.names, f, sliding=sl)
            for sl in sliding for f in STAGE_B_V0 if not (sl and f == 1.0)]  # fmt: skip
    out = np.stack(rows)
    lo, hi = prob.bounds[:, 0], prob.bounds[:, 1]
    pad = 1e-3 * (hi - lo)
    return np.clip(out, lo + pad, hi - pad)


def _params_at_means(prob):
    """The caller's parameters with every nuisance leaf and the friction scale at its
    prior mean (stage A of :func:`reconstruct`), by the fit's own assembly."""
    theta = np.array([next((pr.mean for pr in prob.priors if pr.name == n), 0.5 * (lo + hi))
                      for n, (lo, hi) in zip(prob.names, prob.bounds)])  # fmt: skip
    _, params, _, _ = _assemble(theta, prob.names, prob.data)
    return jax.tree_util.tree_map(np.asarray, params)


def _stage_a_setup(prob, setup, known):
    """Problem arguments of stage A: the caller's unknowns, a prior manoeuvre field or
    friction scale that is not one of them known at its mean, only the priors on the
    caller's unknowns (and the impact-speed prior, which stays)."""
    known = dict(known or {})
    priors = {}
    for pr in prob.priors:
        if pr.name in prob.primary:
            priors[pr.name] = (pr.mean, pr.sd)
        elif pr.name in tj.MANEUVER_TABLE or pr.name == FRICTION_SCALE:
            known[pr.name] = pr.mean
    return dict(setup, known=known, priors=priors, default_priors=False,
                impact_speed=prob.impact_prior)


def _identifiability(unc, prob, theta) -> dict:
    """Identifiability of the caller's unknowns from their marginal covariance (the
    nuisances integrated out): the verdict of :func:`twqd_jax.gauss_newton_uncertainty`
    on the square root of the marginal information. A nuisance held by its prior is
    expected and not reported; what the nuisances do to the unknowns is in their std."""
    k = len(prob.primary)
    C = np.asarray(unc.covariance)[:k, :k]
    if not np.all(np.isfinite(C)):
        return unc.identifiability
    try:
        L = np.linalg.cholesky(np.linalg.inv(C))
    except np.linalg.LinAlgError:
        return unc.identifiability
    sub = tj.gauss_newton_uncertainty(L.T, np.zeros(k), prob.primary, theta[:k],
                                      residual_variance=1.0)  # fmt: skip
    return sub.identifiability


def reconstruct(obs, params, *, unknowns=DEFAULT_UNKNOWNS, known=None, bounds=None,
                relative=False, n_starts=8, seed=0, dt=DEFAULT_DT, max_iter=MAX_ITER,
                rel=DEFAULT_REL, floor=DEFAULT_FLOOR, duration=None, pad_to=None,
                priors=None, default_priors=True, end="rest", impact_at=None,
                impact_speed=None, profile=True, progress=None, profiles=None,
                smoothness=None) -> Reconstruction:  # fmt: skip
    """Reconstruct the manoeuvre (speed, braking, ...) that laid the observed marks.

    Args:
        obs: :class:`~inverse.MarkObservation` (:func:`~inverse.load_marks`,
            :func:`~inverse.synthesize`).
        params: :class:`twqd_jax.Params` of the vehicle and road (float64).
        unknowns: names among ``v0`` [m/s], ``steering_wheel_angle`` [rad],
            ``brake_torque_front``, ``brake_torque_rear`` [N m per wheel], ``ramp_time``
            [s] and ``mu_scale`` (road friction scale, -).
        known: dict of the other manoeuvre fields (default steering 0 rad, ramp 0.15 s)
            and optionally ``mu_scale``; v0 and both torques must be unknown or known.
        bounds: dict name → (lower, upper) within the physical range ``DEFAULT_BOUNDS``
            (v0 1–70 m/s, torques 0–3000 N m, steering −6…6 rad, ramp 0–1 s: the
            ``fit_lo``/``fit_hi`` of :data:`twqd_jax.MANEUVER_TABLE`; friction scale
            0.3–2); enforced by the smooth reparametrisation.
        relative: readings are intensity in an arbitrary linear unit; the scale is
            eliminated in closed form (:mod:`inverse._loss`).
        n_starts: number of starts (1–64), run together in one vmapped loop.
        seed: seed of the start design.
        dt: RK4 step [s] (default :data:`twqd_jax.DEFAULT_DT`, 5 ms).
        max_iter: iteration cap per start (1–1000).
        rel, floor: noise model (:mod:`inverse._loss`) when ``obs`` has no ``sigma``.
        duration: integration horizon [s] (default
            :func:`inverse._problem.observation_horizon`).
        pad_to: pad the readings to this many rows (default: a multiple of 64), so that
            files of different sizes share one compiled solver.
        priors: dict name → (mean, sd) in SI units: uncertain inputs carried as priors
            (:mod:`inverse._priors`): a parameter leaf (``m`` [kg], ``wear_b``, …),
            ``mu_scale``, ``drag_factor`` (measured full-slide deceleration / g),
            ``impact_speed`` [m/s] or a manoeuvre field that is not an unknown. It
            updates :data:`inverse.DEFAULT_PRIORS`; a value ``None`` removes one.
        default_priors: apply :data:`inverse.DEFAULT_PRIORS` (road friction, mass, wear
            law). ``False``: only ``priors``; with none, the model parameters are taken as
            exact and the result says so.
        end: ``"rest"`` (the vehicle came to rest at the end of its marks) or
            ``"impact"`` (it reached the point of impact still moving).
        impact_at: distance of the impact along the path from the braking onset [m]
            (default: the end of the longest mark); readings past it are not compared.
        impact_speed: (mean, sd) of the speed at the impact [m/s], a prior from a
            momentum or crush analysis (end="impact" only).
        profile: take the 95% interval of v0 from its profile likelihood
            (:mod:`inverse._profile`: every other unknown refitted at each v0 of a grid,
            about 10–20 extra fits) instead of the local curvature alone, and v0's
            estimate as the median of that profile, the other unknowns fitted there.
            ``False``: the best fit and its Laplace interval (faster; too narrow where
            the misfit along the mark-length valley is flat). Not run with ``profiles``:
            the history fit re-estimates v0 and reports its Laplace interval, so the
            constant fit's profile would be discarded.
        progress: optional callable taking one string per stage (the CLI prints them).
        profiles: dict input name → knot count (2–32): ``brake_torque_front``,
            ``brake_torque_rear`` [N m per wheel] or ``steering_wheel_angle`` [rad].
            After the constant-input fit, the history of each named input on that many
            knots evenly spaced over the fitted braking time is estimated together with
            v0 and the other unknowns (:mod:`inverse._histories`: L-BFGS on reverse-mode
            gradients, a second-difference smoothness prior); ``rec.profiles`` holds the
            recovered :class:`twqd_jax.Profile` and ``rec.profiles_std`` each knot's std.
        smoothness: weight λ ≥ 0 of the smoothness prior (dimensionless; default chosen
            by generalised cross-validation). Only with ``profiles``.

    ``known={"anti_lock": True}`` reconstructs a stop with anti-lock brakes (the
    manoeuvre's ``anti_lock`` switch, docs/model.md §4.11): the torques are then the
    demanded ones. The profile likelihood of v0 is not run for it (its refits build
    their own problems without the switch): v0's interval is the Laplace one.

    Returns:
        :class:`Reconstruction`: ``unknowns`` lists every fitted name, nuisances and (at
        an impact) the derived ``impact_speed`` included; ``budget`` splits each
        variance into measurement noise and each prior.

    Raises:
        ValueError: bad unknowns, known values, bounds, priors or settings, naming the
            argument.

    Example:
        >>> import numpy as np, twqd_jax as tj, inverse  # doctest: +SKIP
        >>> obs = inverse.synthesize(tj.default_params(), tj.Maneuver(18.0, 0.0, 700.0, 450.0),
        ...                          np.arange(0.0, 40.0, 0.5))  # doctest: +SKIP
        >>> inverse.reconstruct(obs, tj.default_params()).values["v0"]  # doctest: +SKIP
        18.0...
    """
    say = progress or (lambda msg: None)
    t_start = time.perf_counter()
    if profiles is not None:
        profiles = check_profiles(profiles, smoothness)
    elif smoothness is not None:
        raise ValueError("smoothness is the weight of the history fit's prior: it needs profiles=")
    if not (isinstance(n_starts, (int, np.integer)) and 1 <= n_starts <= 64):
        raise ValueError(f"n_starts must be an integer in 1..64, got {n_starts!r}")
    if not (isinstance(max_iter, (int, np.integer)) and 1 <= max_iter <= 1000):
        raise ValueError(f"max_iter must be an integer in 1..1000, got {max_iter!r}")
    setup = dict(unknowns=unknowns, known=known, bounds=bounds, relative=relative, dt=dt,
                 rel=rel, floor=floor, pad_to=pad_to, priors=priors,
                 default_priors=default_priors, end=end, impact_at=impact_at,
                 impact_speed=impact_speed)  # fmt: skip
    prob = Problem(obs, params, duration=duration, **setup)
    anti_lock = bool(prob.base.anti_lock)
    if anti_lock:
        profile = False  # (not run with ABS so far: v0's interval is the Laplace one)
    names, p = prob.names, len(prob.names)
    where = (f"marks end at an impact {prob.impact_at:.2f} m from the braking onset"
             + (f" ({prob.n_dropped} readings past it not compared)" if prob.n_dropped else "")
             if prob.impact else "marks end at rest")  # fmt: skip
    say(
        f"{prob.obs.n} readings on {', '.join(prob.obs.wheels)}; longest mark "
        f"{prob.skid_distance:.2f} m; {where}; skid formula v0 = {prob.v_skid:.2f} m/s "
        f"(mu = {prob.mu_skid:.3f})"
    )
    for pr in prob.priors:
        say(f"prior: {pr.describe()}")
    # stage A: the caller's unknowns from every start, the nuisances at their prior means
    nuis = [n for n in names if n not in prob.primary]
    setup_a = setup
    if nuis:
        setup_a = _stage_a_setup(prob, setup, known)
        params_a = _params_at_means(prob)
    else:
        params_a = params
    prob_a = Problem(obs, params_a, duration=duration, **setup_a) if nuis else prob
    theta0 = problem_starts(prob_a, int(n_starts), int(seed))
    say(
        f"fitting {', '.join(prob_a.names)} from {n_starts} starts "
        f"(horizon {prob_a.duration:g} s, dt {prob_a.dt:g} s, {prob_a.n_steps} steps; "
        f"the first call compiles the solver)"
    )
    t0 = time.perf_counter()
    out = solve(prob_a, theta0, max_iter=max_iter)
    for _ in range(3):
        if not _short(prob_a, out, best_start(out)) or prob_a.duration >= MAX_HORIZON:
            break
        prob_a = Problem(obs, params_a, duration=2.0 * prob_a.duration, **setup_a)
        say(f"the fitted vehicle had not stopped: refitting with a {prob_a.duration:g} s horizon")
        out = solve(prob_a, theta0, max_iter=max_iter)
    out_a = out
    results = [tj.LMResult(int(c)).name.lower() for c in out["result"]]
    for i in range(int(n_starts)):
        vals = ", ".join(f"{n}={out['theta'][i, j]:.4g}" for j, n in enumerate(prob_a.names))
        say(
            f"  start {i + 1}: {out['it'][i]:3d} iterations, "
            f"{'converged' if out['converged'][i] else 'NOT converged'} ({results[i]}), "
            f"loss {out['loss'][i]:.6g}: {vals}"
        )
    # stage B: every unknown, nuisances included, from stage A's best start, with the
    # noise level and AR(1) correlation of the residuals: they set the weight of the
    # readings against the priors, and correlated errors must not count as independent
    # evidence; refit until they are stable
    s2_used, rho_used = 1.0, 0.0
    if nuis:
        if prob_a.duration != prob.duration:
            prob = Problem(obs, params, duration=prob_a.duration, **setup)
        s2_used, rho_used, _, _ = _noise(prob_a, out, best_start(out), len(prob_a.names))
        th = out["theta"][best_start(out)]
        theta_b = np.array([th[prob_a.names.index(n)] if n in prob_a.names else
                            next(pr.mean for pr in prob.priors if pr.name == n) for n in names])  # fmt: skip
        starts_b = _stage_b_starts(prob, theta_b)
        say(f"adding the nuisances {', '.join(nuis)} from the best start, v0 scaled by "
            f"{', '.join(f'{f:g}' for f in STAGE_B_V0)} ({len(starts_b)} starts; noise level "
            f"s2 = {s2_used:.3g}, AR(1) rho = {rho_used:.2f})")  # fmt: skip
        out = solve(prob, starts_b, max_iter=max_iter, data=prob.with_noise(s2_used, rho_used))
    for _ in range(NOISE_REFITS):
        s2, rho, _, _ = _noise(prob, out, best_start(out), p)
        stable = abs(rho - rho_used) < 0.02 and (not prob.priors or abs(s2 / s2_used - 1) < 0.1)
        if stable or s2 < 1e-12:  # (an exact fit: no noise to estimate)
            break
        say(f"refitting with the residuals' noise level s2 = {s2:.3g} and AR(1) rho = {rho:.2f}")
        # one lane from the best point (five identical lanes cost five times as much per
        # iteration; the one-lane loop compiles once and serves every refit and the
        # final evaluation)
        z0 = out["z"][best_start(out)][None, :]
        out = solve(prob, None, max_iter=max_iter, guide_iter=0,
                    data=prob.with_noise(s2, rho), z0=z0)  # fmt: skip
        s2_used, rho_used = s2, rho
    # the profile likelihood of v0 (inverse._profile): the interval where the misfit
    # along the mark-length valley is not quadratic, and the estimate as its median (the
    # fit may have stopped in any bump of that valley)
    prof = None
    if profile and not profiles and "v0" in prob.primary and p > 1:
        b = best_start(out)
        s2_now = _noise(prob, out, b, p)[0]
        w_noise = math.sqrt(s2_used / s2_now) if s2_now > 0 else 1.0
        say("profiling the misfit in v0 (every other unknown refitted at each v0)")
        prof = profile_v0(obs, params, setup, prob, out["theta"][b],
                          sd=_v0_sd(prob, out, b, w_noise), data_args=(s2_used, rho_used),
                          w_noise=w_noise, J=out["J"][b], say=say)  # fmt: skip
        # the estimate is the profile's median with the others fitted there: evaluate the
        # full problem at it (zero iterations: its Jacobian, residuals, diagnostics)
        med = prof["median"]
        # (the point reported is the conditional optimum at the median: its convergence
        # is the one that counts; LM crawling along the flat valley to its cap is not)
        conv_fit = bool(med["converged"])
        it_fit = int(out["it"][b])
        z_med = z_from_theta(med["theta"], prob.bounds[:, 0], prob.bounds[:, 1])
        out = solve(prob, None, max_iter=0, guide_iter=0, data=prob.with_noise(s2_used, rho_used),
                    z0=z_med[None, :])  # fmt: skip
        out["converged"] = np.full(out["z"].shape[0], conv_fit)
        out["it"] = np.full(out["z"].shape[0], it_fit)
    t_solve = time.perf_counter() - t0
    say(f"solver: {t_solve:.2f} s")
    best = best_start(out)
    theta = out["theta"][best]
    z = out["z"][best]
    lo, hi = prob.bounds[:, 0], prob.bounds[:, 1]
    sig = sigmoid_np(z)
    warnings = []
    at_bound = [n for n, x in zip(names, sig) if x < 1e-6 or x > 1 - 1e-6]
    for n in at_bound:
        warnings.append(f"{n} is at its bound; its interval is not meaningful")
    if not out["converged"][best]:
        warnings.append("the best start did not meet a convergence test")
    if _short(prob, out, best):
        warnings.append(
            f"the fitted vehicle neither stopped nor passed the last reading within the "
            f"{prob.duration:g} s horizon"
        )

    # the Jacobian in physical units, by row group; the readings' rows were weighted by
    # 1/√s2_used: reweight them by the final estimate
    m = prob.m
    s2, rho, e, dof = _noise(prob, out, best, p)
    dz = np.maximum(dtheta_dz(z, lo, hi), 1e-300)
    w_noise = np.sqrt(s2_used / s2)
    groups = _weighted_groups(prob, out, best, w_noise)
    J_all = np.concatenate(list(groups.values()), axis=0)
    r_rows = np.concatenate([out["r"][best][sl] * (w_noise if g == NOISE else 1.0)
                             for g, sl in prob.row_groups().items()])  # fmt: skip
    unc = tj.gauss_newton_uncertainty(J_all, r_rows, names, theta, residual_variance=1.0)
    cov = unc.covariance
    cov_laplace = np.array(cov, float)
    # intervals in the solver's bounded coordinates, so they respect the bounds
    var_z = np.diag(cov) / dz**2
    sd_z = np.sqrt(np.maximum(var_z, 0.0))
    ci95 = np.stack([theta_from_z(z - Z95 * sd_z, lo, hi), theta_from_z(z + Z95 * sd_z, lo, hi)], 1)
    ci95 = np.where(np.isfinite(sd_z)[:, None], ci95, np.array([[-np.inf, np.inf]]))
    budget = {}
    shares = _budget(groups, cov)
    for j, n in enumerate(names):
        budget[n] = {g: float(v[j]) for g, v in shares.items() if float(v[j]) > 0 or g == NOISE}
    std = np.array(unc.std, float)
    prof_info = None
    if prof is not None:
        j = names.index("v0")
        lo_p, hi_p, closed_lo, closed_hi = profile_interval(prof["v0"], prof["loss"], lo[j], hi[j])
        sd_p = (hi_p - lo_p) / (2.0 * Z95)
        prof_info = dict(v0=prof["v0"].tolist(),
                         delta_loss=(prof["loss"] - np.min(prof["loss"])).tolist(),
                         median=float(prof["median"]["v0"]),
                         fit_v0=float(prof["v0"][prof["map_index"]]),
                         converged=prof["converged"].tolist(), ci95=[lo_p, hi_p],
                         laplace_std=float(std[j]), laplace_ci95=ci95[j].tolist())  # fmt: skip
        if np.isfinite(sd_p) and sd_p > 0 and np.isfinite(std[j]) and std[j] > 0:
            scale = np.ones(p)
            scale[j] = sd_p / std[j]
            cov = cov * np.outer(scale, scale)
            std[j] = sd_p
        ci95[j] = [lo_p, hi_p]
        for name, closed in (("lower", closed_lo), ("upper", closed_hi)):
            if not closed:
                warnings.append(f"the profile of v0 did not rise to its 95% level on the "
                                f"{name} side within the grid: that end of the interval "
                                f"is a bound, not an estimate")  # fmt: skip
        for name, v_bad in unconverged_ends(prof["v0"], prof["loss"], prof["converged"]).items():
            warnings.append(f"the {name} end of v0's 95% interval rests on a profile refit "
                            f"that did not converge (at v0 = {v_bad:.2f} m/s): the profile "
                            f"may lie lower there and the interval be too narrow")  # fmt: skip
    values = dict(zip(names, (float(x) for x in theta)))
    reported = list(names)
    cov_rep = np.array(cov, float)
    if prob.impact:
        g = out["aux"]["dspeed"][best] / dz
        v_imp = float(out["aux"]["speed_end"][best])
        # the local (Laplace) variance and its exact split by row group; with the
        # profile's v0 row and column, and the change along the profile, it only grows
        var_local = float(g @ cov_laplace @ g)
        shares = {k: float(v[0]) for k, v in _budget(groups, cov_laplace, grad=g).items()}
        var = max(float(g @ cov @ g), var_local)
        sd = float(np.sqrt(max(var, 0.0)))
        if prof is not None:
            # the impact speed along the v0 profile, at the ends of v0's interval
            ends = np.interp(prof_info["ci95"], prof["v0"],
                             np.where(np.isfinite(prof["speed_end"]), prof["speed_end"], v_imp))
            sd_prof = float(abs(ends[1] - ends[0])) / (2.0 * Z95)
            prof_info["impact_speed_local_std"] = float(np.sqrt(max(var_local, 0.0)))
            if sd_prof > sd:
                g = g * (sd_prof / sd) if sd > 0 else g
                var, sd = sd_prof**2, sd_prof
            if var > var_local:
                # the excess over the local variance is v0's uncertainty carried along
                # the profile: it has v0's budget (docs/model.md §8.16)
                w = var_local / var if np.isfinite(var_local) else 0.0
                shares = {k: w * shares.get(k, 0.0) + (1.0 - w) * budget["v0"].get(k, 0.0)
                          for k in dict.fromkeys(list(shares) + list(budget["v0"]))}
        values[IMPACT_SPEED] = v_imp
        reported.append(IMPACT_SPEED)
        std = np.concatenate([std, [sd]])
        ci95 = np.vstack([ci95, [[max(v_imp - Z95 * sd, 0.0), v_imp + Z95 * sd]]])
        cg = cov @ g
        cov_rep = np.block([[cov_rep, cg[:, None]], [cg[None, :], np.array([[var]])]])
        budget[IMPACT_SPEED] = {k: v for k, v in shares.items() if v > 0 or k == NOISE}
        if float(out["aux"]["gate"][best]) < 0.5:
            warnings.append(f"the fitted vehicle stopped before the impact point "
                            f"{prob.impact_at:.2f} m")  # fmt: skip
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_rep / np.outer(std, std)
    # identifiability: only directions that involve the caller's unknowns; a nuisance
    # held by its prior alone is expected
    ident = _identifiability(unc, prob, theta) if len(prob.primary) < p else unc.identifiability

    # does the model explain the marks?
    k = float(out["aux"]["k"][best])
    f = out["aux"]["f"][best][:m]
    verdict = misfit(prob, e, f, out["aux"]["path_end"][best], s2=s2, rho=rho,
                     use_sigma=prob.obs.sigma is not None, dof=dof)  # fmt: skip
    warnings += verdict["warnings"]
    notes = list(verdict["notes"])
    if not prob.priors:
        notes.append("model parameters taken as exact (no priors): the interval counts "
                     "measurement noise only")  # fmt: skip
    else:
        notes.append("uncertainty marginal over the priors: " + "; ".join(
            pr.describe(short=True) for pr in prob.priors))
    if prof_info is not None:
        notes.append(
            f"v0's 95% interval [{prof_info['ci95'][0]:.2f}, {prof_info['ci95'][1]:.2f}] m/s "
            f"is from its profile likelihood ({len(prof_info['v0'])} fits, every other "
            f"unknown refitted at each v0); the local curvature alone gave "
            f"±{prof_info['laplace_std']:.2f} m/s"
        )  # fmt: skip
    if prob.impact and prob.impact_prior is None and "v0" in names:
        j = names.index("v0")
        notes.append(
            f"no impact-speed prior: v0 rests on the intensity profile alone (the speed "
            f"dependence of friction and wear along the mark), v0 = {values['v0']:.2f} ± "
            f"{std[j]:.2f} m/s ({std[j] / values['v0']:.1%}); a prior from a momentum or "
            f"crush analysis (impact_speed=(mean, sd)) narrows it"
        )  # fmt: skip

    predicted = k * f
    fields = {n: values[n] for n in names if n in tj.MANEUVER_TABLE}
    estimate = prob.base.replace(**fields)
    mu_scale = values.get(FRICTION_SCALE, float(prob.params.road.mu_scale))
    values.setdefault(FRICTION_SCALE, mu_scale)
    fitted_params = prob.params.replace(road=prob.params.road.replace(mu_scale=mu_scale))
    starts = [
        dict(
            start=dict(zip(prob_a.names, map(float, theta0[i]))),
            final=dict(zip(prob_a.names, map(float, out_a["theta"][i]))),
            loss=float(out_a["loss"][i]), n_iterations=int(out_a["it"][i]),
            converged=bool(out_a["converged"][i]), result=results[i],
        )  # fmt: skip
        for i in range(int(n_starts))
    ]
    info = dict(
        dt=prob.dt, duration=prob.duration, n_steps=prob.n_steps,
        best_start=best_start(out_a), stage_b=bool(nuis),
        steps_integrated=int(out["aux"]["steps"][best]),
        stopped=float(out["aux"]["gate"][best]) < 0.5, residual_variance=float(s2),
        dof=int(dof), ar1_rho=float(rho),
        noise_model=("sigma column" if prob.obs.sigma is not None else f"rel={rel}, floor={floor}")
        + (f", AR(1) rho={rho:.3f}" if rho > 0 else ""),
        misfit={k_: v for k_, v in verdict.items() if k_ not in ("warnings", "notes")},
        end=prob.end, impact_at=prob.impact_at, impact_prior=prob.impact_prior,
        readings_dropped=prob.n_dropped, profile_v0=prof_info,
        priors=[dict(name=pr.name, mean=pr.mean, sd=pr.sd, kind=pr.kind, source=pr.source)
                for pr in prob.priors],
        at_bound=at_bound, warnings=warnings, notes=notes, solver_time_s=t_solve,
        wall_time_s=time.perf_counter() - t_start,
    )  # fmt: skip
    rec = Reconstruction(
        estimate=estimate, unknowns=tuple(reported), values=values, std=std, ci95=ci95,
        covariance=cov_rep, correlation=corr,
        identifiability=ident, loss=float(out["loss"][best]),
        converged=bool(out["converged"][best]), n_iterations=int(out["it"][best]),
        residuals=out["aux"]["r_data"][best][:m], predicted=predicted, intensity_scale=k,
        skid_formula_v0=prob.v_skid, skid_mu=prob.mu_skid, skid_distance=prob.skid_distance,
        starts=starts, relative=prob.relative, observation=prob.obs, params=fitted_params,
        uncertainty=unc, info=info, budget=budget,
    )  # fmt: skip
    if anti_lock:
        info["anti_lock"] = True
    if profiles:
        fit = fit_histories(rec, obs, params, profiles, smoothness, prob=prob,
                            data=prob.with_noise(s2, rho), progress=say, setup=setup)  # fmt: skip
        rec = merge(rec, fit)
        rec.info["wall_time_s"] = time.perf_counter() - t_start
    return rec


__all__ = ["reconstruct"]
