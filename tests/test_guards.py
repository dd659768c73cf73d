"""Fast, default-run versions of the slow accuracy checks: the interval coverage of the
reconstruction (docs/model.md §8.8), the NumPy reference port of the model (§7.1) and the
gradient through the friction table (§2.8).

The reference and gradient checks share one compiled loop: the paper case at a coarse 4 ms
step over a 5 s horizon (it stops at 4.25 s).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import inverse
import twqd_jax as tj
from benchmarks.reference_numpy import (  # repo root is on sys.path (pyproject pytest config)
    SLICES,
    NumpyModel,
    integrate_rk4,
    integrate_scipy,
)

PAPER = tj.Maneuver(20.0, -1.5, 700.0, 450.0)
DT = 4e-3  # s: a coarse step, 4× the 1 ms at which the tests of test_forward measure
HORIZON = 5.0  # s: past the 4.25 s stop


@pytest.fixture(scope="module")
def params():
    return tj.default_params("dry_asphalt")


@pytest.fixture(scope="module")
def coarse_run(params):
    return tj.simulate(params, PAPER, dt=DT, duration=HORIZON)


@pytest.fixture(scope="module")
def numpy_model(params):
    return NumpyModel.from_jax(params, PAPER, table=tj.friction_table(params))


# --- NumPy reference ---------------------------------------------------------------------
def test_numpy_rk4_port_matches_simulate_on_every_state(coarse_run, numpy_model):
    """Same RK4 scheme and step in plain NumPy: every state component at the end of the
    paper case (after the stop) agrees to rounding, not just the summaries."""
    assert bool(coarse_run.stopped)
    ref = integrate_rk4(numpy_model, dt=DT, duration=HORIZON)
    final = coarse_run.final
    for name, idx in SLICES.items():
        a = np.asarray(getattr(final, name), dtype=float)
        b = np.asarray(ref.y[idx], dtype=float)
        # measured max |Δ|/max(|ref|, 1e-6) = 1.8e-14 over the 47 components (rounding
        # order of the two codes); 1e-6 keeps components that end near zero comparable
        err = float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-6)))
        assert err < 1e-11, (name, a, b)


def test_scipy_rk45_matches_simulate_at_a_coarse_step(coarse_run, numpy_model):
    """An independent adaptive integrator (RK45, rtol 1e-8, the latch as an ODE state)
    against simulate at 4 ms, through the stop: stopping distance, stop time, total and
    per-wheel wear."""
    ivp = integrate_scipy(numpy_model, duration=HORIZON, rtol=1e-8)
    # measured relative differences: distance 3.7e-10, stop time 5.4e-9, per-wheel wear
    # ≤ 5.1e-8 (unchanged at rtol 1e-10, so this is the 4 ms RK4 step's own error; at
    # RK45's rtol 1e-6 its error, 4.5e-6 in the stop time through the stick–slip brake's
    # C¹ blend, would dominate)
    tol = 2e-7
    np.testing.assert_allclose(float(coarse_run.stopping_distance), ivp.stopping_distance, rtol=tol)
    np.testing.assert_allclose(float(coarse_run.stop_time), ivp.stop_time, rtol=tol)
    wear = np.asarray(coarse_run.wear[-1])
    np.testing.assert_allclose(wear.sum(), ivp.total_wear, rtol=tol)
    np.testing.assert_allclose(wear, ivp.wear, rtol=2 * tol)


# --- gradient through the friction table ----------------------------------------------------
def _outputs(params, maneuver, x):
    """Stopping distance [m] and total wear [mg] with the road roughness h_rms scaled by
    x[0] (it enters only the Persson friction table) and the friction scale x[1]."""
    road = params.road.replace(h_rms=x[0] * params.road.h_rms, mu_scale=x[1])
    tr = tj.simulate(params.replace(road=road), maneuver, dt=DT, duration=HORIZON)
    return jnp.stack([tr.stopping_distance, jnp.sum(tr.wear[-1]) * tj.KG_TO_MG])


_jacobian = jax.jit(jax.jacfwd(_outputs, argnums=2))  # one compile for both manoeuvres


@pytest.mark.parametrize(
    "maneuver, eps",
    [
        # brake-limited paper case: smooth in both parameters; central differences at
        # ε = 1e-4 agree to ≤ 3.3e-7 (distance) and ≤ 7e-8 (wear), falling as ε²
        (PAPER, 1e-4),
        # locked wheels (1500 N m > μF_zR_e): the distance goes as 1/μ. The outputs are
        # C¹ but not C² in the parameters (the C¹ cubic of the friction table and the C¹
        # floor of the wear law, sampled at fixed steps), so differences at ε ≥ 1e-5 are
        # off by up to 0.5% (ε = 1e-4, wear); at ε = 1e-6 measured ≤ 2.3e-7
        (tj.Maneuver(20.0, 0.0, 1500.0, 1500.0), 1e-6),
    ],
    ids=["paper", "locked"],
)
def test_gradient_through_friction_table_matches_finite_differences(params, maneuver, eps):
    x0 = jnp.array([1.0, 1.0])
    jac = np.asarray(_jacobian(params, maneuver, x0))
    y0 = np.asarray(_outputs(params, maneuver, x0))
    # both parameters matter (elasticities: paper distance −0.003, wear −0.42 and −0.49;
    # locked distance −0.94 and −0.96, wear −0.19 and −0.20)
    assert np.all(np.abs(jac) / np.abs(y0[:, None]) > 1e-3), jac
    for j in range(2):
        e = np.zeros(2)
        e[j] = eps
        fd = (np.asarray(_outputs(params, maneuver, x0 + e))
              - np.asarray(_outputs(params, maneuver, x0 - e))) / (2 * eps)  # fmt: skip
        np.testing.assert_allclose(jac[:, j], fd, rtol=1e-6)


# --- interval coverage of the reconstruction ------------------------------------------------
COVERAGE_CASE = tj.Maneuver(15.0, -1.5, 700.0, 450.0)  # the paper's 15 m/s case
N_REPLICATES = 8
MIN_COVERED = 5


def test_v0_interval_coverage_with_data_from_a_finer_step(params):
    """Marks simulated at 0.5 ms with 5% multiplicative noise, fitted at the default 2 ms
    step (the data are not those of the fitted discrete model): the 95% v0 interval must
    cover the truth in at least 5 of 8 replicates, and not be uselessly wide.

    Binomial argument (8 independent replicates): a correct 95% interval covers ≥ 5 with
    probability 0.9996; at the coverage measured on 30 replicates of this setup (26/30 =
    87%, 4 starts) with probability 0.987. An interval 10× too narrow (half-width 0.196 σ) covers
    with p = 0.155 and passes with probability 0.0034. Width: if the intervals are right,
    the standardised errors z = (v̂0 − v0)/σ̂ have Σz²/8 ~ χ²₈/8, below 0.16 (rms z < 0.4)
    with probability 0.004; an interval 10× too wide has rms z ≈ 0.1 and fails.
    """
    s = np.arange(0.0, 28.0, 0.5)  # every 0.5 m to 4 m past the ≈ 24 m marks
    truth = float(COVERAGE_CASE.v0)
    keys = jax.random.split(jax.random.PRNGKey(0), N_REPLICATES)
    covered, z, errors = 0, [], []
    for key in keys:
        obs = inverse.synthesize(params, COVERAGE_CASE, s, noise=0.05, key=key, dt=5e-4)
        rec = inverse.reconstruct(obs, params, known=dict(steering_wheel_angle=-1.5), n_starts=2,
                                  default_priors=False, profile=False)  # the noise-only
        # Laplace interval (the profile's: tests/test_forensic.py)
        j = rec.unknowns.index("v0")
        lo, hi = rec.ci95[j]
        covered += int(lo <= truth <= hi)
        z.append((rec.values["v0"] - truth) / rec.std[j])
        errors.append(abs(rec.values["v0"] - truth) / truth)
    z = np.asarray(z)
    assert covered >= MIN_COVERED, (covered, z)
    assert np.sqrt(np.mean(z**2)) > 0.4, z
    # measured here: 8/8 covered, rms z 0.73, mean |error| 0.035%; over 30 replicates of
    # this setup (4 starts): 26/30 covered, rms z 1.22, mean |error| 0.066% (σ̂ ≈ 0.067%)
    assert np.mean(errors) < 1.5e-3, errors
