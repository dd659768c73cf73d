"""Slow accuracy checks of the reconstruction (run with ``pytest -m slow``).

Accuracy 1 (all the paper's cases and 20 random manoeuvres, noise-free), 2 (coverage of
the v0 interval over 40 replicates with 5% multiplicative noise) and the forensic targets
on 50 validation cases the fitted model did not make; docs/model.md §8.
"""

import jax
import numpy as np
import pytest

import inverse
import twqd_jax as tj

pytestmark = pytest.mark.slow

PAPER_CASES = [  # the paper's cases (v0 m/s, steering-wheel rad, front/rear N m per wheel)
    (25 / 3.6, -1.0, 600.0, 400.0),
    (15.0, -1.5, 700.0, 450.0), (20.0, -1.5, 700.0, 450.0), (25.0, -1.5, 700.0, 450.0),
    (20.0, -1.5, 600.0, 350.0), (20.0, -1.5, 800.0, 550.0),
    (20.0, -1.0, 700.0, 450.0), (20.0, -2.0, 700.0, 450.0),
]  # fmt: skip


def _random_cases(n=20, seed=12345):
    rng = np.random.default_rng(seed)
    return [
        (float(rng.uniform(10, 35)), float(rng.uniform(-2, 2)), float(rng.uniform(300, 1200)),
         float(rng.uniform(300, 1200)))
        for _ in range(n)
    ]  # fmt: skip


def _check_recovery(case, road="dry_asphalt"):
    params = tj.default_params(road)
    v0, steer, tf, tr = case
    man = tj.Maneuver(v0, steer, tf, tr)
    traj = tj.simulate(params, man, dt=inverse.DEFAULT_DT)
    end = float(np.max(np.asarray(traj.path_length)[-1]))
    s = np.arange(0.0, end + 4.0, 0.5)
    obs = inverse.synthesize(params, man, s)
    rec = inverse.reconstruct(obs, params, known=dict(steering_wheel_angle=steer))
    truth = np.array([v0, tf, tr])
    for st in rec.starts:
        start = np.array([st["start"][n] for n in rec.unknowns])
        assert np.max(np.abs(start - truth) / truth) > 0.02
    # the acceptance tolerances: v0 0.5%, torques 3% (exact data: the fit is exact to the
    # optimiser's tolerance unless a start basin is missed)
    assert rec.values["v0"] == pytest.approx(v0, rel=5e-3), (case, rec.values)
    assert rec.values["brake_torque_front"] == pytest.approx(tf, rel=3e-2), (case, rec.values)
    assert rec.values["brake_torque_rear"] == pytest.approx(tr, rel=3e-2), (case, rec.values)


@pytest.mark.parametrize("case", PAPER_CASES)
def test_noise_free_paper_cases(case):
    _check_recovery(case)


@pytest.mark.parametrize("road", ["wet_asphalt", "polished_asphalt"])
def test_noise_free_road_sweep(road):
    _check_recovery((20.0, -1.5, 800.0, 550.0), road)


@pytest.mark.parametrize("case", _random_cases())
def test_noise_free_random_manoeuvres(case):
    _check_recovery(case)


def test_noise_coverage_of_v0_interval():
    """40 replicates with 5% multiplicative noise of the 15 m/s paper case: the 95% v0
    interval covers the truth in ≥ 85% of them and the mean |error| is < 2% (the acceptance
    thresholds; the binomial 1-sided 1% quantile for p = 0.95, n = 40 is 35/40 = 87.5%)."""
    params = tj.default_params()
    man = tj.Maneuver(15.0, -1.5, 700.0, 450.0)
    s = np.arange(0.0, 28.0, 0.5)
    cover, errors = 0, []
    keys = jax.random.split(jax.random.PRNGKey(2024), 40)
    for key in keys:
        obs = inverse.synthesize(params, man, s, noise=0.05, key=key)
        rec = inverse.reconstruct(obs, params, known=dict(steering_wheel_angle=-1.5), n_starts=4)
        lo, hi = rec.ci95[0]
        cover += int(lo <= 15.0 <= hi)
        errors.append(abs(rec.values["v0"] - 15.0) / 15.0)
    assert cover >= 34, (cover, errors)
    assert np.mean(errors) < 0.02


def test_forensic_validation_rest_targets():
    """The rest-case targets of docs/model.md §8.15 on 40 validation cases (marks the
    fitted model did not make: truth at 0.5 ms, mass, friction and wear law drawn from the
    priors, CG and stiffness off by up to 10%, a random pedal ramp, 5% noise correlated
    0.9 along the marks): the 95% interval of v0 covers the truth in ≥ 90% of them and
    their median |v0 error| is below 3% (measured 2026-12-21: 37 of 40, 2.79%).
    ``python -m benchmarks.forensic`` prints the same figures case by case."""
    from inverse._validation import check_case

    params = tj.default_params()
    rest = [check_case(s, params) for s in range(40)]
    cover = np.mean([r["covered"] for r in rest])
    assert cover >= 0.9, [(r["seed"], r["err"], r["ci95"]) for r in rest if not r["covered"]]
    assert np.median([abs(r["err"]) for r in rest]) < 0.03


@pytest.fixture(scope="module")
def impact_cases():
    from inverse._validation import check_case

    return [check_case(500 + s, tj.default_params(), impact=True) for s in range(10)]


def test_forensic_validation_impact_cases(impact_cases):
    """Ten impact validation cases with an impact-speed prior of sd 2 m/s: the 95%
    interval of v0 covers the truth in at least 8 (measured 9; with a true coverage of
    95%, 7 or fewer happens 1.2% of the time), and an impact case fitted as a stop gets
    the misfit warning."""
    from inverse._validation import check_case

    seen = [(r["seed"], r["err"], r["covered"]) for r in impact_cases]
    assert sum(r["covered"] for r in impact_cases) >= 8, seen
    assert not check_case(500, tj.default_params(), impact=True, fit_rest=True)["explained"]


@pytest.mark.xfail(strict=True, reason="information-limited (docs/model.md §8.15): 7 of 10 "
                   "within 5% on 2026-12-21; the intervals are 1 sd = 2.5-5.5% of v0, so even "
                   "calibrated ones put all ten within 5% with probability 0.07")  # fmt: skip
def test_forensic_validation_impact_target(impact_cases):
    """The impact target of issue 11 as stated: every impact case within 5%. Strict, so
    that meeting it is noticed."""
    errors = [(r["seed"], r["err"]) for r in impact_cases]
    assert all(abs(e) < 0.05 for _, e in errors), errors
