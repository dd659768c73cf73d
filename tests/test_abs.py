"""Anti-lock braking (Maneuver(..., anti_lock=True), docs/model.md §4.11): the slip band,
the stopping distance against a locked stop, the applied torque, and finite gradients at
the stop. Float64 (conftest.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import twqd_jax as tj
from twqd_jax._abs import ABS_SETTINGS

V0 = 25.0
HARD = 3000.0  # N m per wheel: locks every wheel without ABS on both roads
DURATION = 6.0  # s, one horizon for every run (one compiled loop per ABS setting)


@pytest.fixture(scope="module", params=["dry_asphalt", "wet_asphalt"])
def stops(request):
    p = tj.default_params(request.param)
    locked = tj.simulate(p, tj.Maneuver(V0, 0.0, HARD, HARD), duration=DURATION)
    abs_ = tj.simulate(p, tj.Maneuver(V0, 0.0, HARD, HARD, anti_lock=True), duration=DURATION)
    return request.param, locked, abs_


def test_abs_keeps_slip_in_its_band(stops):
    # after the first 0.3 s (the demand ramps to 3000 N m in 0.15 s and the first
    # reduction catches the wheel) and above the controller's cut-out speed, every wheel's
    # |slip| stays inside [slip_lo, slip_hi] widened by 2 sigmoid widths (0.02): the band
    # is enforced by sigmoids of that width, not by a hard switch
    road, locked, abs_ = stops
    assert bool(abs_.finite) and bool(abs_.stopped)
    t, u = np.asarray(abs_.t), np.asarray(abs_.u)
    slip = np.abs(np.asarray(abs_.slip_ratio))
    live = (t > 0.3) & (u > ABS_SETTINGS.v_off + 1.0)
    assert live.sum() > 200
    tol = 2 * ABS_SETTINGS.slip_width
    assert np.all(slip[live] > ABS_SETTINGS.slip_lo - tol), road
    assert np.all(slip[live] < ABS_SETTINGS.slip_hi + tol), road
    # without ABS the same demand locks the wheels (|slip| ≈ 1)
    assert np.all(np.abs(np.asarray(locked.slip_ratio))[live] > 0.95)


def test_abs_stops_shorter_than_a_locked_stop(stops):
    # Forkenbrock, Flick & Garrott, "A Test Track Performance Evaluation of Current
    # Production Light Vehicle Antilock Brake Systems" (NHTSA, 1999): on paved surfaces,
    # dry and wet, ABS stops are shorter than the same car's stops with ABS disabled. The
    # size asserted, 5–15% shorter, is the ratio of sliding to peak friction the
    # distances scale with (μ_slide/μ_peak ≈ 0.82 dry, 0.88 wet on this model, §4.11),
    # less the build-up and the low-speed hand-back; measured 11.9% dry, 8.2% wet
    road, locked, abs_ = stops
    ratio = float(abs_.stopping_distance / locked.stopping_distance)
    assert 0.85 <= ratio <= 0.95, (road, ratio)


def test_abs_deposit_is_faint_and_applied_torque_below_demand(stops):
    road, locked, abs_ = stops
    # the rubber laid down is a fraction of the locked stop's (measured ≈ 1/8)
    assert float(np.sum(abs_.deposit)) < 0.25 * float(np.sum(locked.deposit))
    tb = np.asarray(abs_.brake_torque)
    assert np.all(tb <= HARD + 1e-9) and np.all(tb >= -1e-9)
    t = np.asarray(abs_.t)
    # while the controller works it withholds most of the demand ...
    mid = (t > 0.5) & (np.asarray(abs_.u) > 5.0)
    assert np.all(tb[mid] < 0.6 * HARD)
    # ... and hands the brake back below its cut-out speed (re-applying at its build
    # rate): every wheel's slip leaves the band in the last metre (measured ≈ 0.44)
    slow = (np.asarray(abs_.u) < ABS_SETTINGS.v_off) & (np.asarray(abs_.moving) > 0.5)
    assert np.all(np.max(np.abs(np.asarray(abs_.slip_ratio))[slow], axis=0) > 0.3)


def test_light_braking_passes_through_unchanged():
    # 300 N m never approaches the slip band: the modulator withholds next to nothing
    # (the sigmoid tail of the reduction, σ(−13), leaves < 0.01 N m; measured 5e-4) and
    # the run equals the one without ABS to 1e-5 relative
    p = tj.default_params()
    m = tj.Maneuver(15.0, -0.5, 300.0, 200.0)
    a = tj.simulate(p, m, duration=DURATION)
    b = tj.simulate(p, m.replace(anti_lock=True), duration=DURATION)
    np.testing.assert_allclose(b.brake_torque, a.brake_torque, rtol=0, atol=1e-2)
    np.testing.assert_allclose(b.x, a.x, rtol=1e-5, atol=1e-6)
    assert float(jnp.max(jnp.abs(b.final.abs_release))) < 1e-2
    assert a.final.abs_release is None  # no leaf without ABS: the run is the old one


def test_vector_field_gradients_finite_at_the_stop_with_abs():
    # the ABS vector field at rest and at lock (u → 0, ω = 0, part of the demand
    # withheld) and at the cut-out speed: jax.jacfwd of every rate with respect to every
    # state leaf and the demand is finite
    from twqd_jax._vehicle import derivatives, initial_state

    p = tj.default_params()
    table = tj.build_friction_table(p.road, p.rubber)

    def rates(x, u, omega):
        s = initial_state(p, u, anti_lock=True)
        s = s.replace(omega=jnp.full(4, omega), abs_release=jnp.full(4, 0.3) * x[0])
        m = tj.Maneuver(u, 0.0, x[0], x[1], anti_lock=True)
        d, aux = derivatives(s, 1.0, m, p, table)
        return jax.tree_util.tree_leaves((d, aux))

    jac = jax.jit(jax.jacfwd(rates))
    x = jnp.array([2500.0, 2000.0])
    for u, omega in [(0.0, 0.0), (0.05, 0.0), (ABS_SETTINGS.v_off, 5.0), (20.0, 55.0)]:
        for leaf in jax.tree_util.tree_leaves((rates(x, u, omega), jac(x, u, omega))):
            assert np.all(np.isfinite(np.asarray(leaf))), (u, omega)


@pytest.mark.slow
def test_no_nan_in_gradients_with_abs_active_at_the_stop():
    # a short ABS stop to rest inside the horizon; d(stopping distance)/d(v0, demands)
    # by jax.grad are finite and match central differences: v0 (h = 1e-3 m/s) to 1e-3
    # relative; the demands barely matter while ABS limits the torque (|g| ~ 1e-4 m per
    # N m), checked to 2e-5 m/(N m) absolute (h = 1 N m)
    p = tj.default_params()

    def dist(x):
        m = tj.Maneuver(x[0], 0.0, x[1], x[2], anti_lock=True)
        traj = tj.simulate(p, m, duration=2.5)
        return traj.stopping_distance + 0.0 * jnp.sum(traj.deposit)

    x0 = jnp.array([10.0, 2500.0, 2000.0])
    g = jax.grad(dist)(x0)
    assert np.all(np.isfinite(g))
    f = jax.jit(dist)
    for i, (h, rtol, atol) in enumerate([(1e-3, 1e-3, 0.0), (1.0, 0.0, 2e-5), (1.0, 0.0, 2e-5)]):
        e = jnp.zeros(3).at[i].set(h)
        np.testing.assert_allclose(g[i], (f(x0 + e) - f(x0 - e)) / (2 * h), rtol=rtol, atol=atol)
