"""The history fit (inverse._histories): brake/steering inputs on knots with v0.

Fast: the second-difference prior, argument checks, a small constant-torque case (the
history fit's v0 within the constant fit's interval), the shapes and JSON of
``rec.profiles``, the CLI options and the plot panel (one compiled fit shared by a
module-scoped fixture). Slow: accuracy on marks synthesized at dt = 0.5 ms with 3% noise
and input shapes the knots do not represent exactly (no inverse crime).
"""

import json

import jax
import numpy as np
import pytest

import inverse
import twqd_jax as tj
import inverse._histories as H
from inverse._histories import check_profiles, second_difference, smoothness_rows
from inverse._problem import sigmoid_np, z_from_theta

jax.config.update("jax_enable_x64", True)

FINE_DT = 0.5e-3  # s: the truth's step, a tenth of the fit's


# ---------------------------------------------------------------------------------------
# the prior and the checks
# ---------------------------------------------------------------------------------------
def test_second_difference_annihilates_lines_and_scales_curvature():
    D = second_difference(6)
    assert D.shape == (4, 6)
    t = np.linspace(0.0, 1.0, 6)
    np.testing.assert_allclose(D @ (3.0 + 2.0 * t), 0.0, atol=1e-12)  # a line: no penalty
    h = t[1] - t[0]
    np.testing.assert_allclose(D @ t**2, 2.0 * h * h, rtol=1e-12)  # exact for a parabola
    assert second_difference(2).shape == (0, 2)
    S = smoothness_rows((3, 4), (2.0, 4.0))
    assert S.shape == (1 + 2, 7)
    np.testing.assert_allclose(S[0, :3], np.array([1, -2, 1]) / 2.0)
    np.testing.assert_allclose(S[1:, 3:], second_difference(4) / 4.0)


@pytest.mark.parametrize("profiles, match", [
    ({"v0": 8}, "profiles: 'v0' is not one of"),
    ({"brake_torque_front": 1}, r"knot count in 2\.\.32"),
    ({"brake_torque_front": 33}, r"knot count in 2\.\.32"),
    ({"brake_torque_front": 4.0}, r"knot count in 2\.\.32"),
    ({}, "non-empty dict"),
])  # fmt: skip
def test_bad_profiles_are_refused_naming_the_argument(profiles, match):
    with pytest.raises(ValueError, match=match):
        check_profiles(profiles)


def test_bad_smoothness_and_anti_lock_are_refused():
    with pytest.raises(ValueError, match="smoothness must be a finite weight >= 0"):
        check_profiles({"brake_torque_rear": 4}, smoothness=-1.0)
    obs = inverse.synthesize(tj.default_params(), tj.Maneuver(8.0, 0.0, 700.0, 450.0),
                             np.arange(0.0, 6.0, 0.5))  # fmt: skip
    with pytest.raises(ValueError, match="smoothness .* needs profiles="):
        inverse.reconstruct(obs, tj.default_params(), smoothness=1.0)
    with pytest.raises(ValueError, match=r"known\['anti_lock'\] must be True or False"):
        inverse.reconstruct(obs, tj.default_params(), known={"anti_lock": "yes"})


# ---------------------------------------------------------------------------------------
# the warm start: locked knots at the locking torque, knots placed anew
# ---------------------------------------------------------------------------------------
def _history_problem(truth, k):
    p = tj.default_params()
    obs = inverse.synthesize(p, truth, np.arange(0.0, 20.0, 0.5))
    prob = inverse.Problem(obs, p, default_priors=False)
    t_end = float(tj.simulate(p, truth, dt=prob.dt, duration=5.0).stop_time)
    profiles = {"brake_torque_front": k, "brake_torque_rear": k}
    times = {n: H._knot_times(t_end, k) for n in profiles}
    bounds = {n: tuple(map(float, prob.bounds[prob.names.index(n)])) for n in profiles}
    hp = H.HistoryProblem(prob, prob.data, profiles, times, bounds,
                          {n: b[1] - b[0] for n, b in bounds.items()})  # fmt: skip
    return p, prob, hp, times, t_end


def test_locked_knots_start_at_the_torque_that_holds_the_wheel():
    # a wheel held locked needs only the torque its tire applies, |F_x| R_e = μ F_z R_e
    # (Coulomb sliding): above it the marks do not change, so the start sits there
    truth = tj.Maneuver(16.0, 0.0, 1500.0, 950.0)
    p, prob, hp, times, t_end = _history_problem(truth, 6)
    start = {n: np.full(6, float(getattr(truth, n))) for n in times}
    out = H.lock_level_start(hp, np.array([16.0]), tuple(times), times, start, t_end, prob.dt)
    traj = tj.simulate(p, truth, dt=prob.dt, duration=t_end)
    t = np.asarray(traj.t)
    slide = np.asarray(traj.mu) * np.asarray(traj.fz) * float(p.vehicle.R_e)
    for n, wheels in (("brake_torque_front", [0, 1]), ("brake_torque_rear", [2, 3])):
        # both axles lock at these torques once the ramp (0.15 s) is up; the first knot's
        # window is mostly the lock-up, where the wheel rolls: it keeps the torque
        assert np.all(out[n][1:] < float(getattr(truth, n))) and out[n][0] <= getattr(truth, n)
        for tk, v in zip(times[n][1:-1], out[n][1:-1]):  # (interior knots: a full window)
            held = float(np.max(slide[np.argmin(np.abs(t - tk))][wheels]))
            # the window's median against μ F_z R_e at the knot: within 5% (μ and F_z
            # change along the window as the car slows)
            assert abs(v / held - 1.0) < 0.05, (n, tk, v, held)
    # a wheel that rolls keeps its torque
    gentle = {n: np.full(6, 150.0) for n in times}
    out2 = H.lock_level_start(hp, np.array([16.0]), tuple(times), times, gentle, t_end, prob.dt)
    for n in times:
        assert np.array_equal(out2[n], gentle[n])


def test_knots_placed_anew_keep_the_history():
    truth = tj.Maneuver(16.0, 0.0, 1500.0, 950.0)
    _, _, hp, times, t_end = _history_problem(truth, 5)
    vals = np.array([100.0, 900.0, 1400.0, 1200.0, 300.0, 80.0, 500.0, 700.0, 650.0, 60.0])
    th = np.concatenate([[16.0], vals])
    x = z_from_theta(th, hp.lo, hp.hi)
    x2, times2 = H.respan(hp, x, times, 1.5 * t_end)
    th2 = hp.theta(x2)
    assert th2[0] == pytest.approx(16.0, rel=1e-9)
    for j, n in enumerate(("brake_torque_front", "brake_torque_rear")):
        assert times2[n][-1] == pytest.approx(1.5 * t_end)
        v_old = vals[5 * j:5 * j + 5]
        # the new knots lie on the old piecewise-linear history (held after its last knot)
        assert np.allclose(th2[1 + 5 * j:6 + 5 * j], np.interp(times2[n], times[n], v_old),
                           rtol=1e-6)  # fmt: skip
        assert np.allclose(np.asarray(hp.c["times"][n]), times2[n])


def test_ramped_knots_times_the_onset_ramp_give_the_slower_pedal():
    # the history start of a fit whose ramp is known (ramp_start): knot values v_k such
    # that the engine's input, ramp(t; r_base) × history(t), equals T × ramp(t; r) at the
    # knots, both ramps the engine's own smoothstep (twqd_jax.input_ramp)
    input_ramp = tj.input_ramp

    t = np.linspace(0.0, 2.8, 8)
    for r, r_base in ((0.65, 0.0), (0.65, 0.15), (0.15, 0.15)):
        v = H.ramped_knots(1400.0, t, r, r_base)
        applied = np.asarray(input_ramp(t, r_base)) * v
        assert np.allclose(applied, 1400.0 * np.asarray(input_ramp(t, r)), rtol=1e-12, atol=1e-9)
        assert np.all(v <= 1400.0 * (1 + 1e-12)) and v[-1] == pytest.approx(1400.0)
    # at the onset, where both ramps are 0, the knot takes the limit of their ratio
    assert H.ramped_knots(1400.0, [0.0], 0.6, 0.15)[0] == pytest.approx(1400.0 * (0.15 / 0.6) ** 2)
    assert H.ramped_knots(1400.0, [0.0], 0.6, 0.0)[0] == 0.0


def test_release_knots_step_down_at_the_release_time_and_move_with_it():
    # the release start's history (release_start): the level before t_r, f × level after,
    # the two levels' midpoint at t_r itself, and the knots continuous in t_r (LM moves
    # it): a shift by a tenth of the width changes no knot by more than 3% of the step
    t = np.linspace(0.0, 3.0, 8)
    w = 0.25 * (t[1] - t[0])
    v = np.asarray(H.release_knots(1500.0, 2.1, 1.0 / 3.0, t, w))
    assert np.allclose(v[t < 2.1 - 4 * w], 1500.0, rtol=2e-2)
    assert np.allclose(v[t > 2.1 + 4 * w], 500.0, rtol=6e-2)
    assert float(H.release_knots(1500.0, 2.1, 1.0 / 3.0, 2.1, w)) == pytest.approx(1000.0)
    # f = 1: the constant input (the start the release competes with)
    assert np.allclose(np.asarray(H.release_knots(1500.0, 2.1, 1.0, t, w)), 1500.0, rtol=1e-12)
    v2 = np.asarray(H.release_knots(1500.0, 2.1 + 0.1 * w, 1.0 / 3.0, t, w))
    assert 0.0 < np.max(np.abs(v2 - v)) < 0.03 * 1000.0
    assert np.all(v2 >= v)  # a later release: more torque at every knot


def test_synthesize_takes_histories():
    # a constant history lays the marks of the constant input; the source names the knots
    p = tj.default_params()
    s = np.arange(0.0, 12.0, 0.5)
    a = inverse.synthesize(p, tj.Maneuver(12.0, 0.0, 700.0, 450.0), s)
    b = inverse.synthesize(p, tj.Maneuver(12.0, 0.0, tj.Profile([0.0, 2.0], [700.0, 700.0]),
                                          tj.Profile([0.0, 2.0], [450.0, 450.0])), s)  # fmt: skip
    assert np.allclose(b.deposit, a.deposit, rtol=1e-9, atol=1e-12 * float(np.max(a.deposit)))
    assert "history(0 s: 700, 2 s: 700)" in b.source


# ---------------------------------------------------------------------------------------
# a small constant-torque case, shared
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def constant_case():
    """Constant torques (the engine's 0.15 s ramp), 3% noise; the constant fit and the
    2 × 4-knot history fit of the same marks (no priors, no v0 profile: fast)."""
    p = tj.default_params()
    truth = tj.Maneuver(12.0, 0.0, 700.0, 450.0)
    obs = inverse.synthesize(p, truth, np.arange(0.0, 14.0, 0.5), noise=0.03,
                             key=jax.random.PRNGKey(1))  # fmt: skip
    kw = dict(profile=False, default_priors=False, n_starts=2)
    rec0 = inverse.reconstruct(obs, p, **kw)
    rec = inverse.reconstruct(obs, p, profiles={"brake_torque_front": 4, "brake_torque_rear": 4},
                              **kw)  # fmt: skip
    return truth, rec0, rec


def test_constant_torques_history_v0_within_the_lm_interval(constant_case):
    # (d): the history fit reproduces the constant fit's v0 to within its 95% interval; the
    # knots reproduce the constant torques to within 3 of their own sd (a constant is in
    # the knots' span, so they should agree to the noise)
    truth, rec0, rec = constant_case
    j = rec0.unknowns.index("v0")
    lo, hi = rec0.ci95[j]
    assert lo <= rec.values["v0"] <= hi
    for n in ("brake_torque_front", "brake_torque_rear"):
        v, sd = rec.profiles[n].values, rec.profiles_std[n]
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(sd)) and np.all(sd > 0)
        assert np.all(np.abs(v - getattr(truth, n)) < 3.0 * sd + 0.02 * getattr(truth, n))
    info = rec.info["histories"]
    assert info["smoothness"] in info["lambda_grid"]
    assert info["optimizer"].startswith("optax.lbfgs")
    # the ramp is known here (the engine's 0.15 s, the truth's own): freeing it finds about
    # that ramp and no misfit lower by χ²₁(0.95)/2, so the fit keeps the constant start
    ramp = info["ramp_start"]
    assert ramp is not None and not ramp["used"], ramp
    assert ramp["loss"] > ramp["loss_constant"] - 0.5 * inverse.CHI2_95
    assert abs(ramp["ramp_time"] - 0.15) < 0.1, ramp
    # and no pedal release: the release start finds none lower by χ²₂(0.95)/2
    rel = info["release_start"]
    assert rel is not None and not rel["used"], rel
    assert rel["loss"] > rel["loss_constant"] - 0.5 * H.CHI2_95_2
    assert not any("too narrow" in w for w in rec.warnings)


def test_history_result_judges_the_marks_by_its_own_residuals(constant_case):
    # the misfit verdict (s², ρ, runs test) of a history reconstruction is the history
    # fit's, at its own noise estimate; the constant fit's warnings are kept, labelled
    truth, rec0, rec = constant_case
    h = rec.info["histories"]
    assert rec.info["misfit"]["s2"] == pytest.approx(h["noise_s2"], rel=1e-9)
    assert rec.info["misfit"]["rho"] == h["noise_rho"]
    assert h["constant_fit_misfit"]["s2"] == pytest.approx(rec0.info["misfit"]["s2"], rel=1e-9)
    labelled = [w for w in rec.warnings if w.startswith("constant-input fit: ")]
    assert labelled == ["constant-input fit: " + w for w in rec0.warnings]
    # constant torques, 3% noise against the noise model's 5%: the knots explain the
    # intensity (variance below the noise model's, no structure: runs z above −3); the
    # readings end at 14 m, before the stop, which both fits report (measured: s² 0.276
    # against the constant fit's 0.263, runs z 1.01)
    mf = rec.info["misfit"]
    assert mf["s2"] < 1.0 and mf["runs_z"] > -3.0 and mf["rho"] < 0.5, mf
    assert "the marks end before the fitted stop" in mf["reason"]
    assert "the marks end before the fitted stop" in h["constant_fit_misfit"]["reason"]
    assert sum("the marks end before the fitted stop" in w for w in rec.warnings) == 2


def test_profiles_shapes_identifiability_and_json(constant_case, tmp_path):
    _, rec0, rec = constant_case
    assert rec0.profiles == {} and rec0.profiles_std == {}
    assert "profiles" not in rec0.to_dict()
    for n in ("brake_torque_front", "brake_torque_rear"):
        prof = rec.profiles[n]
        assert isinstance(prof, tj.Profile)
        assert prof.times.shape == prof.values.shape == rec.profiles_std[n].shape == (4,)
        assert prof.times[0] == 0.0 and np.all(np.diff(prof.times) > 0)
        share = rec.info["profiles_identifiability"][n]["data_share"]
        assert len(share) == 4 and all(0.0 <= s <= 1.0 + 1e-9 for s in share)
    path = tmp_path / "rec.json"
    rec.to_json(path)
    d = json.loads(path.read_text())
    assert d["profiles"]["brake_torque_front"]["unit"] == "N m"
    assert len(d["profiles"]["brake_torque_rear"]["std"]) == 4
    assert np.all(np.isfinite(rec.residuals)) and np.isfinite(rec.loss)


def test_fit_png_gains_the_history_panel(constant_case, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _, rec0, rec = constant_case
    made = []
    orig = plt.Figure.savefig

    def keep(fig, *a, **k):
        made.append([ax.get_title() for ax in fig.axes])
        return orig(fig, *a, **k)

    plt.Figure.savefig = keep
    try:
        inverse.plot_fit(rec, tmp_path / "fit.png")
        inverse.plot_fit(rec0, tmp_path / "fit0.png")
    finally:
        plt.Figure.savefig = orig
    assert (tmp_path / "fit.png").stat().st_size > 0
    assert any("recovered input histories" in t for t in made[0])
    assert not any("recovered input histories" in t for t in made[1])


# ---------------------------------------------------------------------------------------
# the CLI options
# ---------------------------------------------------------------------------------------
def test_cli_profile_and_anti_lock_options(monkeypatch, tmp_path):
    from twqd_jax.cli import main
    from twqd_jax.cli import reconstruct as cmd

    seen = {}

    def fake(obs, params, **kw):
        seen.update(kw)
        raise ValueError("stop here")

    monkeypatch.setattr(cmd.inverse, "reconstruct", fake)
    rc = main(["reconstruct", "--profile", "brake_torque_front=8", "--profile",
               "brake_torque_rear=6", "--anti-lock", "--out", str(tmp_path / "o"), "--no-cache"])  # fmt: skip
    assert rc == 2
    assert seen["profiles"] == {"brake_torque_front": 8, "brake_torque_rear": 6}
    assert seen["known"]["anti_lock"] is True
    assert cmd._parse_profiles([]) == {}
    with pytest.raises(ValueError, match="--profile: .*knot count in 2..32"):
        cmd._parse_profiles(["brake_torque_front=40"])
    with pytest.raises(ValueError, match="--profile brake_torque_front: the knot count"):
        cmd._parse_profiles(["brake_torque_front=x"])
    with pytest.raises(ValueError, match="is not one of"):
        cmd._parse_profiles(["v0=4"])


# ---------------------------------------------------------------------------------------
# accuracy without an inverse crime (slow)
# ---------------------------------------------------------------------------------------
def _marks(truth, length, noise=0.03, seed=3):
    """Marks of ``truth`` at dt = 0.5 ms with 3% multiplicative noise, as
    :func:`inverse.synthesize` makes them (which describes constant inputs only)."""
    from inverse._observations import MarkObservation, WHEELS, cell_means

    p = tj.default_params()
    s = np.arange(0.0, length, 0.5)
    wheel = np.repeat(np.arange(len(WHEELS)), s.size)
    proto = MarkObservation(wheel, np.tile(s, len(WHEELS)), np.zeros(wheel.size))
    lo, hi = proto.cell_edges()
    traj = tj.simulate(p, truth, dt=FINE_DT, duration=12.0)
    f = np.maximum(np.asarray(cell_means(traj.path_length, traj.deposit, jax.numpy.asarray(wheel),
                                         jax.numpy.asarray(lo), jax.numpy.asarray(hi))), 0.0)  # fmt: skip
    eps = np.asarray(jax.random.normal(jax.random.PRNGKey(seed), f.shape))
    y = np.maximum(f * (1.0 + noise * eps), 0.0)
    return MarkObservation(proto.wheel, proto.s, y, None, "history truth, dt 0.5 ms")


def _stop_time(truth):
    """(stop time [s], longest wheel path [m]) of the truth."""
    res = tj.simulate(tj.default_params(), truth, dt=2e-3, duration=12.0)
    return float(res.stop_time), float(np.max(np.asarray(res.path_length)))


def _say(rec):
    h = rec.info.get("histories", {})
    return dict(v0=rec.values["v0"], constant_fit_v0=h.get("constant_fit", {}).get("v0"),
                smoothness=h.get("smoothness"), iterations=h.get("iterations"),
                profiles={n: np.round(p.values, 1).tolist() for n, p in rec.profiles.items()},
                times=h.get("knot_times_end_s"))  # fmt: skip


def test_history_fit_outside_the_constant_fits_interval_is_flagged():
    # the two fits disagree when the history fit's v0 leaves the constant fit's 95%
    # interval (either may be right: both cases of tests (a) and (b) below disagree)
    const = {"v0": {"value": 17.5, "std": 0.67, "ci95": [16.22, 18.86]}}
    (w,) = H.disagreement({"v0": 19.18}, const)
    assert "19.18" in w and "[16.22, 18.86]" in w and "disagree" in w
    assert H.disagreement({"v0": 18.0}, const) == []
    assert H.disagreement({"v0": 16.0}, const) != []
    assert H.disagreement({"mu_scale": 2.0}, const) == []  # only the speeds are compared


def test_a_history_fit_from_a_release_warns_that_its_v0_interval_is_too_narrow():
    const = {"v0": {"value": 17.5, "std": 0.67, "ci95": [16.22, 18.86]}}
    rel = {"used": True, "release_time": 2.2}
    (w,) = H.release_caution(rel, const)
    assert "2.20 s" in w and "too narrow" in w and "[16.22, 18.86]" in w
    assert H.release_caution(dict(rel, used=False), const) == []
    assert H.release_caution(None, const) == []


@pytest.fixture(scope="module")
def release_start_case():
    """A 12 m/s stop released to a third of the torque at 0.8 s (the wheels then roll
    1.8 s), 3% noise, marks at dt = 0.5 ms; the constant fit without priors (the ramp
    among its unknowns) and the history fit's release start on 2 × 8 knots, the history
    fit itself not run (fast)."""
    t_r = 0.8
    front = tj.Profile([0.0, t_r, t_r + 0.05], [1500.0, 1500.0, 500.0])
    rear = tj.Profile([0.0, t_r, t_r + 0.05], [950.0, 950.0, 320.0])
    truth = tj.Maneuver(12.0, 0.0, front, rear, ramp_time=0.15)
    obs = _marks(truth, _stop_time(truth)[1] + 2.0, seed=1)
    got, orig = {}, H.release_start

    class Stop(Exception):
        pass

    def keep(*a, **k):
        out = orig(*a, **k)
        got.update(out[1])
        raise Stop

    H.release_start = keep
    try:
        with pytest.raises(Stop):
            # the ramp an unknown (no ramped start, which would come first: the release
            # start runs where no ramped start is used)
            inverse.reconstruct(obs, tj.default_params(), profile=False, default_priors=False,
                                n_starts=2, unknowns=("v0", "brake_torque_front",
                                                      "brake_torque_rear", "ramp_time"),
                                profiles={"brake_torque_front": 8, "brake_torque_rear": 8})  # fmt: skip
    finally:
        H.release_start = orig
    return t_r + 0.025, got


def test_release_start_finds_the_release_and_the_speed(release_start_case):
    # the constant fit explains the dark marks as a locked stop (v0 −11% here); the release
    # start finds the step (measured: at 0.950 s against the true midpoint 0.825 s, v0
    # 11.31 m/s, −5.7%) with a misfit far below the constant fit's, on knots that follow
    # it; v0 within 8% (after the release the marks bound it only weakly: with the ramp
    # known instead of fitted the same start gave 0.873 s and −2.6%)
    t_mid, rel = release_start_case
    assert rel["used"] and rel["loss"] < 0.2 * rel["loss_constant"], rel
    assert abs(rel["release_time"] - t_mid) < 0.15, rel
    assert abs(rel["v0"] / 12.0 - 1.0) < 0.08, rel
    assert 0.1 < rel["fraction"] < 0.6, rel  # the truth's third
    for n, t in rel["knot_times"].items():
        t = np.asarray(t)
        assert np.all(np.diff(t) > 0) and t[0] == 0.0
        # two knots a gap apart around the release
        assert np.any(np.isclose(np.diff(t), H.RELEASE_GAP))
        assert np.min(np.abs(t - rel["release_time"])) < H.RELEASE_GAP


def _pedal():
    """(a)'s manoeuvre: the torques rise linearly over 0.6 s from 20 m/s (no onset ramp)."""
    press_f = tj.Profile([0.0, 0.6], [0.0, 1400.0])
    press_r = tj.Profile([0.0, 0.6], [0.0, 900.0])
    return tj.Maneuver(20.0, 0.0, press_f, press_r, ramp_time=0.0)


@pytest.mark.slow
def test_pedal_applied_over_0_6_s_v0_within_2_percent():
    # measured 2026-12-25 at 4982c8a: v0 19.668 (-1.66%), 95% [18.93, 20.42], the last fit
    # at its cap; an L-BFGS start gradient equal to rounding (forward mode) gave -3.05%,
    # and a cap of 500 iterations -2.15%, still not converged (docs/model.md §8.17: the
    # capped fit moves within v0's sd with the optimiser's path)
    # measured 2026-12-22 with the first fit after the ramped start weighted by the noise
    # model (docs/model.md §8.17): v0 20.27 (+1.34%), 95% [19.47, 21.08], the readings'
    # residual variance 0.21 of the noise model's; on the noise seeds 4 and 5 -1.21% and
    # -0.87%, intervals covering. Weighted by the constant fit's estimates (s² 28, ρ 0.98)
    # the same start gave +4.4% in this environment, the fits ending at s² 22, ρ 0.98
    # measured 2026-12-21 with the ramped start (the constant fit redone with the ramp
    # free, docs/model.md §8.17): v0 20.07 (+0.35%), 95% [18.76, 21.44]; on the noise
    # seeds 4 and 5 +0.44% and -3.8% (both covered). The earlier start gave +7.08% here
    # (an expected failure), +6.1% and +68.5% on seeds 4 and 5; every fit stops at its
    # 150-iteration cap, and with the brake history free the marks do not fix v0
    # measured before the step's rework for XLA: v0 20.32 m/s (+1.6%) against the
    # constant fit's 20.65 [20.56, 20.84], the front knots 209, 1181, 1600 N m at 0, 0.46,
    # 0.91 s (truth 0, 1064, 1400); after it (equal results to rounding): 20.09 (+0.5%)
    # against 21.12 [20.14, 22.13] — the capped fits move with rounding
    # (a): the torques rise linearly over 0.6 s (a shape the knots, spread over the whole
    # stop, represent only approximately); v0 within 2% (the tolerance)
    truth = _pedal()
    _, reach = _stop_time(truth)
    obs = _marks(truth, reach + 2.0)
    rec = inverse.reconstruct(obs, tj.default_params(), known={"ramp_time": 0.0},
                              profiles={"brake_torque_front": 8, "brake_torque_rear": 8})  # fmt: skip
    assert abs(rec.values["v0"] / 20.0 - 1.0) < 0.02, _say(rec)
    h = rec.info["histories"]
    assert h["ramp_start"]["used"] and h["ramped_stage"], _say(rec)
    lo, hi = rec.ci95[rec.unknowns.index("v0")]
    assert lo <= 20.0 <= hi, (lo, hi)


def _released(t):
    """(b)'s manoeuvre: locked braking from 18 m/s, the torques down to a third at t [s]."""
    f = tj.Profile([0.0, t, t + 0.05], [1500.0, 1500.0, 500.0])
    r = tj.Profile([0.0, t, t + 0.05], [950.0, 950.0, 320.0])
    return tj.Maneuver(18.0, 0.0, f, r, ramp_time=0.15)


def _release_truth():
    """(b)'s truth, its release 1 s before the stop: (release time [s], manoeuvre, longest
    wheel path [m])."""
    # by bisection on stop(t) − t = 1 s (a release after the locked stop, at 2.54 s,
    # never happens; earlier ones roll longer)
    lo, hi = 1.0, 2.5
    for _ in range(12):
        t_rel = 0.5 * (lo + hi)
        lo, hi = (t_rel, hi) if _stop_time(_released(t_rel))[0] - t_rel > 1.0 else (lo, t_rel)
    truth = _released(t_rel)
    t_stop, reach = _stop_time(truth)
    assert abs(t_stop - t_rel - 1.0) < 0.01
    return t_rel, truth, reach


def _release_fit(priors=None):
    """(b) reconstructed on 2 × 8 knots (the default priors, updated by ``priors``):
    (release midpoint [s], the history fit's release time [s], the reconstruction)."""
    t_rel, truth, reach = _release_truth()
    obs = _marks(truth, reach + 2.0)
    rec = inverse.reconstruct(obs, tj.default_params(), priors=priors,
                              profiles={"brake_torque_front": 8, "brake_torque_rear": 8})  # fmt: skip
    # the release: where the recovered front history crosses the midpoint of its levels
    prof = rec.profiles["brake_torque_front"]
    tt = np.linspace(0.0, float(prof.times[-1]), 2001)
    below = np.nonzero(np.interp(tt, prof.times, prof.values) < 0.5 * (1500.0 + 500.0))[0]
    t_hat = float(tt[below[0]]) if below.size else float("nan")
    return t_rel + 0.025, t_hat, rec


@pytest.fixture(scope="module")
def release_case():
    """(b): locked braking, then the torques drop to a third (the wheels roll again) 1 s
    before the marks end; the default priors."""
    return _release_fit()


@pytest.mark.slow
def test_release_found_and_v0_interval_flagged_as_too_narrow(release_case):
    # what is achieved (measured 2026-12-22 on noise seeds 3-5): a release is found,
    # 0.07-0.25 s from the truth (so within 0.3 s), v0 within 4% (+3.8, -2.6, +1.9%), and
    # the result warns that v0's interval may be too narrow (on seeds 3 and 5 the truth
    # lay within 0.14 m/s of its lower edge; notebook 5's draw missed it by 0.04 m/s)
    t_mid, t_hat, rec = release_case
    assert rec.info["histories"]["release_start"]["used"], _say(rec)
    assert abs(t_hat - t_mid) < 0.3, (t_hat, t_mid, _say(rec))
    assert abs(rec.values["v0"] / 18.0 - 1.0) < 0.04, _say(rec)
    assert any("too narrow" in w for w in rec.warnings), rec.warnings


@pytest.mark.slow
@pytest.mark.xfail(reason="an information limit, measured 2026-12-22: with the default priors "
                   "(friction 10%) the Laplace sd of v0 at the truth itself is 2.7% "
                   "(test_the_marks_fix_v0_to_2_percent_only_with_the_friction_measured), so "
                   "v0 within 2% is about an even chance for any fit; on noise seeds 3 and 5 "
                   "the release -0.005 and -0.10 s, v0 +3.29% and +5.96% (the friction scale "
                   "at 1.08 and 1.13). With the friction measured to 3% both targets are met "
                   "(the test after this one; docs/model.md §8.17)",
                   strict=False)
def test_release_time_within_0_15_s_and_v0_within_2_percent(release_case):
    # (b), the targets: the release within 0.15 s, v0 within 2%
    t_mid, t_hat, rec = release_case
    assert abs(t_hat - t_mid) < 0.15, (t_hat, t_mid, _say(rec))
    assert abs(rec.values["v0"] / 18.0 - 1.0) < 0.02, _say(rec)


@pytest.mark.slow
def test_release_case_with_the_friction_measured_meets_both_targets():
    # (b) with the road's friction measured to 3%, as a reconstruction engineer measures
    # it (a drag-sled reading with its error: 1.033 drawn from N(1, 0.03)): the release
    # within 0.15 s and v0 within 2%, the interval covering, on the test's noise draw.
    # Measured 2026-12-22 on noise seeds 3/4/5 (readings 1.033/1.017/0.998, from
    # default_rng(100 + seed)): with the release start weighted by the constant fit's
    # noise estimates the release +0.09/+0.10/-0.18 s and v0 -0.18/-1.35/+4.32%, seed 5
    # in a wrong basin (its interval missing; the truth's data misfit 69.4 against the end
    # point's 110.0); weighted by the noise model, seed 5 +0.11 s and -1.83% [17.11,
    # 18.24], seed 4 +0.09 s and -1.11% [17.26, 18.35] (docs/model.md §8.17)
    mu_read = 1.0 + 0.03 * float(np.random.default_rng(103).normal())
    t_mid, t_hat, rec = _release_fit(priors={"mu_scale": (mu_read, 0.03)})
    assert abs(t_hat - t_mid) < 0.15, (t_hat, t_mid, _say(rec))
    assert abs(rec.values["v0"] / 18.0 - 1.0) < 0.02, _say(rec)
    lo, hi = rec.ci95[rec.unknowns.index("v0")]
    assert lo <= 18.0 <= hi, (lo, hi)


def _sd_v0_at_truth(truth, obs, knots, *, known=None, priors=None, lam=0.01):
    """The Laplace standard deviation of v0 at the truth itself, relative to v0, and the
    readings' noise level s² there: the precision the marks and the priors allow a fit
    on 2 brake histories on ``knots`` [s] that represent the truth's exactly (v0, the
    knots and the nuisances free, the smoothness prior at λ)."""
    p = tj.default_params()
    prob = inverse.Problem(obs, p, known=known, priors=priors, duration=6.0)
    profiles = {"brake_torque_front": len(knots), "brake_torque_rear": len(knots)}
    bounds = {n: tuple(map(float, prob.bounds[prob.names.index(n)])) for n in profiles}
    hp = H.HistoryProblem(prob, prob.with_noise(1.0, 0.0), profiles,
                          {n: np.asarray(knots, float) for n in profiles}, bounds,
                          {n: b[1] - b[0] for n, b in bounds.items()})  # fmt: skip
    # the truth's nuisances are the default parameters' (every prior's centre here)
    means = {pr.name: pr.mean for pr in prob.priors}
    th = [float(getattr(truth, n)) if n in ("v0", "ramp_time") else means[n] for n in hp.other]
    th = np.concatenate([th] + [np.interp(knots, getattr(truth, n).times, getattr(truth, n).values)
                                for n in profiles])  # fmt: skip
    x = z_from_theta(th, hp.lo, hp.hi, clip=1e-9)
    J, r, _ = H._jacobian(hp, x)  # rows: readings (padded to M), priors, impact; in z
    m, M = prob.m, int(prob.data["y"].shape[0])
    s2 = float(np.mean(r[:m] ** 2))  # the noise model's residual variance at the truth
    sig = sigmoid_np(x)
    dth = (hp.hi - hp.lo) * sig * (1.0 - sig)  # dθ/dz
    P = np.zeros((x.size, x.size))
    P[hp.p_o:, hp.p_o:] = hp.D.T @ hp.D
    A = J[:m].T @ J[:m] / s2 + J[M:].T @ J[M:] + lam * dth[:, None] * P * dth[None, :]
    C = dth[:, None] * np.linalg.pinv(A, rcond=1e-12) * dth[None, :]
    iv = hp.other.index("v0")
    return float(np.sqrt(C[iv, iv]) / th[iv]), s2


@pytest.mark.slow
def test_the_marks_fix_v0_to_2_percent_only_with_the_friction_measured():
    # The precision of (a) and (b) at the truth: the Laplace sd of v0 with the truth's
    # histories on knots that represent them exactly, at the λ the fits choose (0.01).
    # With the default priors (friction 10%) it is 2% or more, so "v0 within 2%" is a
    # two-in-three chance on (a) and about even on (b) for any fit, not a property of
    # the optimiser: v0 ∝ √μ at a given mark length, and the marks hardly tell μ from v0
    # (their correlation 0.97-0.98 in the posterior). With the road's friction measured
    # to 3% (a drag-sled or skid test: `priors={"mu_scale": ...}` or `"drag_factor"`)
    # it is about halved. Measured 2026-12-22 (the values are fixed by the noise seed;
    # the bounds leave room for rounding-level changes of the engine): (a) 2.04%, with
    # the friction measured 1.23%; (b) 2.66%, 1.26%; s² 0.18 and 0.21 (docs/model.md
    # §8.17).
    t_rel, truth_b, reach_b = _release_truth()
    obs_b = _marks(truth_b, reach_b + 2.0)
    knots_b = [0.0, 0.52, 1.04, 1.56, t_rel, t_rel + 0.05, 2.6, 3.1]
    truth_a = _pedal()
    obs_a = _marks(truth_a, _stop_time(truth_a)[1] + 2.0)
    knots_a = [0.0, 0.3, 0.6, 1.2, 1.8, 2.4, 3.0, 3.6]
    got = {}
    for case, truth, obs, knots, known in (("a", truth_a, obs_a, knots_a, {"ramp_time": 0.0}),
                                           ("b", truth_b, obs_b, knots_b, None)):  # fmt: skip
        sd, s2 = _sd_v0_at_truth(truth, obs, knots, known=known)
        sd_mu, _ = _sd_v0_at_truth(truth, obs, knots, known=known,
                                   priors={"mu_scale": (1.0, 0.03)})  # fmt: skip
        got[case] = (sd, sd_mu, s2)
    for case, (sd, sd_mu, s2) in got.items():
        assert 0.1 < s2 < 0.4, got  # 3% noise against the model's 5%: (3/5)² less the floor
        assert sd > 0.019, got  # within 2% then a 70% chance at most (|z| < 1.05)
        assert sd_mu < 0.015, got  # within 2% at 1.3 sd or more


@pytest.mark.slow
def test_abs_stop_v0_within_3_percent():
    # (c): an anti-lock stop (demanded torques well above locking); v0 within 3%
    truth = tj.Maneuver(20.0, 0.0, 1800.0, 1100.0, anti_lock=True)
    _, reach = _stop_time(truth)
    obs = _marks(truth, reach + 2.0)
    rec = inverse.reconstruct(obs, tj.default_params(), known={"anti_lock": True})
    assert abs(rec.values["v0"] / 20.0 - 1.0) < 0.03, _say(rec)


def test_profile_names_are_the_engines_profile_fields():
    # inverse may not import twqd_jax's private modules: the list is repeated there
    from inverse._histories import PROFILE_NAMES
    from twqd_jax._inputs import PROFILE_FIELDS

    assert PROFILE_NAMES == PROFILE_FIELDS
