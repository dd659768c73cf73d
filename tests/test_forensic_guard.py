"""Default-run guard of the forensic validation (docs/model.md §8.15): v0's interval on
marks the fitted model did not make. In a file of its own so that the parallel test run
(pytest-xdist, one file per worker) runs it beside the other files."""

import pytest

from inverse._validation import check_case

# One of the first six validation cases, chosen by run time (measured 2026-12-25, one
# process: seed 0 93 s with the compiles, seed 5 31 s; seeds 1–4 43–187 s), not by result:
# all six were covered, errors -1.2%, +3.1%, -3.1%, +5.5%, +3.6%, +2.7%. Seed 5 ran here
# too until the default run had to fit its 10 minutes (it cost 54 s of a worker beside
# the other files); it is one of the 40 below. The coverage proper (≥ 90% of 40 cases,
# median error < 3%; seeds 0–39) is `pytest -m slow` (tests/test_inverse_slow.py) and
# ``python -m benchmarks.forensic``.
GUARD_SEEDS = (0,)


@pytest.mark.parametrize("seed", GUARD_SEEDS)
def test_coverage_guard_on_marks_the_model_did_not_make(seed):
    """A validation case (docs/model.md §8.15: truth at 0.5 ms, mass, friction and wear law
    drawn from the priors, CG and stiffnesses off by up to 10%, a random pedal ramp, 5%
    noise correlated 0.9 along the marks): v0 within 5% of the truth (measured -1.24%; the
    intervals are 1 sd ≈ 3% of v0, so 5% is about 1.7 sd) and its 95% interval holds both
    the truth and the estimate (measured [21.59, 24.07] m/s about 23.15 m/s; the Laplace
    interval alone covered 3 of seeds 0–5)."""
    r = check_case(seed)
    assert abs(r["err"]) < 0.05, r
    assert r["covered"], (r["v0"], r["est"], r["ci95"])
    assert r["ci95"][0] < r["est"] < r["ci95"][1], r
