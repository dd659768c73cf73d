"""Default-run guard of the forensic validation (docs/model.md §8.15): the coverage of
v0's interval on marks the fitted model did not make. In a file of its own so that the
parallel test run (pytest-xdist, one file per worker) runs it beside the other files."""

import numpy as np

from inverse._validation import check_case


GUARD_SEEDS = tuple(range(6))  # the first six validation cases (not chosen: seeds 0–5)


def test_coverage_guard_on_marks_the_model_did_not_make():
    """Six validation cases (docs/model.md §8.15: truth at 0.5 ms, mass, friction and wear
    law drawn from the priors, CG and stiffnesses off by up to 10%, a random pedal ramp,
    5% noise correlated 0.9 along the marks): the 95% interval of v0 holds the truth in at
    least 5 of them (measured: 6) and the median |v0 error| is below 4% (measured 3.1%).
    With a true coverage of 95%, 4 or fewer of 6 happens 3% of the time; the Laplace
    interval alone covered 3 of these 6. The targets proper (≥ 90% of 40 cases, median
    error < 3%) are checked by ``pytest -m slow`` and ``python -m benchmarks.forensic``;
    the median of six errors of 1–6% scatters by about ±1%, hence 4% here."""
    rows = [check_case(s) for s in GUARD_SEEDS]
    missed = [(r["seed"], round(r["err"], 4), r["ci95"]) for r in rows if not r["covered"]]
    assert len(missed) <= 1, missed
    assert np.median([abs(r["err"]) for r in rows]) < 0.04, [r["err"] for r in rows]
    for r in rows:
        assert r["ci95"][0] < r["est"] < r["ci95"][1]
