"""Forensic reconstruction (docs/model.md §8.6–8.9): priors, the uncertainty budget,
intervals inside the bounds, marks that end at an impact, AR(1) residuals and the misfit
warning — on marks the fitted model did not make (the shipped impact example: truth at a
0.5 ms step, a 0.25 s pedal ramp the fit does not know, 5% noise correlated along the
marks with 0.9), and six random validation cases (the coverage guard); the coverage over
many such cases is measured by ``python -m benchmarks.forensic`` and ``pytest -m slow``.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import inverse
import twqd_jax as tj
from inverse._diagnostics import ar1_estimate, runs_z, significant_rho
from inverse._loss import simulate_marks, whiten
from inverse._priors import resolve_priors
from inverse._problem import residuals_theta
from inverse._reconstruct import STAGE_B_V0, _stage_b_starts
from inverse._profile import CHI2_95, along_valley, profile_interval, profile_median, \
    unconverged_ends
from twqd_jax.cli import main

IMPACT_MARKS = inverse.EXAMPLE_IMPACT_MARKS
TRUE_V0, TRUE_IMPACT_SPEED = 22.0, 10.0  # the file's header (scripts/make_example_marks.py)
N_STARTS = 4  # fewer starts than the CLI's 8: the fits below share one compiled solver


@pytest.fixture(scope="module")
def params():
    return tj.default_params("dry_asphalt")


@pytest.fixture(scope="module")
def impact_obs():
    return inverse.load_marks(IMPACT_MARKS)


@pytest.fixture(scope="module")
def impact_fit(impact_obs, params):
    return inverse.reconstruct(impact_obs, params, end="impact", impact_speed=(11.0, 2.0),
                               n_starts=N_STARTS)  # fmt: skip


# ---------------------------------------------------------------------------------------
# priors
# ---------------------------------------------------------------------------------------
def test_default_priors_and_updates(params):
    """The defaults are centred on the caller's parameters; a user prior updates one, None
    removes one, default_priors=False keeps only the user's; relative mode drops the wear
    level (absorbed by the intensity scale) and a known field drops its prior."""
    base = dict(unknowns=("v0",), known={}, relative=False)
    pri = {p.name: p for p in resolve_priors(None, True, params, **base)}
    assert set(pri) == set(inverse.DEFAULT_PRIORS)
    assert pri["m"].mean == pytest.approx(float(params.vehicle.m))
    assert pri["m"].sd == pytest.approx(0.05 * float(params.vehicle.m))
    assert pri["m"].kind == "lognormal" and pri["wear_b"].kind == "normal"
    assert pri["m"].scale == pytest.approx(math.sqrt(math.log1p(0.05**2)))
    pri = {p.name: p for p in resolve_priors({"m": (1650.0, 80.0), "wear_b": None}, True,
                                              params, **base)}  # fmt: skip
    assert pri["m"].mean == 1650.0 and pri["m"].source == "user" and "wear_b" not in pri
    assert resolve_priors(None, False, params, **base) == ()
    rel = {p.name for p in resolve_priors(None, True, params, **dict(base, relative=True))}
    assert "wear_a" not in rel
    known = {p.name for p in resolve_priors(None, True, params, **dict(base, known={"ramp_time": 0.2}))}
    assert "ramp_time" not in known


@pytest.mark.parametrize("priors, match", [
    ({"speed": (1.0, 1.0)}, "unknown name 'speed'"),
    ({"hurst": (0.8, 0.05)}, "friction table"),
    ({"m": (-5.0, 1.0)}, "mean > 0"),
    ({"m": (1500.0, 0.0)}, "sd > 0"),
    ({"m": "heavy"}, "pair"),
    ({"mu_scale": (1.0, 0.1), "drag_factor": (0.7, 0.05)}, "not both"),
    ({"impact_speed": (10.0, 2.0)}, "end='impact'"),
])  # fmt: skip
def test_prior_refusals(params, priors, match):
    with pytest.raises(ValueError, match=match):
        resolve_priors(priors, True, params, unknowns=("v0",), known={}, relative=False)


def test_prior_on_a_known_field_is_refused(params):
    with pytest.raises(ValueError, match="also given in known"):
        resolve_priors({"ramp_time": (0.2, 0.1)}, True, params, unknowns=("v0",),
                       known={"ramp_time": 0.2}, relative=False)  # fmt: skip


def test_drag_factor_becomes_a_friction_scale_prior(params):
    """A measured drag factor f is turned into a prior on mu_scale through the model's own
    full-slide deceleration f1 (not μ = f): mean f/f1, the same relative spread. The
    model's f1 on dry asphalt is close to its sliding μ at low speed (0.6–0.9)."""
    pri = {p.name: p for p in resolve_priors({"drag_factor": (0.72, 0.036)}, True, params,
                                              unknowns=("v0",), known={}, relative=False)}  # fmt: skip
    f1 = 0.72 / pri["mu_scale"].mean
    assert 0.6 < f1 < 0.9
    assert pri["mu_scale"].sd / pri["mu_scale"].mean == pytest.approx(0.05, rel=1e-12)
    assert "drag_factor" in pri["mu_scale"].source


# ---------------------------------------------------------------------------------------
# AR(1) and the runs test
# ---------------------------------------------------------------------------------------
def test_ar1_estimate_and_whitening():
    """On an AR(1) sequence with ρ = 0.9 (3 000 values) the lag-one estimate is within 0.03
    (its standard error is √((1 − ρ²)/n) ≈ 0.008) and the whitened sequence has lag-one
    correlation below 0.05 and the innovations' variance; white noise gives ρ = 0."""
    rng = np.random.default_rng(0)
    n, rho = 3000, 0.9
    x = np.empty(n)
    x[0] = rng.standard_normal()
    for i in range(1, n):
        x[i] = rho * x[i - 1] + math.sqrt(1 - rho**2) * rng.standard_normal()
    prev = np.concatenate([[0], np.arange(n - 1)])
    has = np.concatenate([[0.0], np.ones(n - 1)])
    est = ar1_estimate(x, prev, has)
    assert est == pytest.approx(rho, abs=0.03)
    e = np.asarray(whiten(x, prev, has, est))
    assert abs(ar1_estimate(e, prev, has)) < 0.05
    assert np.var(e) == pytest.approx(1.0, rel=0.1)
    assert significant_rho(ar1_estimate(rng.standard_normal(n), prev, has), n - 1) == 0.0
    wheel = np.zeros(n, int)
    assert runs_z(x, np.ones(n, bool), wheel) < -10  # correlated signs: few runs
    assert abs(runs_z(e, np.ones(n, bool), wheel)) < 3  # whitened: chance


def test_problem_noise_estimate_recovers_an_ar1_noise_along_each_mark():
    """Problem.noise_estimate (the constant and the history fit's one estimate): residuals
    AR(1) along each wheel's mark with ρ = 0.6 and sd 0.7 give ρ within 0.1 (its standard
    error √((1 − ρ²)/n) is 0.064 for the 4 × 39 pairs) and s² within 20% of 0.49 (the
    whitened innovations keep the sd; dof = m − p; the standard error of s² is about
    √(2/dof) ≈ 11%; measured ρ 0.542, s² 0.496); with more unknowns than readings it
    refuses, naming both counts, unless floored (dof 1)."""
    p = tj.default_params()
    obs = inverse.synthesize(p, tj.Maneuver(16.0, 0.0, 900.0, 600.0), np.arange(0.0, 20.0, 0.5))
    prob = inverse.Problem(obs, p, default_priors=False)
    prev = np.asarray(prob.data["prev"])[:prob.m]
    has = np.asarray(prob.data["has_prev"])[:prob.m]
    rng = np.random.default_rng(3)
    assert np.all(prev[has > 0] < np.nonzero(has > 0)[0])  # readings in mark order
    r = np.empty(prob.m)
    for i in range(prob.m):
        eps = 0.7 * rng.standard_normal()
        r[i] = 0.6 * r[prev[i]] + math.sqrt(1 - 0.36) * eps if has[i] else eps
    s2, rho, e, dof = prob.noise_estimate(r, 3)
    assert dof == prob.m - 3
    assert rho == pytest.approx(0.6, abs=0.1)
    assert s2 == pytest.approx(0.49, rel=0.2)
    assert abs(ar1_estimate(e, prev, has)) < 0.1
    with pytest.raises(ValueError, match=rf"more readings \({prob.m}\) than unknowns"):
        prob.noise_estimate(r, prob.m)
    assert prob.noise_estimate(r, prob.m, floor=True)[3] == 1


# ---------------------------------------------------------------------------------------
# the profile likelihood of v0
# ---------------------------------------------------------------------------------------
def test_profile_interval_of_a_quadratic_misfit_is_the_normal_interval():
    """Where the misfit is quadratic, ΔL = ½((v − 20)/0.5)², the profile interval is
    20 ± 1.96·0.5 m/s (the signed root is linear: the interpolation is exact, to rounding),
    on a grid that is neither symmetric nor even."""
    v = np.array([17.9, 18.6, 19.1, 19.45, 20.0, 20.3, 20.9, 21.7, 22.4])
    lo, hi, closed_lo, closed_hi = profile_interval(v, 0.5 * ((v - 20.0) / 0.5) ** 2, 1.0, 70.0)
    z = math.sqrt(CHI2_95)
    assert (lo, hi) == pytest.approx((20.0 - 0.5 * z, 20.0 + 0.5 * z), abs=1e-12)
    assert closed_lo and closed_hi


def test_profile_interval_spans_a_flat_bumpy_valley_and_flags_an_open_side():
    """A valley flat to within ΔL = 0.3 over 22–25 m/s with a bump above the 95% level
    inside it is one interval from the first to the last crossing (a bump does not cut
    it); a side that never rises to the level ends at its last grid point, marked open."""
    v = np.array([20.0, 21.0, 22.0, 23.0, 23.5, 24.0, 25.0, 26.0, 27.0])
    dl = np.array([5.0, 1.0, 0.2, 0.0, 2.5, 0.1, 0.3, 1.5, 4.0])
    lo, hi, closed_lo, closed_hi = profile_interval(v, dl, 1.0, 70.0)
    assert 20.0 < lo < 21.0 and 26.0 < hi < 27.0 and closed_lo and closed_hi
    lo, hi, closed_lo, closed_hi = profile_interval(v[:7], dl[:7], 1.0, 70.0)
    assert hi == 25.0 and not closed_hi and closed_lo


def test_an_interval_end_resting_on_an_unconverged_refit_is_named():
    """The profile of validation case 4 as measured (docs/model.md §8.16): its upper end
    was closed by a refit at 21.96 m/s that stopped at ΔL = 571 without converging, and
    the lowest point itself had not converged; both ends are named. On the same grid
    with every refit converged, none is; a refit beyond the end's first outside point
    does not count (the end does not rest on it)."""
    v = np.array([20.673, 20.882, 21.091, 21.425, 21.960])
    dl = np.array([18.145, 15.285, 12.088, 0.0, 570.712])
    conv = np.array([False, True, False, False, False])
    bad = unconverged_ends(v, dl, conv)
    assert set(bad) == {"lower", "upper"} and bad["upper"] == pytest.approx(21.425)
    assert unconverged_ends(v, dl, np.ones(5, bool)) == {}
    quad = 0.5 * ((v - 21.3) / 0.1) ** 2
    # 20.673 lies past the lower end's first outside point (20.882; ΔL is taken about
    # the grid's lowest point, 21.425)
    assert unconverged_ends(v, quad, v > 20.7) == {}
    assert unconverged_ends(v, quad, v < 21.9) == {"upper": pytest.approx(21.96)}


def test_a_profile_side_does_not_end_on_a_refit_that_stopped_short(monkeypatch):
    """A grid point whose refit fails high (its starts too far from the valley for the
    iterations it has) must not close the interval: the step is halved and the point
    refitted (validation case 4, true v0 28.07 m/s: its upper side ended on a refit at
    ΔL = 75 that had not converged, the interval [25.20, 25.99]; with the halvings
    29.09 [28.04, 30.19]). A stand-in problem: the profile misfit ½((v0 − 20)/0.5)²,
    the other unknown's optimum 2·v0, and a refit converges only from a start within 1.2
    of it (a step of v0 up to 0.6 m/s); the exact interval is 20 ± 1.96·0.5."""
    import inverse._profile as prof

    class Pinned:
        names, bounds = ("x",), np.array([[-1e3, 1e3]])

        def __init__(self, obs, params, duration=None, **setup):
            self.v = setup["known"]["v0"]

        def with_noise(self, *a):
            return None

        def row_groups(self):
            return {"readings": slice(0, 1)}

    def solve(prob_p, th0, **kw):
        x0 = np.asarray(th0)[:, 0]
        ok = np.abs(x0 - 2.0 * prob_p.v) <= 1.2
        r = np.where(ok, abs(prob_p.v - 20.0) / 0.5, 20.0)
        return dict(r=r[:, None], theta=np.where(ok, 2.0 * prob_p.v, x0)[:, None],
                    converged=ok, aux=dict(speed_end=np.zeros(len(x0))))  # fmt: skip

    monkeypatch.setattr(prof, "Problem", Pinned)
    monkeypatch.setattr(prof, "solve", solve)
    monkeypatch.setattr(prof, "NOISE", "readings")
    full = type("Full", (), dict(names=("v0", "x"), duration=9.0,
                                 bounds=np.array([[1.0, 70.0], [-1e3, 1e3]])))
    args = (None, None, dict(unknowns=("v0", "x")), full, np.array([20.0, 40.0]))
    kw = dict(sd=0.4, data_args=(1.0, 0.0), w_noise=1.0)

    def interval():
        res = prof.profile_v0(*args, **kw)
        return profile_interval(res["v0"], res["loss"], 1.0, 70.0)[:2]

    assert interval() == pytest.approx((20.0 - 1.96 * 0.5, 20.0 + 1.96 * 0.5), abs=1e-3)
    monkeypatch.setattr(prof, "HALVINGS", 0)
    lo, hi = interval()  # without the halvings both sides end on the failed refits
    assert hi - lo < 0.5 * 2 * 1.96 * 0.5


def test_profile_median_of_a_symmetric_and_of_a_one_sided_valley():
    """The median of exp(−ΔL): at the centre of a symmetric quadratic profile (to the
    fine grid's resolution); in a valley flat on one side of its lowest point it moves
    into the flat part, where the posterior mass is (a skewed profile's median is not
    its mode)."""
    v = np.linspace(16.0, 24.0, 33)
    assert profile_median(v, 0.5 * ((v - 20.0) / 1.0) ** 2) == pytest.approx(20.0, abs=1e-3)
    dl = np.where(v < 20.0, 0.5 * ((v - 20.0) / 0.5) ** 2, 0.5 * ((v - 20.0) / 2.0) ** 2)
    med = profile_median(v, dl)
    assert 20.5 < med < 21.5


def test_starts_along_the_valleys_keep_the_stopping_distance(params):
    """The starts of stage B and of the profile's grid points move a fit along the
    valley of equal mark length (docs/model.md §8.12, §8.16). Physics: at a
    brake-limited deceleration T/(m r) the stopping distance v0²/(2a) stays when v0 goes
    ×f and both torques ×f²; with the wheels locked the deceleration is μg and the
    distance stays when the friction scale goes ×f² too, while the torques alone change
    it by f² (measured: ±1.2–1.9% for f = 0.86, 1.14 along the valleys, the pedal ramp's
    travel and rolling resistance not scaling; −26% and +30% with the torques alone at
    lock). Stage B starts from both valleys (validation cases 21 and 34 were missed from
    the brake-limited one alone)."""
    names = ("v0", "brake_torque_front", "brake_torque_rear", "mu_scale")

    def stop(theta):
        v0, t_f, t_r, mu = (float(x) for x in theta)
        p = params.replace(road=params.road.replace(mu_scale=mu))
        traj = tj.simulate(p, tj.Maneuver(v0, 0.0, t_f, t_r, 0.2), duration=6.0)
        # stopped in the horizon (the state freezes below v_stop, 0.1 m/s)
        assert float(np.hypot(traj.u[-1], traj.v[-1])) < float(p.vehicle.v_stop)
        return float(np.max(np.asarray(traj.path_length)))

    partial, locked = np.array([20.0, 700.0, 400.0, 1.0]), np.array([20.0, 3000.0, 3000.0, 1.0])
    d_partial, d_locked = stop(partial), stop(locked)
    for f in (0.86, 1.14):
        assert stop(along_valley(partial, names, f)) == pytest.approx(d_partial, rel=0.025)
        assert stop(along_valley(locked, names, f, sliding=True)) == pytest.approx(
            d_locked, rel=0.025)  # fmt: skip
        assert abs(stop(along_valley(locked, names, f)) / d_locked - 1) > 0.2
    # stage B: the brake-limited valley at every factor, the sliding one at every f != 1
    prob = type("P", (), dict(names=names, bounds=np.array([[1, 70], [0, 3000], [0, 3000],
                                                            [0.3, 2.0]], float)))()  # fmt: skip
    starts = _stage_b_starts(prob, partial)
    assert len(starts) == 2 * len(STAGE_B_V0) - 1
    f = starts[:, 0] / partial[0]
    np.testing.assert_allclose(starts[:, 1] / partial[1], f**2)
    assert sorted(np.round(f[starts[:, 3] != 1.0], 2)) == sorted(x for x in STAGE_B_V0 if x != 1)
    np.testing.assert_allclose(starts[starts[:, 3] != 1.0, 3], f[starts[:, 3] != 1.0] ** 2)


# ---------------------------------------------------------------------------------------
# the time loop ends at the impact
# ---------------------------------------------------------------------------------------
def test_fit_loop_ends_at_the_impact(params):
    """With impact_at, the fit's time loop freezes the vehicle where the longest observed
    path passes the impact point: the final path lies within one step's travel past it and
    the final speed is the simulated speed there (to the deceleration over that step)."""
    man = tj.Maneuver(20.0, 0.0, 1000.0, 650.0)
    p64 = jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), params)
    table = tj.friction_table(p64)
    dt = tj.DEFAULT_DT
    lo = np.arange(0.0, 20.0, 0.5)
    f, info = jax.jit(lambda: simulate_marks(
        p64, man, table, np.zeros(lo.size, int), lo, lo + 0.5, dt=jnp.asarray(dt), n_steps=1200,
        impact_at=15.0, seen=jnp.ones(4)))()  # fmt: skip
    path = float(np.max(info["path_end"]))
    assert 15.0 <= path < 15.0 + 20.0 * dt
    traj = tj.simulate(p64, man, dt=dt)
    k = int(np.argmax(np.max(np.asarray(traj.path_length), axis=1) >= 15.0))
    assert float(info["speed_end"]) == pytest.approx(float(np.hypot(traj.u[k], traj.v[k])), abs=0.05)
    assert abs(int(info["steps"]) - k) <= 1


def test_impact_misfit_is_smooth_in_v0(impact_fit, impact_obs):
    """The misfit of an impact case is a smooth function of v0: a reading whose cell ends
    at the impact and the speed there do not jump as a step moves across the impact
    point. (They did: the loop's last row carried no deposit, so that cell moved by up to
    3.7 noise units between v0 values 0.025% apart, and the fit stopped in one of many
    false minima, 16% off in a validation case.) Over ±0.5% of v0 in steps of 0.025%
    each reading's residual moves by at most 0.2 noise units between neighbours (measured
    0.06 after the fix), and the impact speed's second difference stays below 1e-3 m/s
    (measured 1e-5; a jump of one step's deceleration would be ≈0.04 m/s)."""
    rec = impact_fit
    prob = inverse.Problem(impact_obs, rec.params, end="impact", impact_speed=(11.0, 2.0))
    th0 = np.array([rec.values[n] for n in prob.names])
    v = th0[prob.names.index("v0")] * (1.0 + np.linspace(-0.005, 0.005, 41))
    theta = np.tile(th0, (v.size, 1))
    theta[:, prob.names.index("v0")] = v

    def one(th):
        r, info = residuals_theta(th, prob.data, names=prob.names, n_steps=prob.n_loop,
                                  impact=True)  # fmt: skip
        return r[: prob.m], info["speed_end"]

    r, v_imp = (np.asarray(a) for a in jax.jit(jax.vmap(one))(jnp.asarray(theta)))
    assert np.max(np.abs(np.diff(r, axis=0))) < 0.2
    assert np.max(np.abs(np.diff(v_imp, 2))) < 1e-3
    assert np.all(np.diff(v_imp) > 0)  # faster at the onset, faster at the impact


# ---------------------------------------------------------------------------------------
# an impact case the model did not make
# ---------------------------------------------------------------------------------------
def test_impact_case_recovered_with_its_budget(impact_fit, impact_obs):
    """The shipped impact example with an impact-speed prior of sd 2 m/s (mean 1 m/s off the
    truth): v0 within 5% (the target) and the impact speed within 2 m/s;
    every nuisance is listed; the budget of each unknown sums to 1; every interval lies
    inside its bounds. (Whether the intervals cover is a property of many cases:
    benchmarks/forensic.py and the coverage guard below.)"""
    rec = impact_fit
    assert rec.values["v0"] == pytest.approx(TRUE_V0, rel=0.05)
    assert rec.values["impact_speed"] == pytest.approx(TRUE_IMPACT_SPEED, abs=2.0)
    assert set(inverse.DEFAULT_PRIORS) <= set(rec.unknowns)
    for name, shares in rec.budget.items():
        assert sum(shares.values()) == pytest.approx(1.0, abs=1e-9), name
        assert "prior impact_speed" in shares or name not in ("v0", "impact_speed")
    prob = inverse.Problem(impact_obs, rec.params, end="impact", impact_speed=(11.0, 2.0))
    for j, name in enumerate(prob.names):
        lo, hi = prob.bounds[j]
        assert lo <= rec.ci95[j, 0] <= rec.values[name] <= rec.ci95[j, 1] <= hi, name
    assert rec.info["end"] == "impact" and rec.info["readings_dropped"] == 0
    d = rec.to_dict()
    assert d["unknowns"]["impact_speed"]["unit"] == "m/s"
    assert d["unknowns"]["v0"]["budget"]["measurement noise"] > 0
    # the impact speed's budget follows its variance (docs/model.md §8.16): where the
    # profile of v0 widened its std, the excess (a share 1 − w of the variance) is split as
    # v0's budget, so each share is at least (1 − w) times v0's; 1e-12 is rounding
    sd = rec.std[rec.unknowns.index("impact_speed")]
    sd_local = rec.info["profile_v0"]["impact_speed_local_std"]
    assert sd > sd_local  # this case: 1.62 against 0.76 m/s, so the check below bites
    w = (sd_local / sd) ** 2
    for k, share in rec.budget["v0"].items():
        assert rec.budget["impact_speed"].get(k, 0.0) >= (1 - w) * share - 1e-12, k


def test_v0_interval_is_its_profile_likelihood_interval(impact_fit):
    """v0's interval is the profile-likelihood interval (docs/model.md §8.16): the grid
    reaches the 95% level (2ΔL ≥ 3.84) beyond both ends, ΔL is taken about the grid's
    lowest point, the estimate is the profile's median, inside the interval, and the std
    is the half-width over 1.96; the result says so."""
    rec = impact_fit
    prof = rec.info["profile_v0"]
    j = rec.unknowns.index("v0")
    lo, hi = prof["ci95"]
    assert tuple(rec.ci95[j]) == (lo, hi)
    assert rec.std[j] == pytest.approx((hi - lo) / (2 * 1.959963984540054), rel=1e-12)
    v, dl = np.asarray(prof["v0"]), 2 * np.asarray(prof["delta_loss"])
    assert np.any((v < lo) & (dl >= CHI2_95)) and np.any((v > hi) & (dl >= CHI2_95))
    assert np.min(dl) == 0.0
    assert rec.values["v0"] == pytest.approx(prof["median"], abs=1e-9)
    assert lo < rec.values["v0"] < hi
    llo, lhi = prof["laplace_ci95"]  # beside it (notebook 2 plots both)
    assert llo < rec.values["v0"] < lhi and lhi - llo < hi - lo
    assert any("profile likelihood" in n for n in rec.notes)
    assert not any("profile of v0 did not rise" in w for w in rec.warnings)


def test_priors_widen_the_interval(impact_fit, impact_obs, params):
    """Taking the model parameters as exact gives a narrower interval than carrying them as
    priors (the point of the priors), and the result says which it did."""
    exact = inverse.reconstruct(impact_obs, params, end="impact", impact_speed=(11.0, 2.0),
                                n_starts=N_STARTS, default_priors=False)  # fmt: skip
    j, i = impact_fit.unknowns.index("v0"), exact.unknowns.index("v0")
    assert impact_fit.std[j] > 1.5 * exact.std[i]
    assert any("taken as exact" in n for n in exact.notes)
    assert any("marginal over the priors" in n for n in impact_fit.notes)


def test_impact_marks_fitted_as_a_stop_are_flagged(impact_obs, params):
    """Marks that stop at an impact (no reading past their dark end), fitted as a stop:
    the result warns that the model does not explain them and suggests end='impact'. (The
    verdict depends on neither the priors nor the profile; without them the fit is one
    stage, 3× cheaper.)"""
    rec = inverse.reconstruct(impact_obs, params, n_starts=N_STARTS, default_priors=False,
                              profile=False)  # fmt: skip
    assert not rec.explained
    assert any("end='impact'" in w for w in rec.warnings), rec.warnings


def test_cli_impact_options(tmp_path, capsys):
    """The CLI's impact and prior options with units; warnings on stderr; bad combinations
    refused with status 2 before any computation. (Without the profile of v0, which the
    fits above check: 13 s instead of 30 s.)"""
    out = tmp_path / "out"
    code = main(["reconstruct", IMPACT_MARKS, "--end", "impact", "--impact-speed", "40 km/h",
                 "--impact-speed-sd", "7 km/h", "--starts", str(N_STARTS), "--prior",
                 "m=1500,75", "--no-profile", "--out", str(out), "--no-plot",
                 "--no-cache"])  # fmt: skip
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert "impact_speed" in cap.out and "uncertainty budget" in cap.out
    assert "WARNING" not in cap.out
    assert (out / "reconstruction.json").exists()
    assert main(["reconstruct", IMPACT_MARKS, "--impact-at", "30", "--no-cache"]) == 2
    assert "needs --end impact" in capsys.readouterr().err
    assert main(["reconstruct", IMPACT_MARKS, "--end", "impact", "--impact-speed", "40 km/h",
                 "--no-cache"]) == 2  # fmt: skip
    assert "go together" in capsys.readouterr().err
