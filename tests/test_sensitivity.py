"""Forward-mode sensitivities agree with central finite differences through the whole run."""

import numpy as np
import pytest

import twqd_jax as tj
from twqd_jax._units import KG_TO_MG

DT = 2e-3
DURATION = 4.0
WRT = ("v0", "brake_torque_front", "road.mu_scale", "rubber.wear_b")
OUTPUTS = (
    "total_wear_FL",
    "total_wear_RR",
    "max_abs_right_side",
    "stop_time",
    "stopping_distance",
    "peak_yaw_rate",
)


@pytest.fixture(scope="module")
def point():
    return tj.default_params(), tj.Maneuver(10.0, -1.0, 700.0, 450.0)


@pytest.fixture(scope="module")
def table(point):
    params, man = point
    return tj.sensitivity(params, man, wrt=WRT, outputs=OUTPUTS, dt=DT, duration=DURATION)


def _outputs_by_simulate(params, man):
    """The outputs from simulate + summarize: an independent path to the same numbers
    (and the simulate compile is shared with the other test modules)."""
    s = tj.summarize(tj.simulate(params, man, dt=DT, duration=DURATION))
    return np.array(
        [
            s["wheels"]["FL"]["total_wear_mg"] / KG_TO_MG,
            s["wheels"]["RR"]["total_wear_mg"] / KG_TO_MG,
            s["differences"]["right_side"]["max_abs_mg"] / KG_TO_MG,
            s["stop_time_s"],
            s["stopping_distance_m"],
            s["peak_yaw_rate_rad_s"],
        ]
    )


def _assert_close(actual, desired, rtol, atol, name):
    bad = np.abs(actual - desired) > rtol * np.abs(desired) + atol
    assert not np.any(bad), f"d/d{name}: " + "; ".join(
        f"{OUTPUTS[i]}: jacfwd {actual[i]:.8g} vs FD {desired[i]:.8g}" for i in np.flatnonzero(bad)
    )


def _perturbed(name, value):
    base = dict(
        v0=10.0, steering_wheel_angle=-1.0, brake_torque_front=700.0, brake_torque_rear=450.0
    )
    if name in base:
        return tj.default_params(), tj.Maneuver(**dict(base, **{name: value}))
    return tj.default_params(**{name.split(".")[1]: value}), tj.Maneuver(**base)


def test_jacobian_matches_central_differences(point, table):
    assert not table.spun and table.finite
    np.testing.assert_allclose(table.y, _outputs_by_simulate(*point), rtol=1e-9)
    for j, name in enumerate(WRT):
        x = float(table.x[j])
        h = 1e-4 * abs(x)  # central difference: truncation O(h²) ~ 1e-8 relative
        fd = (
            _outputs_by_simulate(*_perturbed(name, x + h))
            - _outputs_by_simulate(*_perturbed(name, x - h))
        ) / (2 * h)
        # 1e-4 relative plus a floor of 1e-7 of the output per unit relative change of the
        # input: FD round-off of quantities accumulated over 2000 steps
        _assert_close(table.jacobian[:, j], fd, 1e-4, 1e-7 * np.abs(table.y) / abs(x), name)


def test_elasticities_and_labels(table):
    assert table.inputs == WRT and table.outputs == OUTPUTS
    # wear is linear in wear_a's partner: d log W / d log b is finite and the wear grows
    # with the initial speed; stopping distance grows with v0 and falls with braking
    assert table.derivative("stopping_distance", "v0") > 0
    assert table.derivative("stopping_distance", "brake_torque_front") < 0
    assert table.elasticity_of("total_wear_FL", "v0") > 1.0
    e = table.elasticity_of("stopping_distance", "v0")
    j = table.derivative("stopping_distance", "v0")
    assert e == pytest.approx(j * 10.0 / table.y[OUTPUTS.index("stopping_distance")])
    text = table.to_text()
    assert "stopping_distance" in text and "v0" in text


def test_bad_names_rejected(point):
    params, man = point
    with pytest.raises(ValueError, match="unknown parameter leaf"):
        tj.sensitivity(params, man, wrt=("road.roughness",))
    with pytest.raises(ValueError, match="outputs"):
        tj.sensitivity(params, man, wrt=("v0",), outputs=("wear",))
    with pytest.raises(ValueError, match="one manoeuvre"):
        tj.sensitivity(params, tj.grid(v0=[8.0, 9.0]), wrt=("v0",))


@pytest.mark.slow
def test_road_roughness_sensitivity_through_friction_table(point):
    """h_rms enters the Persson table: its derivative must flow through the table build."""
    params, man = point
    t = tj.sensitivity(params, man, wrt=("road.h_rms",), outputs=OUTPUTS, dt=DT, duration=DURATION)
    x = float(t.x[0])
    h = 1e-4 * x
    fd = (
        _outputs_by_simulate(*_perturbed("road.h_rms", x + h))
        - _outputs_by_simulate(*_perturbed("road.h_rms", x - h))
    ) / (2 * h)
    _assert_close(t.jacobian[:, 0], fd, 1e-4, 1e-7 * np.abs(t.y) / x, "road.h_rms")


def test_input_units_come_from_the_tables():
    from twqd_jax._sensitivity import DEFAULT_WRT, INPUT_UNITS, units
    from twqd_jax._summary import OUTPUT_UNITS

    assert INPUT_UNITS == {name: info.unit for name, info in tj.MANEUVER_TABLE.items()}
    assert [n for n in DEFAULT_WRT if "." not in n] == [
        n for n in tj.MANEUVER_FIELDS if n != "ramp_time"
    ]
    assert units("steering_wheel_angle") == "rad"
    assert units("road.h_rms") == tj.PARAM_INFO["road"]["h_rms"].unit == "m"
    assert units("rubber.wear_b") == "" and units("road.nothing") == ""
    assert units("stopping_distance") == OUTPUT_UNITS["stopping_distance"]


def _total_wear_and_distance(params, man):
    s = tj.summarize(tj.simulate(params, man, dt=DT, duration=DURATION))
    wear = sum(s["wheels"][w]["total_wear_mg"] for w in tj.WHEELS) / KG_TO_MG
    return np.array([wear, s["stopping_distance_m"]])


def test_tornado_is_made_of_real_runs(point):
    """Each bar is y(x·(1 ± 10%)) / y(x) − 1 of real runs: it equals the same ratio of two
    direct simulate() calls, and for wear_b it is far from the linearised ±ε·10%."""
    params, man = point
    tab = tj.tornado_table(params, man, wrt=("v0", "rubber.wear_b"), dt=DT, duration=DURATION,
                           linearised=True)  # fmt: skip
    assert tab.outputs == ("total_wear_all", "stopping_distance")
    base = _total_wear_and_distance(params, man)
    faster = _total_wear_and_distance(params, man.replace(v0=11.0))
    b = float(params.rubber.wear_b)
    softer = _total_wear_and_distance(tj.with_leaves(params, {"rubber.wear_b": 0.9 * b}), man)
    np.testing.assert_allclose(tab.y, base, rtol=1e-6)
    np.testing.assert_allclose(tab.change_plus[:, 0], faster / base - 1.0, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(tab.change_minus[:, 1], softer / base - 1.0, rtol=1e-5, atol=1e-7)
    assert tab.change("stopping_distance", "v0", +1) > 0.15  # ≈ (1.1)² − 1
    wear_b = [tab.change("total_wear_all", "rubber.wear_b", s) for s in (-1, +1)]
    lin = tab.linearised[0, 1]
    assert wear_b[1] > 0 > wear_b[0]
    assert abs(wear_b[1]) > 1.2 * abs(lin) > 1.2 * abs(wear_b[0])  # the response is convex
    with pytest.raises(ValueError, match="step must be a relative change in"):
        tj.tornado_table(params, man, wrt=("v0",), step=1.5)
