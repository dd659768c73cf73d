"""Sweeps: vmap equals a loop of simulate, chunking, sharding and the work queue's
segments and refills change nothing, NaN flagged.

Short cases (dt = 2 ms, 4 s horizon) keep the default run fast. The fixture ``case``
(8–11 m/s) stops well inside the horizon; ``mix`` mixes very different stop times, a NaN
scenario and scenarios that do not stop within the horizon, run through 4 slots (the
fixture's shape, so one compiled segment function serves every test).
"""

import os
import subprocess
import sys
import textwrap
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import twqd_jax as tj
from twqd_jax import SUMMARY_FIELDS, _sweep, grid, random_design, sweep, with_leaves

DT = 2e-3
DURATION = 4.0
# Same arithmetic in a different vectorisation: XLA may reorder a few float64 sums, so
# agreement is to rounding (relative 1e-9), far below any physical difference.
RTOL = 1e-9


@pytest.fixture(scope="module")
def case():
    params = tj.default_params()
    man = grid(v0=[8.0, 11.0], steering_wheel_angle=[-1.0, -2.0])
    # scenario 2 gets a NaN friction scale: it must be flagged and must not spoil the others
    mu_scale = np.array([1.0, 1.0, np.nan, 1.0])
    batched = with_leaves(params, {"road.mu_scale": mu_scale})
    res = sweep(batched, man, dt=DT, duration=DURATION)
    return params, man, res


def _one(man, i):
    return tj.Maneuver(
        **{
            f: float(getattr(man, f)[i])
            for f in (
                "v0",
                "steering_wheel_angle",
                "brake_torque_front",
                "brake_torque_rear",
                "ramp_time",
            )
        }
    )


def _check_against_simulate(params, man, res, i, leaves=None):
    """Scenario ``i`` of a sweep equals ``summarize(simulate(...))`` of it to rounding
    (``leaves``: the scenario's parameter leaves by path)."""
    p = with_leaves(params, leaves or {"road.mu_scale": 1.0})
    traj = tj.simulate(p, _one(man, i), dt=DT, duration=DURATION)
    s = tj.summarize(traj)
    wear = np.array([s["wheels"][w]["total_wear_mg"] for w in tj.WHEELS]) * 1e-6
    np.testing.assert_allclose(res.summary.total_wear[i], wear, rtol=RTOL)
    mdiff = np.array([s["differences"][d]["max_abs_mg"] for d in tj.DIFFERENCES]) * 1e-6
    np.testing.assert_allclose(res.summary.max_abs_difference[i], mdiff, rtol=RTOL)
    np.testing.assert_allclose(res.summary.stop_time[i], s["stop_time_s"], rtol=RTOL)
    np.testing.assert_allclose(
        res.summary.stopping_distance[i], s["stopping_distance_m"], rtol=RTOL
    )
    np.testing.assert_allclose(
        res.summary.peak_yaw_rate[i], s["peak_yaw_rate_rad_s"], rtol=RTOL
    )
    np.testing.assert_allclose(
        res.summary.max_sideslip[i], s["max_sideslip_rad"], rtol=1e-7, atol=1e-12
    )
    assert bool(res.summary.spun[i]) == s["spun"]
    assert bool(res.summary.stopped[i]) == s["stopped"]
    assert res.summary.finite[i]


def test_sweep_equals_loop_of_simulate(case):
    params, man, res = case
    for i in (0, 1, 3):
        _check_against_simulate(params, man, res, i)


def test_a_longer_horizon_reuses_the_compiled_segment_and_changes_nothing_that_stopped(
        case, monkeypatch):  # fmt: skip
    """The horizon is a traced input of the work queue's segment: a sweep of the same
    scenarios to 6 s after one to 4 s runs on the same compiled program (the jitted
    segment's cache does not grow), and the scenarios that stopped within 4 s give the
    same summary to the last bit (the same steps)."""
    params, man, res = case
    batched = with_leaves(params, {"road.mu_scale": np.array([1.0, 1.0, np.nan, 1.0])})
    got, orig = [], _sweep._segment_fn
    monkeypatch.setattr(_sweep, "_segment_fn", lambda *a, **k: got.append(orig(*a, **k)) or got[-1])
    again = sweep(batched, man, dt=DT, duration=DURATION)
    size = got[0]._cache_size()
    longer = sweep(batched, man, dt=DT, duration=6.0)
    assert got[1] is got[0] and got[0]._cache_size() == size
    for i in (0, 1, 3):
        assert bool(res.summary.stopped[i])
        for f in ("total_wear", "stop_time", "stopping_distance", "max_sideslip"):
            np.testing.assert_array_equal(getattr(longer.summary, f)[i],
                                          getattr(again.summary, f)[i])  # fmt: skip


# --- the work queue: segments and refills ------------------------------------------------
MIX_V0 = [5.0, 25.0, 8.0, 22.0, 12.0, 6.0, 24.0, 16.0, 7.0, 20.0]
MIX_MU = [1.0, 0.3, 1.0, 1.0, np.nan, 1.0, 0.35, 0.6, 0.3, 1.0]
MIX_STEER = [-1.0, -0.5, 2.0, -2.0, -1.0, 0.5, 0.0, -1.5, 1.0, 1.5]


def _mix_sweep(monkeypatch, segment_steps, shortest_first=False):
    monkeypatch.setattr(_sweep, "SEGMENT_STEPS", segment_steps)
    if shortest_first:  # start order reversed: long runs start late, mid-segment horizons
        estimates = _sweep.stop_time_estimates
        monkeypatch.setattr(_sweep, "stop_time_estimates", lambda p, m: -estimates(p, m))
    man = tj.Maneuver(
        v0=np.array(MIX_V0), steering_wheel_angle=np.array(MIX_STEER),
        brake_torque_front=np.full(10, 700.0), brake_torque_rear=np.full(10, 450.0),
        ramp_time=np.full(10, 0.15),
    )  # fmt: skip
    p = with_leaves(tj.default_params(), {"road.mu_scale": MIX_MU})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # some scenarios do not stop within 4 s, on purpose
        return man, sweep(p, man, dt=DT, duration=DURATION, batch_size=4)


@pytest.fixture(scope="module")
def mix():
    """Stops from ≈ 1 s to beyond the 4 s horizon, a NaN scenario; 4 slots, so slots are
    refilled; segments of 30, 7 and 2000 (= the horizon: a wave runs to its last stop,
    the behaviour before the work queue) steps, and 30 with the shortest started first
    (scenarios then reach the horizon while others still move: segments are cut there)."""
    runs = {}
    for key in (30, 7, 2000, "shortest first"):
        reverse = key == "shortest first"
        with pytest.MonkeyPatch.context() as mp:
            runs[key] = _mix_sweep(mp, 30 if reverse else key, shortest_first=reverse)
    return runs


@pytest.mark.parametrize("key", [30, "shortest first"])
def test_queue_equals_loop_of_simulate(mix, key):
    man, res = mix[key]
    s = res.summary
    assert list(s.finite) == [bool(np.isfinite(m)) for m in MIX_MU]
    assert not s.stopped.all() and s.stopped[np.isfinite(MIX_MU)].any()  # both kinds
    stops = s.stop_time[s.stopped]
    assert stops.max() > 3 * stops.min()  # very different stop times (and some beyond 4 s)
    params = tj.default_params()
    for i in range(len(MIX_V0)):
        if np.isfinite(MIX_MU[i]):
            _check_against_simulate(params, man, res, i, {"road.mu_scale": MIX_MU[i]})
    assert not s.spun[4] and not s.stopped[4] and np.isnan(s.total_wear[4]).all()


def test_queue_with_per_scenario_friction_tables():
    """Batched road roughness: one friction table per scenario (built before the queue
    starts), carried into its slot with the scenario; 2 slots for 3 scenarios."""
    params = tj.default_params()
    h = float(params.road.h_rms) * np.array([0.6, 1.4, 1.0])
    man = tj.Maneuver(
        v0=np.array([9.0, 11.0, 8.0]), steering_wheel_angle=np.array([-1.0, 1.5, -2.0]),
        brake_torque_front=np.full(3, 700.0), brake_torque_rear=np.full(3, 450.0),
        ramp_time=np.full(3, 0.15),
    )  # fmt: skip
    res = sweep(with_leaves(params, {"road.h_rms": h}), man, dt=DT, duration=DURATION,
                batch_size=2)  # fmt: skip
    np.testing.assert_array_equal(res.inputs["road.h_rms"], h)
    for i in range(3):
        _check_against_simulate(params, man, res, i, {"road.h_rms": h[i]})


def test_segments_change_nothing_and_reductions_carry_exactly(mix):
    """Scenarios still moving at the horizon take exactly the same steps whatever the
    segmentation, so their summaries — running maxima included — are bitwise equal;
    stopped ones differ only by the frozen steps a shared trip count adds (rounding)."""
    base = mix[2000][1].summary
    moving = ~base.stopped & base.finite
    assert moving.sum() >= 2
    for k in (30, 7, "shortest first"):
        other = mix[k][1].summary
        for f in SUMMARY_FIELDS:
            a, b = np.asarray(getattr(base, f)), np.asarray(getattr(other, f))
            np.testing.assert_array_equal(a[moving], b[moving], err_msg=f"{f}, segments of {k}")
            np.testing.assert_allclose(b, a, rtol=RTOL, atol=1e-300, equal_nan=True, err_msg=f)


def test_segment_plan_refills_only_where_stops_differ(monkeypatch):
    """The host's plan of the queue (expected steps per scenario, in start order): with
    long and short runs in one wave, refilling between segments costs less than waves
    run to their last stop, and that is chosen; with equal runs the plain waves win."""
    monkeypatch.setattr(_sweep, "SEGMENT_STEPS", None)
    plan = _sweep.plan_segments
    over = _sweep.SEGMENT_OVERHEAD_STEPS
    mixed = np.r_[np.full(4, 1000), np.full(28, 100)]  # 8 slots on 2 devices
    waves = plan(mixed, 8, 2, 1200, 1200)
    assert waves == 1000 + 3 * 100 + 4 * over  # 4 waves, each to its last stop
    assert plan(mixed, 8, 2, 1200, 50) < waves
    assert _sweep._segment_steps(mixed, 8, 2, 1200) in _sweep.SEGMENT_CHOICES
    equal = np.full(32, 500)
    assert plan(equal, 8, 2, 600, 600) == 4 * (500 + over)
    assert _sweep._segment_steps(equal, 8, 2, 600) == 600
    assert _sweep._segment_steps(mixed[:8], 8, 2, 1200) == 1200  # one wave: no segments
    # a scenario expected beyond the horizon is cut there
    assert plan(np.array([5000, 10]), 2, 1, 1200, 1200) == 1200 + over


def test_distributed_single_process_is_the_whole_design(case):
    params, man, res = case
    batched = with_leaves(params, {"road.mu_scale": [1.0, 1.0, np.nan, 1.0]})
    one = sweep(batched, man, dt=DT, duration=DURATION, distributed=True)
    assert one.indices is None and one.process_count == 1 and one.design_id == res.design_id
    for f in SUMMARY_FIELDS:
        np.testing.assert_array_equal(getattr(one.summary, f), getattr(res.summary, f))


def test_progress_lines(case, capsys):
    params, man, _ = case
    batched = with_leaves(params, {"road.mu_scale": [1.0, 1.0, np.nan, 1.0]})
    sweep(batched, man, dt=DT, duration=DURATION, progress=True)
    err = capsys.readouterr().err
    assert "4/4 scenarios done" in err and "per s" in err


@pytest.mark.parametrize("bad", [0, -3, 2.5])
def test_batch_size_range(case, bad):
    params, man, _ = case
    with pytest.raises(ValueError, match="batch_size"):
        sweep(params, man, dt=DT, duration=DURATION, batch_size=bad)


def test_nan_scenario_is_flagged_not_poisoning(case):
    _, _, res = case
    assert list(res.summary.finite) == [True, True, False, True]
    assert not res.summary.spun[2] and not res.summary.stopped[2]
    others = res.summary.total_wear[[0, 1, 3]]
    assert np.all(np.isfinite(others)) and np.all(others > 0)
    d = res.describe()
    assert d["n_nonfinite"] == 1
    assert np.isfinite(d["total_wear_FL"]["mean"])
    assert d["total_wear_FL"]["max"] == pytest.approx(float(np.max(others[:, 0])))
    assert "road.mu_scale" in res.inputs


def test_chunked_full_series_equals_unchunked_summary(case, tmp_path):
    """Two checks in one compile: chunks of 3 (the last padded) and the full-series path
    give the summaries of the single-chunk summary-only integrator; the series survive a
    part file (SweepResult.save / load)."""
    params, man, res = case
    batched = with_leaves(params, {"road.mu_scale": [1.0, 1.0, np.nan, 1.0]})
    full = sweep(batched, man, dt=DT, duration=DURATION, batch_size=3, full_series=True)
    n_t = int(round(DURATION / DT)) + 1
    assert full.series.wear.shape == (4, n_t, 4)
    np.testing.assert_allclose(
        full.series.wear[:, -1], res.summary.total_wear, rtol=RTOL, equal_nan=True
    )
    for f in SUMMARY_FIELDS:
        np.testing.assert_allclose(
            getattr(full.summary, f), getattr(res.summary, f), rtol=RTOL, equal_nan=True, err_msg=f
        )
    full.save(tmp_path)
    back = tj.SweepResult.load(tmp_path)
    for a, b in zip(jax.tree_util.tree_leaves(back.series), jax.tree_util.tree_leaves(full.series)):
        np.testing.assert_array_equal(a, b)
    assert type(back.series) is type(full.series)


def test_csv_and_outputs(case, tmp_path):
    _, _, res = case
    path = tmp_path / "s.csv"
    res.to_csv(path)
    lines = path.read_text().splitlines()
    assert len(lines) == 5
    head = lines[0].split(",")
    assert "v0" in head and "total_wear_FL_mg" in head and "finite" in head
    assert "stopping_distance_m" in head and "road.mu_scale" in head
    row = dict(zip(head, lines[1].split(",")))
    assert float(row["total_wear_FL_mg"]) == pytest.approx(res.summary.total_wear[0, 0] * 1e6)


def test_outputs_subset(case):
    params, man, _ = case
    with pytest.raises(ValueError, match="outputs"):
        sweep(params, man, outputs=("wear",))


def test_grid_cartesian_and_base():
    m = grid(v0=[15.0, 20.0, 25.0], brake_torque_front=[600.0, 700.0])
    assert m.v0.shape == (6,)
    np.testing.assert_array_equal(m.v0, [15, 15, 20, 20, 25, 25])
    np.testing.assert_array_equal(m.brake_torque_front, [600, 700] * 3)
    assert np.all(m.steering_wheel_angle == -1.5) and np.all(m.brake_torque_rear == 450.0)
    with pytest.raises(ValueError, match="Maneuver field"):
        grid(speed=[1.0])
    p, m2 = grid(params=tj.default_params(), v0=[10.0, 12.0], **{"road.mu_scale": [0.8, 1.0]})
    np.testing.assert_array_equal(np.asarray(p.road.mu_scale), [0.8, 1.0, 0.8, 1.0])
    assert m2.v0.shape == (4,)


def test_random_design_uniform_and_lhs():
    b = {"v0": (10.0, 30.0), "brake_torque_front": (400.0, 1000.0)}
    a = random_design(b, 50, "lhs", seed=3)
    a2 = random_design(b, 50, "lhs", seed=3)
    np.testing.assert_array_equal(a.v0, a2.v0)
    # Latin hypercube: exactly one point in each of the 50 strata of every axis
    strata = np.floor((np.asarray(a.v0) - 10.0) / 20.0 * 50).astype(int)
    assert sorted(strata) == list(range(50))
    u = random_design(b, 200, "uniform", seed=0)
    assert np.all((u.v0 >= 10) & (u.v0 <= 30))
    with pytest.raises(ValueError, match="method"):
        random_design(b, 5, "sobol")
    with pytest.raises(ValueError, match="bounds"):
        random_design({"v0": (3.0, 1.0)}, 5)


def test_inconsistent_batch_sizes_rejected():
    params = with_leaves(tj.default_params(), {"road.mu_scale": jnp.ones(3)})
    with pytest.raises(ValueError, match="same"):
        sweep(params, grid(v0=[8.0, 9.0]), dt=DT, duration=1.0)


_SHARD_SCRIPT = textwrap.dedent(
    """
    import json
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import twqd_jax as tj
    from twqd_jax import with_leaves
    assert len(jax.devices()) == 2, jax.devices()
    assert tj.arranged_cpu_devices() is None  # the user's XLA_FLAGS count wins
    m = tj.grid(v0=[8.0, 11.0], steering_wheel_angle=[-1.0, -2.0])
    p = with_leaves(tj.default_params(), {"road.mu_scale": [1.0, 1.0, np.nan, 1.0]})
    a = tj.sweep(p, m, dt=%r, duration=%r, batch_size=2)  # 1 slot per device, refilled
    b = tj.sweep(p, m, dt=%r, duration=%r, batch_size=3, shard=False)  # 3 slots, 1 device
    assert (a.n_devices, b.n_devices) == (2, 1)
    print(json.dumps([{f: np.asarray(getattr(r.summary, f), float).tolist()
                       for f in r.summary.__dataclass_fields__} for r in (a, b)]))
    """
    % (DT, DURATION, DT, DURATION)
)


def test_sharded_equals_single_device(case):
    """The same batch sharded over two forced CPU devices and unsharded on one (in a
    subprocess, since the device count is fixed at start-up; the slots refilled) equals
    the fixture (sharded over the devices ``import twqd_jax`` arranged here)."""
    import json

    _, _, res = case
    env = dict(
        os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu"
    )
    out = subprocess.run(
        [sys.executable, "-c", _SHARD_SCRIPT], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    for run in json.loads(out.stdout.strip().splitlines()[-1]):
        for f in SUMMARY_FIELDS:
            np.testing.assert_allclose(
                np.asarray(run[f]),
                np.asarray(getattr(res.summary, f), float),
                rtol=RTOL,
                equal_nan=True,
                err_msg=f,
            )


# ---------------------------------------------------------------------------------------
# research formats: pandas, xarray, Parquet (the optional extra twqd-jax[research])
# ---------------------------------------------------------------------------------------
def _grid_only(res):
    """The fixture's result without its per-scenario friction column: a 2 × 2 grid."""
    import dataclasses

    return dataclasses.replace(res, inputs={k: v for k, v in res.inputs.items()
                                            if k != "road.mu_scale"})  # fmt: skip


def test_to_xarray_of_a_grid_has_the_grid_dimensions(case):
    pytest.importorskip("xarray")
    params, man, res = case
    g = _grid_only(res)
    assert list(g.grid_axes()) == ["v0", "steering_wheel_angle"]
    ds = g.to_xarray()
    assert dict(ds.sizes) == {"v0": 2, "steering_wheel_angle": 2}
    assert ds["v0"].values.tolist() == [8.0, 11.0]
    assert ds["steering_wheel_angle"].values.tolist() == [-1.0, -2.0]
    # the grid's first axis varies slowest: scenario 1 is (v0 = 8, steer = -2)
    dist = np.asarray(res.summary.stopping_distance)
    assert ds["stopping_distance_m"].sel(v0=8.0, steering_wheel_angle=-2.0).item() == dist[1]
    assert ds["stopping_distance_m"].attrs["units"] == "m"
    assert ds["total_wear_FL_mg"].attrs["units"] == "mg"
    assert ds["brake_torque_front"].ndim == 0  # not varied: a scalar coordinate
    assert ds.attrs["twqd_version"] == tj.__version__


def test_to_xarray_of_other_designs_has_a_scenario_dimension(case):
    pytest.importorskip("xarray")
    _, _, res = case  # the friction column breaks the grid: one row per scenario
    assert res.grid_axes() == {}
    ds = res.to_xarray()
    assert dict(ds.sizes) == {"scenario": 4}
    assert np.isnan(ds["road.mu_scale"].values[2]) and not bool(ds["finite"].values[2])


def test_to_pandas_matches_the_csv_table(case):
    pytest.importorskip("pandas")
    _, _, res = case
    df = res.to_pandas()
    table = res.table()
    assert list(df.columns) == list(table)
    np.testing.assert_array_equal(df["stop_time_s"].to_numpy(), table["stop_time_s"])
    assert df["finite"].dtype == bool and df.attrs["n_scenarios"] == 4


def test_parquet_round_trip_keeps_numbers_and_metadata(case, tmp_path):
    pytest.importorskip("pyarrow")
    params, _, res = case
    g = _grid_only(res)
    path = g.to_parquet(tmp_path / "r.parquet", params=params)
    df = tj.read_sweep_parquet(path)
    table = g.table()
    for k, v in table.items():  # bit for bit, NaN scenario included
        np.testing.assert_array_equal(df[k].to_numpy().astype(float), np.asarray(v, float))
    meta = df.attrs
    assert meta["twqd_version"] == tj.__version__
    assert meta["dt_s"] == DT and meta["duration_s"] == DURATION
    assert meta["design"] == {"kind": "grid",
                              "axes": {"v0": [8.0, 11.0], "steering_wheel_angle": [-1.0, -2.0]}}
    assert meta["design_id"] == res.design_id
    assert meta["units"]["stopping_distance_m"] == "m" and meta["units"]["v0"] == "m/s"
    mass = meta["params"]["vehicle"]["m"]["value"]  # the parameter file's "1500.0 kg"
    assert tj.parse_quantity(mass, "mass") == float(params.vehicle.m)


def test_research_formats_name_the_extra_when_missing(case, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pandas(name, *a, **k):
        if name.split(".")[0] == "pandas":
            raise ImportError("no pandas")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    monkeypatch.delitem(sys.modules, "pandas", raising=False)
    with pytest.raises(ImportError, match=r"twqd-jax\[research\]"):
        case[2].to_pandas()


# ---------------------------------------------------------------------------------------
# input histories (tj.Profile) and anti_lock in sweeps
# ---------------------------------------------------------------------------------------
# The sweep's work queue and vmap(simulate) run the same step on the same inputs; they
# differ in the loop (while-loop segments against blocks of a scan) and in XLA's fusion,
# which may reorder a few float64 sums: agreement to rounding (measured ≤ 2e-13 relative
# on these cases), checked at RTOL.
def _vmapped_simulate(params, man):
    sim = jax.vmap(lambda m: tj.simulate(params, m, dt=DT, duration=DURATION))
    return sim(man)


# With ABS the modulator's switching amplifies those roundings: measured 1.3e-9 relative
# on the wear of this ABS case once the vector field read packed constants (the two
# programs fuse them differently), 5e-17 kg absolute; checked at ABS_RTOL.
ABS_RTOL = 1e-8


def _compare_with_trajectories(res, traj, rtol=RTOL):
    s = res.summary
    np.testing.assert_allclose(s.stopping_distance, traj.stopping_distance, rtol=rtol)
    np.testing.assert_allclose(s.stop_time, traj.stop_time, rtol=rtol)
    np.testing.assert_allclose(s.total_wear, traj.wear[:, -1], rtol=rtol)
    assert s.finite.all() and s.stopped.all()
    np.testing.assert_array_equal(s.stopped, traj.stopped)


def test_sweep_of_a_profile_batch_equals_vmap_of_simulate():
    """One brake history per scenario (values and times (N, k)), a steering history
    shared by all (k,), 2 slots for 3 scenarios (a slot refilled): each scenario as
    vmap(simulate) of the same Profiles; the table gives the level and every knot."""
    params = tj.default_params()
    times = np.array([[0.0, 0.2, 1.0, 1.5], [0.0, 0.4, 0.8, 2.0], [0.0, 0.1, 0.6, 1.2]])
    values = np.array([[0.0, 900.0, 900.0, 500.0], [0.0, 1400.0, 700.0, 700.0],
                       [200.0, 600.0, 1100.0, 1100.0]])  # fmt: skip
    steer = tj.Profile([0.0, 0.5, 1.0], [0.0, -1.5, -0.5])
    man = tj.Maneuver(np.array([9.0, 11.0, 10.0]), steer, tj.Profile(times, values), 450.0,
                      ramp_time=0.0)  # fmt: skip
    res = sweep(params, man, dt=DT, duration=DURATION, batch_size=2)
    batched = man.replace(steering_wheel_angle=tj.Profile(np.tile(steer.times, (3, 1)),
                                                          np.tile(steer.values, (3, 1))),
                          brake_torque_rear=np.full(3, 450.0), ramp_time=np.zeros(3))  # fmt: skip
    _compare_with_trajectories(res, _vmapped_simulate(params, batched))
    cols = res.inputs
    np.testing.assert_array_equal(cols["brake_torque_front"], [900.0, 1400.0, 1100.0])
    np.testing.assert_array_equal(cols["steering_wheel_angle"], [-1.5] * 3)  # signed level
    for j in range(4):
        np.testing.assert_array_equal(cols[f"brake_torque_front[{j}]"], values[:, j])
        np.testing.assert_array_equal(cols[f"brake_torque_front.times[{j}]"], times[:, j])
    units = res.column_units()
    assert units["brake_torque_front[2]"] == "N m" and units["brake_torque_front.times[2]"] == "s"
    assert units["steering_wheel_angle[1]"] == "rad" and "anti_lock" not in cols


def test_sweep_with_anti_lock_equals_simulate_with_abs(tmp_path):
    """A grid over v0 and the level of a shared brake history with ABS: the design scales
    the history (its largest value becomes the number), every scenario of the work queue
    equals vmap(simulate) with ABS; ABS series survive a part file; the grid stays a grid."""
    import dataclasses

    params = tj.default_params()
    press = tj.Profile([0.0, 0.3, 1.0, 1.5], [0.0, 3000.0, 3000.0, 1500.0])
    base = tj.Maneuver(12.0, 0.0, press, press, ramp_time=0.0, anti_lock=True)
    man = grid(base=base, v0=[10.0, 13.0], brake_torque_front=[1500.0, 3000.0])
    assert man.anti_lock and man.brake_torque_rear.values.shape == (4,)  # not varied: shared
    np.testing.assert_array_equal(man.brake_torque_rear.values, press.values)
    np.testing.assert_array_equal(man.brake_torque_front.values[:2],
                                  [[0.0, 1500.0, 1500.0, 750.0], [0.0, 3000.0, 3000.0, 1500.0]])
    res = sweep(params, man, dt=DT, duration=DURATION, batch_size=2)  # slots refilled
    tile = lambda x: np.tile(x, (4, 1))  # noqa: E731  (vmap maps every leaf)
    sim = man.replace(brake_torque_front=tj.Profile(tile(press.times),
                                                    man.brake_torque_front.values),
                      brake_torque_rear=tj.Profile(tile(press.times), tile(press.values)),
                      steering_wheel_angle=np.zeros(4), ramp_time=np.zeros(4))  # fmt: skip
    traj = _vmapped_simulate(params, sim)
    _compare_with_trajectories(res, traj, rtol=ABS_RTOL)
    # the case exercises the controller: the applied torque falls well below the demand
    assert np.min(traj.brake_torque[1, 100:300, 0]) < 0.8 * 3000.0
    assert res.anti_lock and res.inputs["anti_lock"].all()
    np.testing.assert_array_equal(res.inputs["brake_torque_front"], [1500.0, 3000.0] * 2)
    assert list(res.grid_axes()) == ["v0", "brake_torque_front"]
    np.testing.assert_array_equal(res.grid_axes()["brake_torque_front"], [1500.0, 3000.0])
    # a part file with ABS series (the state's anti-lock leaf) reads back
    with_series = dataclasses.replace(res, series=jax.tree_util.tree_map(np.asarray, traj))
    with_series.save(tmp_path)
    back = tj.SweepResult.load(tmp_path)
    assert back.anti_lock and back.design_id == res.design_id
    assert back.series.final.abs_release.shape == (4, 4)
    for a, b in zip(jax.tree_util.tree_leaves(back.series),
                    jax.tree_util.tree_leaves(with_series.series)):  # fmt: skip
        np.testing.assert_array_equal(a, b)
    if _has("xarray"):
        ds = res.to_xarray()
        assert dict(ds.sizes) == {"v0": 2, "brake_torque_front": 2}
        assert ds["brake_torque_front[3]"].dims == ("v0", "brake_torque_front")
        assert ds["brake_torque_front[3]"].sel(v0=13.0, brake_torque_front=1500.0).item() == 750.0


def _has(module):
    import importlib.util

    return importlib.util.find_spec(module) is not None


def test_profile_sweep_refusals_name_the_argument():
    """What a design or a sweep cannot read is refused before anything runs, naming the
    argument and what is allowed; sensitivities still take constants only."""
    params = tj.default_params()
    zero = tj.Profile([0.0, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match=r"base\.brake_torque_front is 0 at every knot"):
        grid(base=tj.Maneuver(10.0, 0.0, zero, 450.0), brake_torque_front=[500.0, 900.0])
    two = tj.Profile([0.0, 1.0], [[0.0, 900.0], [0.0, 500.0]])
    with pytest.raises(ValueError, match=r"base\.brake_torque_rear: a design shares or scales "
                                         r"one Profile .*\(k,\)"):  # fmt: skip
        grid(base=tj.Maneuver(10.0, 0.0, 700.0, two), v0=[9.0, 10.0])
    cube = tj.Profile([0.0, 1.0], np.full((2, 1, 2), 500.0))
    with pytest.raises(ValueError, match=r"maneuvers\.brake_torque_front\.values must be \(k,\)"
                                         r".*or \(N, k\)"):  # fmt: skip
        sweep(params, tj.Maneuver(10.0, 0.0, cube, 450.0), dt=DT, duration=1.0)
    with pytest.raises(ValueError, match="same length"):
        sweep(params, tj.Maneuver(np.array([9.0, 10.0, 11.0]), 0.0, two, 450.0), dt=DT,
              duration=1.0)  # fmt: skip
    with pytest.raises(ValueError, match=r"maneuver\.brake_torque_rear\.values must be in"):
        sweep(params, tj.Maneuver(10.0, 0.0, 700.0, tj.Profile([0.0, 1.0], [0.0, -5.0])),
              dt=DT, duration=1.0)  # fmt: skip
    with pytest.raises(ValueError, match="sensitivity takes constant inputs without ABS"):
        tj.sensitivity(params, tj.Maneuver(20.0, 0.0, 700.0, 450.0, anti_lock=True),
                       wrt=("v0",), outputs=("stopping_distance",))  # fmt: skip
