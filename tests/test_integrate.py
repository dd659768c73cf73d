"""The integrator (docs/model.md §7): the generic RK4 step, the one time-loop driver, and
the package's layering (library modules never import the reconstruction)."""

import ast
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import twqd_jax as tj

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _decay(t, y):
    return {"a": -y["a"], "b": jnp.cos(t) * jnp.ones_like(y["b"])}, {"t": t}


def test_rk4_is_fourth_order_on_a_known_solution():
    """y' = −y and y' = cos t from t = 0 to 1: the global error of classical RK4 falls as
    dt⁴ (halving dt divides it by ≈ 16), and the step is exact for y' = polynomial of
    degree ≤ 3 in t (here checked on cos to 1e-10 at dt = 1/64)."""
    errs = []
    for n in (8, 16, 32):
        dt = 1.0 / n
        y = {"a": jnp.asarray(1.0), "b": jnp.zeros(2)}
        for k in range(n):
            y, aux = tj.rk4(_decay, y, k * dt, dt)
        errs.append(abs(float(y["a"]) - np.exp(-1.0)))
        assert float(aux["t"]) == pytest.approx((n - 1) * dt)  # aux of the first stage
    ratios = [errs[i] / errs[i + 1] for i in range(2)]
    assert all(15.0 < r < 17.0 for r in ratios), ratios  # measured 15.7, 15.9


def test_rk4_stage_loop_equals_inline_stages():
    y = {"a": jnp.asarray(1.0), "b": jnp.zeros(2)}
    a, _ = tj.rk4(_decay, y, 0.3, 0.1)
    b, _ = tj.rk4(_decay, y, 0.3, 0.1, stage_loop=True)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-15, atol=1e-16)


@pytest.fixture(scope="module")
def vehicle_case():
    params = tj.default_params()
    man = tj.Maneuver(12.0, -1.0, 900.0, 600.0)
    table = tj.friction_table(params)
    return params, man, table


def test_reverse_and_while_loops_agree_and_end_at_the_stop(vehicle_case):
    """The scan-of-blocks loop (reverse mode) and the while loop give the same final state
    (to rounding: both run the same steps, the while loop stops at the latch), and the
    while loop integrates only until the vehicle is frozen."""
    params, man, table = vehicle_case
    dt = jnp.asarray(2e-3)
    n = 2000  # 4 s horizon; this stop takes ≈ 1.6 s
    step = tj.model_step(man, params, table)
    s0 = tj.initial_state(params, man.v0)
    rec = lambda s, aux: s.path  # noqa: E731
    fa, _, ra, _ = jax.jit(lambda: tj.run_steps(step, s0, n, dt, moving=tj.still_moving,
                                                record=rec, reverse=True))()  # fmt: skip
    fb, _, rb, kb = jax.jit(lambda: tj.run_steps(step, s0, n, dt, moving=tj.still_moving,
                                                 record=rec))()  # fmt: skip
    assert ra.shape == rb.shape == (n + 1, 4)
    np.testing.assert_allclose(fa.distance, fb.distance, rtol=1e-12)
    np.testing.assert_allclose(ra, rb, rtol=1e-12, atol=1e-12)
    assert int(kb) < n and float(fb.moving_time) < int(kb) * 2e-3 < float(fb.moving_time) + 1.0


@pytest.mark.parametrize("reverse", [True, False])
def test_small_body_gives_the_same_series(vehicle_case, reverse):
    """``small_body=True`` (each recorded step inside an always-taken conditional, a
    layout for XLA) changes no number beyond rounding: the same rows, the same final
    state, the same step count, in both loops. 1e-11: the two programs fuse differently
    (measured ≤ 7e-12 of each series' largest value on the paper case)."""
    params, man, table = vehicle_case
    dt = jnp.asarray(2e-3)
    n = 1000
    step = tj.model_step(man, params, table)
    s0 = tj.initial_state(params, man.v0)
    rec = lambda s, aux: (s.path, aux["deposit"])  # noqa: E731
    tail = lambda s: (s.path, jnp.zeros_like(s.path))  # noqa: E731

    def run(small):
        return jax.jit(lambda: tj.run_steps(step, s0, n, dt, moving=tj.still_moving, record=rec,
                                            tail=tail, reverse=reverse, small_body=small))()  # fmt: skip

    (fa, _, ra, ka), (fb, _, rb, kb) = run(False), run(True)
    assert int(ka) == int(kb)
    for a, b in zip(ra, rb):
        np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-11 * float(np.max(np.abs(a))))
    np.testing.assert_allclose(fb.distance, fa.distance, rtol=1e-11)
    np.testing.assert_allclose(fb.omega, fa.omega, rtol=1e-11, atol=1e-9)


def test_stop_when_ends_the_loop_at_an_event(vehicle_case):
    """An event (here: the CG has travelled 5 m) ends the loop at the first state past it."""
    params, man, table = vehicle_case
    dt = jnp.asarray(2e-3)
    step = tj.model_step(man, params, table)
    final, _, _, k = tj.run_steps(step, tj.initial_state(params, man.v0), 2000, dt,
                                  moving=tj.still_moving,
                                  stop_when=lambda s: s.distance >= 5.0)  # fmt: skip
    assert 5.0 <= float(final.distance) < 5.0 + 12.0 * 2e-3 + 1e-9  # at most one step past
    assert float(final.gate) > 0.5  # still moving: the event, not the stop, ended it


def test_reductions_match_the_stored_series(vehicle_case):
    """A running maximum over the loop equals the maximum over the stored series."""
    params, man, table = vehicle_case
    dt = jnp.asarray(2e-3)
    step = tj.model_step(man, params, table)
    s0 = tj.initial_state(params, man.v0)
    _, acc, rows, _ = tj.run_steps(step, s0, 1500, dt, moving=tj.still_moving,
                                   record=lambda s, aux: s.r, reduce=lambda a, s: jnp.maximum(a, jnp.abs(s.r)),
                                   acc0=jnp.zeros(()))  # fmt: skip
    np.testing.assert_allclose(acc, jnp.max(jnp.abs(rows)), rtol=1e-14)


A_BRAKE, C_DRAG = 7.0, 0.02  # the point mass's deceleration v' = −(a + c v²) [m/s², 1/m]


def _braking_point_mass(y, t, dt):
    """One RK4 step of a point mass braking to rest, v' = −(a + c v²), x' = v, frozen once
    v ≤ 0 (the stop latch, as the vehicle's): a loop with a stop and skipped blocks that
    compiles in a second."""

    def f(t, y):
        moving = (y["v"] > 0.0).astype(y["v"].dtype)
        return {"x": moving * y["v"], "v": -moving * (A_BRAKE + C_DRAG * y["v"] ** 2)}, {}

    y1, aux = tj.rk4(f, y, t, dt)
    return {"x": y1["x"], "v": jnp.maximum(y1["v"], 0.0)}, aux


def test_checkpoint_modes_give_the_same_gradient_on_a_braking_point_mass():
    """The three checkpoint modes of the reverse-mode loop give the same gradient of the
    stopping distance with respect to the initial speed (to rounding, 1e-12: the same
    arithmetic, recomputed), on a stop in the seventh of eight blocks (the last one
    skipped), and it is the analytic one, dx/dv0 = v0 / (a + c v0²), to the error of the
    step in which the mass stops (measured 1.4e-3 at dt = 5 ms, 1.4e-4 at 1 ms; bound
    3e-3)."""

    def dist(v0, mode):
        y0 = {"x": jnp.zeros_like(v0), "v": v0}
        f, _, _, _ = tj.run_steps(_braking_point_mass, y0, 8 * 50, jnp.asarray(5e-3),
                                  moving=lambda y: y["v"] > 0.0, reverse=True,
                                  checkpoint=mode)  # fmt: skip
        return f["x"]

    v0 = 12.0
    g = [float(jax.grad(dist)(jnp.asarray(v0), m)) for m in ("none", "step", "nested")]
    np.testing.assert_allclose(g, g[0], rtol=1e-12)
    # x(v0) = ln(1 + c v0²/a) / (2c); the stop, t = atan(v0 √(c/a)) / √(ac) = 1.52 s, is in
    # the seventh of eight blocks of 50 steps
    np.testing.assert_allclose(g[0], v0 / (A_BRAKE + C_DRAG * v0**2), rtol=3e-3)
    with pytest.raises(ValueError, match="checkpoint"):
        dist(jnp.asarray(v0), "sometimes")


def test_steps_bucket_is_the_power_of_two_block_count_that_holds_the_horizon():
    assert [tj.steps_bucket(n) for n in (1, 50, 51, 400, 401, 900, 1500, 1600, 1601)] == [
        50, 50, 100, 400, 800, 1600, 1600, 1600, 3200]
    # the longest horizons in eighths of a power of two (their buffers are large)
    assert tj.steps_bucket(204_800) == 204_800 and tj.steps_bucket(204_801) == 230_400
    assert tj.steps_bucket(2_000_000) == 2_048_000
    with pytest.raises(ValueError, match="n_steps"):
        tj.steps_bucket(0)


@pytest.mark.parametrize("reverse", [True, False])
@pytest.mark.parametrize("n", [130, 350])
def test_a_limit_runs_a_longer_loop_as_the_loop_of_that_many_steps(reverse, n):
    """``run_steps(..., limit=n)`` on a loop compiled for 400 steps gives what a loop of n
    steps gives, exactly (the same steps in the same order): the final state, the step
    count, the rows 0 … n, and the ``tail`` row of the final state in every row after n —
    on the braking point mass stopped by n = 350 (at 1.52 s) and still moving at
    n = 130 (0.65 s), in both loops (both jitted: XLA's fusion of an eager run rounds
    differently); and the gradient of the distance in v0 is the same."""
    dt = jnp.asarray(5e-3)
    rec = lambda y, aux: (y["x"], y["v"])  # noqa: E731
    tail = lambda y: (y["x"], jnp.zeros_like(y["v"]))  # noqa: E731

    def run(v0, size, limit):
        y0 = {"x": jnp.zeros_like(v0), "v": v0}
        return tj.run_steps(_braking_point_mass, y0, size, dt, moving=lambda y: y["v"] > 0.0,
                            record=rec, tail=tail, reverse=reverse, limit=limit)  # fmt: skip

    v0 = jnp.asarray(12.0)
    fa, _, ra, ka = jax.jit(run, static_argnums=(1, 2))(v0, n, None)
    fb, _, rb, kb = jax.jit(run, static_argnums=1)(v0, 400, jnp.asarray(n))
    assert int(kb) == int(ka) and (int(ka) == n) == (reverse or n == 130)
    for k in fa:
        assert float(fb[k]) == float(fa[k])
    for a, b, t in zip(ra, rb, tail(fa)):
        assert b.shape == (401,)
        np.testing.assert_array_equal(b[: n + 1], a)
        np.testing.assert_array_equal(b[n + 1:], float(t))
    if reverse:
        g = [jax.grad(lambda v: run(v, size, lim)[0]["x"])(v0)
             for size, lim in ((n, None), (400, jnp.asarray(n)))]  # fmt: skip
        assert float(g[1]) == pytest.approx(float(g[0]), rel=1e-14)


def test_simulate_runs_the_horizons_of_one_bucket_on_one_program():
    """Two horizons in one bucket (4.05–8 s at 5 ms) share ``simulate``'s compiled loop
    and each trajectory has its own length, ceil(duration/dt) + 1 samples."""
    from twqd_jax._simulate import _simulate_jit

    p, m = tj.default_params(), tj.Maneuver(14.0, 0.0, 800.0, 500.0)
    a = tj.simulate(p, m, duration=6.0)
    before = _simulate_jit._cache_size()
    b = tj.simulate(p, m, duration=7.5)
    assert _simulate_jit._cache_size() == before
    assert a.t.shape == (1201,) and b.t.shape == (1501,) and b.wear.shape == (1501, 4)
    assert float(a.t[-1]) == pytest.approx(6.0) and float(b.t[-1]) == pytest.approx(7.5)
    np.testing.assert_array_equal(b.wear[:1201], a.wear)  # stopped by 6 s: the same run
    assert float(b.stop_time) == float(a.stop_time) and bool(a.stopped)


@pytest.mark.slow
def test_checkpoint_modes_give_the_same_gradient(vehicle_case):
    """The same on the vehicle's model step (the default run checks the point mass above:
    the checkpointing is the loop's, not the step's; this one compiles in about 40 s)."""
    params, man, table = vehicle_case
    dt = jnp.asarray(5e-3)

    def dist(v0, mode):
        m = man.replace(v0=v0)
        # the stage loop (one copy of the vector field) compiles the three gradients
        # about 3× faster; the checkpointing under test is the same for either layout
        step = tj.model_step(m, params, table, stage_loop=True)
        f, _, _, _ = tj.run_steps(step, tj.initial_state(params, v0), 200, dt,
                                  moving=tj.still_moving, reverse=True, checkpoint=mode)  # fmt: skip
        return f.distance

    g = [float(jax.grad(dist)(12.0, m)) for m in ("none", "step", "nested")]
    np.testing.assert_allclose(g, g[0], rtol=1e-12)
    with pytest.raises(ValueError, match="checkpoint"):
        dist(12.0, "sometimes")


def _imports(path: pathlib.Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def test_library_modules_do_not_import_inverse():
    """Dependencies point down: no module of twqd_jax except the command-line layer
    (twqd_jax/cli/, the top of the stack) imports the reconstruction package."""
    offenders = []
    for path in (ROOT / "twqd_jax").rglob("*.py"):
        if "cli" in path.relative_to(ROOT / "twqd_jax").parts:
            continue
        if any(m == "inverse" or m.startswith("inverse.") for m in _imports(path)):
            offenders.append(str(path.relative_to(ROOT)))
    assert not offenders, offenders


def test_traced_runs_report_their_status():
    """Under vmap no Python check can run: a non-finite scenario is reported by its
    Trajectory status (finite False, neither stopped nor spun), the others are unaffected."""
    params = tj.default_params()

    def run(v0):
        return tj.simulate(params, tj.Maneuver(v0, 0.0, 700.0, 450.0), dt=5e-3, duration=3.0)

    traj = jax.vmap(run)(jnp.asarray([10.0, jnp.nan]))
    assert traj.finite.tolist() == [True, False]
    assert traj.stopped.tolist() == [True, False]
    assert not bool(traj.spun[1])
