"""Physical laws and properties of the forward engine (docs/model.md §2–§7).

Simulations share a few horizons so that each compiled loop is reused across tests.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import twqd_jax as tj
from twqd_jax import _friction as F
from twqd_jax._handling import understeer_gradient
from twqd_jax._params import static_loads
from twqd_jax._simulate import _simulate_jit
from twqd_jax._tire import fiala_forces, friction_power
from twqd_jax._vehicle import derivatives, initial_state, normal_loads
from twqd_jax._wear import wear_rate

PAPER = tj.Maneuver(20.0, -1.5, 700.0, 450.0)
DT = 1e-3  # s: the step these tests' measured figures were taken at (finer than the default)
H_PAPER = 6.0  # s: horizon of every 20 m/s paper-case run (stops in about 4.4 s); the
# dry-road runs of other checks use it too, so that they share its compiled loop


@pytest.fixture(scope="module")
def dry():
    return tj.default_params("dry_asphalt")


@pytest.fixture(scope="module")
def paper_run(dry):
    return tj.simulate(dry, PAPER, dt=DT, duration=H_PAPER)


def total_wear(tr):
    return np.asarray(tr.wear[-1])


# 1 ------------------------------------------------------------------------------------
def test_static_loads_sum_and_split(dry):
    veh = dry.vehicle
    fz = np.asarray(static_loads(veh))
    mg = float(veh.m * veh.g)
    L = float(veh.a + veh.b)
    np.testing.assert_allclose(fz.sum(), mg, rtol=1e-12)  # exact algebra
    np.testing.assert_allclose((fz[0] + fz[1]) / mg, float(veh.b) / L, rtol=1e-12)
    np.testing.assert_allclose((fz[2] + fz[3]) / mg, float(veh.a) / L, rtol=1e-12)
    # load transfer moves load but conserves the total while no wheel is at the floor
    fz_t = np.asarray(normal_loads(veh, -5.0, 3.0))
    np.testing.assert_allclose(fz_t.sum(), mg, rtol=1e-9)  # softplus floor is 1e-20 away
    assert fz_t[0] + fz_t[1] > fz[0] + fz[1]  # braking loads the front


# 2 ------------------------------------------------------------------------------------
@pytest.mark.parametrize("v0", [10.0, 20.0, 30.0])
def test_locked_wheel_stop_matches_textbook(v0):
    mu = 0.8
    p = tj.default_params(friction="constant", mu=mu, rho=0.0)  # aero off
    m = tj.Maneuver(v0, 0.0, 8000.0, 8000.0, ramp_time=0.0)
    tr = tj.simulate(p, m, dt=DT, duration=5.0)
    assert bool(tr.stopped)
    # the wheels are locked and stay locked (stick–slip brake): no rim creep after 0.2 s
    assert np.all(np.abs(np.asarray(tr.omega)[200:]) * 0.31 < 1e-3)
    expected = v0**2 / (2 * mu * float(p.vehicle.g))
    # the tire builds its sliding force over a fraction of its relaxation length L_x
    # (0.3 m), which adds a fixed distance: measured +0.073, +0.083, +0.098 m at 10, 20,
    # 30 m/s (1.1%, 0.33%, 0.17%); bound L_x / 2 plus 0.1%
    excess = float(tr.stopping_distance) - expected
    assert 0.0 < excess < 0.5 * float(p.tire.L_x) + 1e-3 * expected


# 3 ------------------------------------------------------------------------------------
def test_free_rolling_deceleration(dry):
    v0 = 20.0
    tr = tj.simulate(dry, tj.Maneuver(v0, 0.0, 0.0, 0.0), dt=DT, duration=H_PAPER)
    veh = dry.vehicle
    u = np.asarray(tr.u)
    decel = (u[0] - u[-1]) / float(tr.t[-1])
    v_mean = 0.5 * (u[0] + u[-1])
    aero = 0.5 * float(veh.rho * veh.C_d * veh.A_f) * v_mean**2 / float(veh.m)
    expected = float(veh.f_r * veh.g) + aero
    np.testing.assert_allclose(decel, expected, rtol=0.2)  # issue: within 20%


# 4 ------------------------------------------------------------------------------------
def test_yaw_rate_sign_follows_steering(dry):
    for steer in (+0.5, -0.5):
        tr = tj.simulate(dry, tj.Maneuver(15.0, steer, 0.0, 0.0), dt=DT, duration=H_PAPER)
        r = float(tr.yaw_rate[-1])
        assert np.sign(r) == np.sign(steer), (steer, r)  # ISO: positive steer turns left
        assert abs(float(tr.u[-1] * tr.yaw_rate[-1])) < 0.3 * 9.81  # low g


def test_lightest_wheel_is_rear_right(paper_run):
    fz = np.asarray(paper_run.fz)
    t = np.asarray(paper_run.t)
    window = (t > 0.5) & (t < 3.0)  # established braking and turning
    assert np.all(np.argmin(fz[window], axis=1) == 3)


def test_body_signs_pitch_and_roll(paper_run):
    # braking dives the nose (θ > 0); a right turn rolls the body to the left (φ < 0)
    k = int(1.0 / 1e-3)
    assert float(paper_run.pitch[k]) > 0
    assert float(paper_run.roll[k]) < 0


# 5 ------------------------------------------------------------------------------------
def _energy_balance(traj, params):
    """E(0), E(end) and the integrals of the balance E(end) + losses − e_nc = E(0)
    (docs/model.md §6.3), as floats."""
    f = traj.final
    terms = dict(
        e_brake=float(f.e_brake), e_roll=float(f.e_roll), e_aero=float(f.e_aero),
        e_damp=float(f.e_damp), e_fric=float(jnp.sum(f.e_fric)), e_nc=-float(f.e_nc),
    )  # fmt: skip
    return float(traj.initial_energy), float(tj.mechanical_energy(f, params)), terms


def test_energy_balance_closes(dry, paper_run):
    e0, left, terms = _energy_balance(paper_run, dry)
    # spin energy of the wheels is part of e0 (about 3%)
    spin = 0.5 * float(dry.vehicle.I_w) * 4 * (20.0 / float(dry.vehicle.R_e)) ** 2
    assert 0.01 < spin / e0 < 0.05
    assert terms["e_brake"] > 0 and terms["e_fric"] > 0
    # RK4 at 1 ms: measured |E(end) + Σ − E(0)|/E(0) = 1.3e-12 (2.1e-11 at 2 ms, 7.8e-14 at
    # 0.5 ms: the dt⁴ truncation error of RK4, not rounding)
    err = abs(left + sum(terms.values()) - e0) / e0
    assert err < 1e-11
    # every term matters: leaving out any one (the smallest, e_nc, is 1.1e-4 of E(0))
    # breaks the balance by orders of magnitude more than the bound
    for name, value in terms.items():
        assert abs(left + sum(terms.values()) - value - e0) / e0 > 1e-6, name


@pytest.mark.parametrize(
    "maneuver, bound, spins",
    [
        # locked wheels: measured 1.4e-7 (5.0e-6 at 2 ms, 7.1e-9 at 0.5 ms); the error is
        # the RK4 truncation in the lock transient, where the wheel-spin mode is stiff
        (tj.Maneuver(20.0, 0.0, 3000.0, 3000.0), 1e-6, False),
        # straight braking, wheels rolling: measured 1.3e-12
        (tj.Maneuver(20.0, 0.0, 700.0, 450.0), 1e-11, False),
        # a spin (yaw past 45°): measured 2.2e-9 (4.6e-8 at 2 ms, 1.3e-10 at 0.5 ms)
        (tj.Maneuver(30.0, 3.0, 300.0, 1500.0), 1e-8, True),
    ],
    ids=["locked", "straight", "spin"],
)
def test_energy_balance_closes_other_manoeuvres(dry, maneuver, bound, spins):
    tr = tj.simulate(dry, maneuver, dt=DT, duration=H_PAPER)  # the paper run's compiled loop
    assert bool(tr.stopped) and bool(tr.spun) == spins
    e0, left, terms = _energy_balance(tr, dry)
    assert abs(left + sum(terms.values()) - e0) / e0 < bound


# 6 ------------------------------------------------------------------------------------
def test_straight_braking_is_left_right_symmetric(dry):
    tr = tj.simulate(dry, tj.Maneuver(20.0, 0.0, 700.0, 450.0), dt=DT, duration=H_PAPER)
    w = total_wear(tr)
    np.testing.assert_allclose(w[0], w[1], rtol=1e-9)  # exact mirror symmetry of the model
    np.testing.assert_allclose(w[2], w[3], rtol=1e-9)
    assert abs(float(tr.y[-1])) < 1e-9


def test_mirrored_steering_mirrors_wheels(dry, paper_run):
    mirror = tj.simulate(dry, PAPER.replace(steering_wheel_angle=1.5), dt=DT, duration=H_PAPER)
    w, wm = total_wear(paper_run), total_wear(mirror)
    np.testing.assert_allclose(wm[[1, 0, 3, 2]], w, rtol=1e-7)  # float64 round-off only
    np.testing.assert_allclose(float(mirror.y[-1]), -float(paper_run.y[-1]), rtol=1e-7)


# 7 ------------------------------------------------------------------------------------
def test_zero_slip_gives_zero_power_and_wear(dry):
    fx, fy = fiala_forces(0.0, 0.0, 4000.0, 0.9, 6e4, 4e4)
    assert float(fx) == 0.0 and float(fy) == 0.0
    p = friction_power(fx, fy, 0.0, 0.0)
    assert float(p) == 0.0
    assert float(wear_rate(p, dry.rubber)) == 0.0
    assert float(wear_rate(-50.0, dry.rubber)) == 0.0  # stored energy returned: no wear


def test_wear_non_negative_and_non_decreasing(paper_run):
    w = np.asarray(paper_run.wear)
    assert np.all(w >= 0)
    assert np.all(np.diff(w, axis=0) >= -1e-18)
    assert np.all(np.asarray(paper_run.wear_rate) >= 0)
    assert np.all(np.asarray(paper_run.deposit) >= 0)


# 8 ------------------------------------------------------------------------------------
def test_rk4_convergence_in_dt(dry, paper_run):
    fine = tj.simulate(dry, PAPER, dt=5e-4, duration=H_PAPER)
    d1, d2 = float(paper_run.stopping_distance), float(fine.stopping_distance)
    w1, w2 = total_wear(paper_run).sum(), total_wear(fine).sum()
    assert abs(d1 - d2) / d2 < 5e-3  # issue: < 0.5%
    assert abs(w1 - w2) / w2 < 5e-3


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_bounded_to_rest_in_both_precisions(dtype):
    p = tj.default_params(dtype=dtype)
    tr = tj.simulate(p, PAPER, dt=DT, duration=H_PAPER)
    assert tr.wear.dtype == dtype
    for name in ("u", "v", "yaw_rate", "omega", "fz", "wear", "deposit", "slip_ratio"):
        arr = np.asarray(getattr(tr, name))
        assert np.all(np.isfinite(arr)), name
    assert bool(tr.stopped)
    assert np.max(np.abs(np.asarray(tr.omega))) < 1.01 * 20.0 / 0.31


def test_float32_agrees_with_float64(paper_run):
    tr32 = tj.simulate(tj.default_params(dtype=jnp.float32), PAPER, dt=DT, duration=H_PAPER)
    # float32 accumulates round-off over 6000 steps; 1% is ample for a stable run
    np.testing.assert_allclose(total_wear(tr32), total_wear(paper_run), rtol=1e-2)


# 9 ------------------------------------------------------------------------------------
def _outputs(dry, x, dt, duration):
    m = tj.Maneuver(x[0], x[3], x[1], x[2])
    tr = tj.simulate(dry, m, dt=dt, duration=duration)
    return jnp.concatenate([tr.wear[-1] * 1e6, tr.stopping_distance[None]])


@pytest.mark.parametrize("case", [(15.0, 700.0, 450.0, -1.5), (20.0, 700.0, 450.0, -1.5)])
def test_gradients_match_finite_differences(dry, case):
    dt, duration = 2e-3, H_PAPER
    x = jnp.asarray(case)
    jac = jax.jacfwd(lambda x: _outputs(dry, x, dt, duration))(x)
    assert np.all(np.isfinite(np.asarray(jac)))
    f = jax.jit(lambda x: _outputs(dry, x, dt, duration))
    steps = np.array([0.02, 2.0, 2.0, 0.01])
    fd = np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for h, e in zip(steps, np.eye(4))], 1)
    jac = np.asarray(jac)
    # 2% of each output's largest sensitivity (relative to the input scale), the bound
    scale = np.abs(jac * np.asarray(x)).max(axis=1, keepdims=True)
    err = np.abs((jac - fd) * np.asarray(x)) / scale
    assert np.all(err < 0.02), err
    # reverse mode (jax.grad) agrees with forward mode
    g = jax.grad(lambda x: _outputs(dry, x, dt, duration)[0])(x)
    np.testing.assert_allclose(np.asarray(g), jac[0], rtol=1e-6, atol=1e-12)


def test_gradients_finite_at_standstill_and_lock(dry):
    table = tj.build_friction_table(dry.road, dry.rubber)
    m = tj.Maneuver(*(jnp.asarray(v) for v in (5.0, -1.5, 3000.0, 3000.0, 0.15)))

    def rate_norm(state_scale):
        s = initial_state(dry, 0.0)
        s = s.replace(u=state_scale * 0.0, omega=jnp.zeros(4) * state_scale)  # standstill
        d, aux = derivatives(s, 1.0, m, dry, table)
        return sum(jnp.sum(x**2) for x in jax.tree_util.tree_leaves(d)) + jnp.sum(aux["wear_rate"])

    g = jax.grad(rate_norm)(1.0)
    assert np.isfinite(float(g))
    # locked wheels: huge brake torque, gradient of wear and distance w.r.t. inputs
    jac = jax.jacfwd(lambda x: _outputs(dry, x, 2e-3, H_PAPER))(jnp.asarray([20.0, 6000.0, 6000.0, 0.0]))
    assert np.all(np.isfinite(np.asarray(jac)))
    # and a start at (almost) standstill
    jac0 = jax.jacfwd(lambda x: _outputs(dry, x, 2e-3, H_PAPER))(jnp.asarray([0.3, 700.0, 450.0, -1.5]))
    assert np.all(np.isfinite(np.asarray(jac0)))


# 10 -----------------------------------------------------------------------------------
def test_simplified_friction_within_3pct_of_savkoor(dry):
    v = jnp.logspace(-2, math.log10(30.0), 60)
    mu_p = F.persson_components(v, dry.road, dry.rubber)["mu"]
    mu_s = F.savkoor_friction(v, dry.road)
    assert float(jnp.max(jnp.abs(mu_p / mu_s - 1))) < 0.03  # the paper's Fig. 4 claim


@pytest.mark.parametrize("model", ["persson", "savkoor"])
def test_wet_is_below_dry_everywhere(model):
    v = jnp.logspace(-5.0, math.log10(50.0), 60)  # 1e-5 … 50 m/s
    dry = tj.default_params("dry_asphalt", model)
    wet = tj.default_params("wet_asphalt", model)
    mu_d = F.kinetic_friction(v, dry.road, dry.rubber)
    mu_w = F.kinetic_friction(v, wet.road, wet.rubber)
    assert np.all(np.asarray(mu_w) < np.asarray(mu_d))


def test_table_interpolation_matches_direct_evaluation(dry):
    table = tj.build_friction_table(dry.road, dry.rubber)
    v = jnp.asarray([0.013, 0.3, 2.7, 17.0])
    v_lookup = jnp.sqrt(v**2 + dry.road.v_slide_min**2 + F.V_EPS**2)  # the documented lookup speed
    direct = F.kinetic_friction(v_lookup, dry.road, dry.rubber)
    # 48-term Chebyshev series (docs/model.md §2.8): measured 6e-15; tests/test_friction.py
    # checks every road and model at 1003 speeds
    np.testing.assert_allclose(tj.table_friction(table, v), direct, rtol=1e-12)


def test_friction_table_gradient_flows_to_road_parameters(dry):
    def mu_at(h_rms):
        road = dry.road.replace(h_rms=h_rms)
        return tj.table_friction(tj.build_friction_table(road, dry.rubber), 5.0)

    g = float(jax.grad(mu_at)(dry.road.h_rms))
    h = 1e-6
    fd = float((mu_at(dry.road.h_rms + h) - mu_at(dry.road.h_rms - h)) / (2 * h))
    np.testing.assert_allclose(g, fd, rtol=1e-4)  # smooth in h_rms; FD truncation ~1e-6


# 11 -----------------------------------------------------------------------------------
def test_default_vehicle_understeers(dry):
    k, _ = understeer_gradient(dry)
    assert 2.0 <= k <= 4.0  # deg/g, docs/model.md §9.5


@pytest.mark.parametrize("v0", [15.0, 20.0])
def test_paper_dry_cases_do_not_spin(dry, v0):
    tr = tj.simulate(dry, PAPER.replace(v0=v0), dt=DT, duration=H_PAPER)
    assert not bool(tr.spun)
    assert float(tr.max_sideslip) < math.radians(5.0)  # docs/model.md §9.5


def test_validation_manoeuvre_peak_yaw_rate(dry):
    tr = tj.simulate(dry, tj.Maneuver(25 / 3.6, -1.0, 600.0, 400.0), dt=DT, duration=H_PAPER)
    peak = float(jnp.min(tr.yaw_rate))
    assert abs(peak + 0.08) < 0.004  # Fig. 9: 0.08 rad/s, calibrated steering ratio (5%)


# 12 -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_sweeps(dry):
    """Speed sweep (15, 20, 25 m/s) and steer sweep (−1, −1.5, −2 rad) of docs/model.md §9."""
    speed = {v0: tj.simulate(dry, PAPER.replace(v0=v0), dt=DT, duration=8.0) for v0 in (15.0, 20.0, 25.0)}
    steer = {st: tj.simulate(dry, PAPER.replace(steering_wheel_angle=st), dt=DT, duration=8.0)
             for st in (-1.0, -1.5, -2.0)}  # fmt: skip
    return speed, steer


def test_paper_trends_on_stable_runs(paper_sweeps):
    speed, steer = paper_sweeps
    runs = list(speed.values()) + list(steer.values())
    assert not any(bool(r.spun) for r in runs)  # the trends are read on runs that do not spin
    totals = [total_wear(speed[v]).sum() for v in (15.0, 20.0, 25.0)]
    assert totals[0] < totals[1] < totals[2]  # wear grows with speed
    for r in runs:
        w = total_wear(r)
        assert w[0] + w[1] > w[2] + w[3]  # front wears more than rear
        assert w[3] > w[2]  # RR (lightest) wears most on the rear axle
    # steering −1…−2 rad changes total wear less than the speed sweep does
    steer_totals = [total_wear(r).sum() for r in steer.values()]
    assert np.ptp(steer_totals) < np.ptp(totals)


def test_wet_wears_more_than_dry():
    case = tj.Maneuver(20.0, -1.5, 800.0, 550.0)  # the paper's road sweep (Figs. 16, 17)
    w = {}
    for road in ("dry_asphalt", "wet_asphalt"):
        tr = tj.simulate(tj.default_params(road), case, dt=DT, duration=8.0)
        assert not bool(tr.spun)
        w[road] = total_wear(tr).sum()
    assert w["wet_asphalt"] > w["dry_asphalt"]


# 13 -----------------------------------------------------------------------------------
def test_friction_quadrature_converged(dry):
    v = jnp.logspace(-2, math.log10(30.0), 12)
    base = F.persson_components(v, dry.road, dry.rubber)["mu"]
    fine = F.persson_components(v, dry.road, dry.rubber, n_q=2 * F.N_Q, n_phi=2 * F.N_PHI)
    assert float(jnp.max(jnp.abs(fine["mu"] / base - 1))) < 5e-3  # docs/model.md §2.8


# API ----------------------------------------------------------------------------------
def test_vmap_equals_loop(dry):
    v0s = jnp.asarray([12.0, 16.0, 20.0])
    batch = tj.Maneuver(v0s, jnp.full(3, -1.5), jnp.full(3, 700.0), jnp.full(3, 450.0), jnp.full(3, 0.15))
    vm = jax.vmap(lambda m: tj.simulate(dry, m, dt=2e-3, duration=H_PAPER))(batch)
    for i, v0 in enumerate(np.asarray(v0s)):
        one = tj.simulate(dry, PAPER.replace(v0=float(v0)), dt=2e-3, duration=H_PAPER)
        np.testing.assert_allclose(vm.wear[i], one.wear, rtol=1e-10, atol=1e-20)
        np.testing.assert_allclose(vm.stopping_distance[i], one.stopping_distance, rtol=1e-10)


def test_no_recompilation_when_values_change(dry, paper_run):
    before = _simulate_jit._cache_size()
    tj.simulate(dry, PAPER.replace(v0=19.0, brake_torque_front=650.0), dt=DT, duration=H_PAPER)
    tj.simulate(dry.replace(vehicle=dry.vehicle.replace(m=jnp.asarray(1600.0))), PAPER, dt=DT, duration=H_PAPER)
    assert _simulate_jit._cache_size() == before


def test_default_duration_reaches_rest(dry):
    tr = tj.simulate(dry, tj.Maneuver(12.0, 0.0, 900.0, 600.0), dt=DT)
    assert bool(tr.stopped)
    assert float(tr.t[-1]) >= float(tr.stop_time)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(maneuver=tj.Maneuver(-1.0, 0.0, 0.0, 0.0)), "v0"),
        (dict(maneuver=tj.Maneuver(float("nan"), 0.0, 0.0, 0.0)), "v0"),
        (dict(maneuver=tj.Maneuver(10.0, 0.0, -5.0, 0.0)), "brake_torque_front"),
        (dict(maneuver=PAPER, dt=-1e-3), "dt"),
        (dict(maneuver=PAPER, duration=-2.0), "duration"),
    ],
)
def test_bad_input_raises_value_error(dry, kwargs, match):
    with pytest.raises(ValueError, match=match):
        tj.simulate(dry, **kwargs)


def test_bad_names_raise_value_error():
    with pytest.raises(ValueError, match="road"):
        tj.default_params("icy_road")
    with pytest.raises(ValueError, match="friction"):
        tj.default_params(friction="coulomb")
    with pytest.raises(ValueError, match="cy_coef_rear"):
        tj.default_params(cy_coef_rar=20.0)
    with pytest.raises(ValueError, match="mu"):
        tj.default_params(friction="constant", mu=5.0)


def test_wear_differences_definition(paper_run):
    d = tj.wear_differences(paper_run)
    w = np.asarray(paper_run.wear)
    np.testing.assert_allclose(d["front_axle"], w[:, 0] - w[:, 1])
    np.testing.assert_allclose(d["rear_axle"], w[:, 2] - w[:, 3])
    np.testing.assert_allclose(d["right_side"], w[:, 1] - w[:, 3])
    np.testing.assert_allclose(d["left_side"], w[:, 0] - w[:, 2])


def test_rk4_stage_loop_equals_unrolled(dry):
    from twqd_jax._simulate import friction_table, rk4_step

    table = friction_table(dry)
    m = jax.tree_util.tree_map(jnp.asarray, PAPER)
    s = initial_state(dry, m.v0)
    dt = jnp.asarray(1e-3)
    for k in range(3):
        a, _ = rk4_step(s, k * dt, dt, m, dry, table)
        b, _ = rk4_step(s, k * dt, dt, m, dry, table, stage_loop=True)
        for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
            np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-15)  # same arithmetic
        s = a


def test_friction_table_cache_follows_the_values():
    """``simulate``'s friction table cache: the same parameter object gives the same table
    (looked up by identity, no copy to the host), a changed road gives a new one equal to
    a fresh build, and NumPy leaves of the same values hit the value-keyed cache."""
    from twqd_jax._simulate import friction_table

    p = tj.default_params()
    t1, t2 = friction_table(p), friction_table(p)
    assert t1 is t2
    rough = p.replace(road=p.road.replace(h_rms=jnp.asarray(0.3e-3)))
    t3 = friction_table(rough)
    fresh = tj.build_friction_table(rough.road, rough.rubber)
    # the cache's jitted build against the eager one: rounding (≤ 1e-11 of the largest
    # coefficient; the small ones differ in their 12th digit)
    for a, b in zip(jax.tree_util.tree_leaves(t3), jax.tree_util.tree_leaves(fresh)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * float(np.max(np.abs(b))))
    assert not np.allclose(np.asarray(t3.coeffs), np.asarray(t1.coeffs))
    as_numpy = p.replace(road=jax.tree_util.tree_map(np.asarray, p.road))
    assert friction_table(as_numpy) is t1
