"""Input histories (tj.Profile, docs/model.md §4.10): equivalence with constants, a pedal
release, validation, batching and gradients. Float64 (conftest.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import twqd_jax as tj
from twqd_jax._inputs import profile_value
from twqd_jax._simulate import stop_time_estimates

PARAMS = tj.default_params()


def _leaves(traj):
    return [np.asarray(x, dtype=float) for x in jax.tree_util.tree_leaves(traj)]


def test_profile_value_interpolates_and_holds():
    p = tj.Profile([0.5, 1.0, 2.0], [10.0, 20.0, 0.0])
    t = jnp.array([0.0, 0.5, 0.75, 1.0, 1.5, 2.0, 5.0])
    got = jax.vmap(lambda tt: profile_value(p, tt))(t)
    np.testing.assert_allclose(got, [10.0, 10.0, 15.0, 20.0, 10.0, 0.0, 0.0], rtol=0, atol=1e-12)
    assert float(profile_value(tj.Profile([0.0], [3.0]), 1.0)) == 3.0
    assert isinstance(p.times, np.ndarray)  # lists are stored as arrays, not as pytree nodes


def test_constant_profile_equals_constant_input():
    # the same ramped numbers reach the vector field; tolerance 1e-9 of each leaf's
    # largest magnitude: the interpolation w·(v1 − v0) + v0 of equal values is exact,
    # so only rounding in the fused loop can differ (measured ≤ 5e-12 absolute)
    base = tj.Maneuver(20.0, -1.5, 700.0, 450.0)
    prof = tj.Maneuver(20.0, tj.Profile([0.0, 1.0], [-1.5, -1.5]),
                       tj.Profile([0.0, 0.7, 3.0], [700.0, 700.0, 700.0]), 450.0)
    a = tj.simulate(PARAMS, base, duration=2.0)
    b = tj.simulate(PARAMS, prof, duration=2.0)
    for x, y in zip(_leaves(a), _leaves(b)):
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-9 * max(1.0, float(np.max(np.abs(x)))))
    np.testing.assert_allclose(stop_time_estimates(PARAMS, prof), stop_time_estimates(PARAMS, base),
                               rtol=1e-9)


def test_pedal_release_ends_the_deposit():
    # the front wheels locked until t_r, the pedal released over 20 ms: after the relaxed
    # slips have decayed (L_x/V ≈ 20 ms, a few of them) the deposit is gone: below 1e-3 of
    # its locked level; before t_r it is at the locked level. (The same structure of
    # inputs as the test above: one compiled loop.)
    t_r = 0.8
    press = tj.Profile([0.0, t_r, t_r + 0.02], [3000.0, 3000.0, 0.0])
    m = tj.Maneuver(20.0, tj.Profile([0.0, 1.0], [0.0, 0.0]), press, 0.0, ramp_time=0.1)
    traj = tj.simulate(PARAMS, m, duration=2.0)
    t, dep = np.asarray(traj.t), np.asarray(traj.deposit)[:, :2]
    locked = dep[(t > 0.4) & (t < t_r)]
    assert np.all(locked > 0.0)
    level = np.median(locked, axis=0)
    after = dep[t > t_r + 0.25]
    assert np.all(after < 1e-3 * level)
    # the brake torque reported is the released history
    assert np.all(np.asarray(traj.brake_torque)[t > t_r + 0.02] == 0.0)
    # the wheels roll again: |slip| at the rolling-resistance level (measured ≤ 2.2e-3)
    assert np.all(np.abs(np.asarray(traj.slip_ratio))[t > t_r + 0.25] < 5e-3)


def test_vmap_over_profile_values_matches_single_runs():
    times = jnp.array([0.0, 0.5, 1.0])
    vals = jnp.array([[0.0, 1200.0, 1200.0], [0.0, 900.0, 600.0]])

    def run(v):
        m = tj.Maneuver(12.0, 0.0, tj.Profile(times, v), 300.0, ramp_time=0.0)
        return tj.simulate(PARAMS, m, duration=2.0).stopping_distance

    batched = jax.jit(jax.vmap(run))(vals)
    single = [run(v) for v in vals]
    # same loop per member: equal to rounding (1e-10 relative)
    np.testing.assert_allclose(batched, single, rtol=1e-10)
    assert float(batched[0]) < float(batched[1])  # more braking, shorter stop


def test_input_evaluation_differentiable_in_values_and_times():
    # the ramped inputs at t by jax.jacfwd against central differences (h = 1e-6; the
    # history is linear between knots, so the differences are exact to rounding: 1e-6)
    from twqd_jax._inputs import driver_inputs

    def inputs(x, t):
        prof = tj.Profile(jnp.stack([0.0, x[1], 3.0]), jnp.stack([0.0, x[0], x[0]]))
        return jnp.stack(driver_inputs(tj.Maneuver(8.0, prof, prof, 400.0, ramp_time=0.1), t))

    x0 = jnp.array([900.0, 0.4])
    for t in (0.05, 0.3, 1.0, 4.0):
        jac = jax.jacfwd(inputs)(x0, t)
        assert np.all(np.isfinite(jac))
        for i in range(2):
            e = jnp.zeros(2).at[i].set(1e-6)
            num = (inputs(x0 + e, t) - inputs(x0 - e, t)) / 2e-6
            np.testing.assert_allclose(jac[:, i], num, rtol=1e-6, atol=1e-6)


@pytest.mark.slow
def test_gradient_in_values_and_times_matches_finite_differences():
    # d(stopping distance)/d(knot value) and d/d(knot time) by jax.grad against central
    # differences (h = 1 N m, 1 ms; the knot time is away from every step of the 5 ms
    # grid's kinks only in the smooth sense: the history is linear between knots, so the
    # distance is smooth in the time). Tolerance 2% relative: the differences carry the
    # O(h²) error and the latch's rounding.
    def dist(x):
        prof = tj.Profile(jnp.stack([0.0, x[1], 3.0]), jnp.stack([0.0, x[0], x[0]]))
        m = tj.Maneuver(8.0, 0.0, prof, 400.0, ramp_time=0.0)
        return tj.simulate(PARAMS, m, duration=3.0).stopping_distance

    x0 = jnp.array([900.0, 0.4])
    g = jax.grad(dist)(x0)
    assert np.all(np.isfinite(g))
    fd = jax.jit(dist)
    for i, h in enumerate([1.0, 1e-3]):
        e = jnp.zeros(2).at[i].set(h)
        num = (fd(x0 + e) - fd(x0 - e)) / (2 * h)
        np.testing.assert_allclose(g[i], num, rtol=2e-2)
    assert float(g[0]) < 0.0 < float(g[1])  # more torque shorter, a later press longer


@pytest.mark.parametrize("bad, text", [
    (dict(brake_torque_front=tj.Profile([0.0, 0.0], [1.0, 2.0])), "strictly increasing"),
    (dict(brake_torque_front=tj.Profile([-0.1, 1.0], [1.0, 2.0])), ">= 0 s"),
    (dict(brake_torque_rear=tj.Profile([0.0, np.nan], [1.0, 2.0])), "finite"),
    (dict(brake_torque_rear=tj.Profile([0.0, 1.0], [1.0, -2.0])), r"\[0, 20000\] N m"),
    (dict(steering_wheel_angle=tj.Profile([0.0, 1.0], [0.0, 11.0])), r"\[-10, 10\] rad"),
    (dict(steering_wheel_angle=tj.Profile([0.0, 1.0], [0.0, np.inf])), "finite"),
    (dict(brake_torque_front=tj.Profile([0.0, 1.0, 2.0], [1.0, 2.0])), "same number of knots"),
    (dict(v0=tj.Profile([0.0, 1.0], [10.0, 20.0])), "not a Profile"),
    (dict(ramp_time=tj.Profile([0.0, 1.0], [0.1, 0.1])), "not a Profile"),
])  # fmt: skip
def test_check_maneuver_names_the_profile_and_its_range(bad, text):
    fields = dict(v0=20.0, steering_wheel_angle=0.0, brake_torque_front=700.0,
                  brake_torque_rear=450.0, ramp_time=0.15)
    fields.update(bad)
    name = next(iter(bad))
    with pytest.raises(ValueError, match=text) as err:
        tj.check_maneuver(tj.Maneuver(**fields))
    assert f"maneuver.{name}" in str(err.value)


def test_anti_lock_must_be_a_bool():
    with pytest.raises(ValueError, match="anti_lock"):
        tj.check_maneuver(tj.Maneuver(20.0, 0.0, 700.0, 450.0, anti_lock="yes"))


def test_stop_estimate_of_a_history_is_longer_and_batches():
    # a press that builds over 1 s is estimated to stop later than the full press at
    # once; a batch of values gives one estimate per scenario
    full = tj.Maneuver(20.0, 0.0, 2000.0, 2000.0)
    slow = tj.Maneuver(20.0, 0.0, tj.Profile([0.0, 1.0], [0.0, 2000.0]), 2000.0)
    assert stop_time_estimates(PARAMS, slow) > stop_time_estimates(PARAMS, full)
    batch = tj.Maneuver(20.0, 0.0, tj.Profile([0.0, 1.0], np.array([[0.0, 2000.0],
                                                                    [0.0, 500.0]])), 0.0)
    est = stop_time_estimates(PARAMS, batch)
    assert est.shape == (2,) and est[1] > est[0]


@pytest.mark.parametrize("tool", ["sensitivity", "tornado_table"])
@pytest.mark.parametrize("kind", ["profile", "anti_lock"])
def test_constant_input_tools_refuse_histories_and_abs_by_name(tool, kind):
    """Sensitivities and the tornado table take constant inputs without ABS: a Profile or
    anti_lock=True is refused before anything runs, naming the tool and what to use
    instead. (Sweeps take both: tests/test_sweep.py.)"""
    if kind == "profile":
        man = tj.Maneuver(20.0, -1.5, tj.Profile([0.0, 1.0], [700.0, 300.0]), 450.0)
    else:
        man = tj.Maneuver(20.0, -1.5, 700.0, 450.0, anti_lock=True)
    call = {
        "sensitivity": lambda: tj.sensitivity(tj.default_params(), man, wrt=("v0",),
                                              outputs=("stopping_distance",)),
        "tornado_table": lambda: tj.tornado_table(tj.default_params(), man),
    }[tool]
    with pytest.raises(ValueError, match=f"{tool} takes constant inputs without ABS.*jax.vmap"):
        call()
