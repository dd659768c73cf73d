"""Generate the example mark files: inverse/data/example_marks.csv, the one ``twqd
reconstruct`` runs on, and inverse/data/example_impact_marks.csv, marks that end at an
impact.

A realistic synthetic case: straight-line emergency braking of the default passenger car
on dry asphalt from 22 m/s (79 km/h), 800 N m per front and 500 N m per rear wheel, the
brakes applied over 0.15 s. The truth is simulated at the engine's default step (1 ms,
finer than the fit's 2 ms); every wheel's mark is read every 0.5 m from the onset to 6 m
past the longest mark, as the mean over each reading's cell, with 5% multiplicative
noise and an additive noise of 1% of the peak (a densitometer's floor), clipped at 0, so
that the zeros past the end are not exact. Fixed seed: the file is reproducible.

The impact case: the same car braking hard from 22 m/s (1 100 / 700 N m per front/rear
wheel, 0.25 s ramp) hits an obstacle where its speed has fallen to 10 m/s (36 km/h); the
marks stop there and the file has no readings past the impact. Truth at a 0.5 ms step,
5% multiplicative noise correlated along each mark (AR(1), 0.9 between readings 0.5 m
apart).

Run:  python scripts/make_example_marks.py
"""

from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import twqd_jax as tj  # noqa: E402

import inverse  # noqa: E402

TRUTH = tj.Maneuver(v0=22.0, steering_wheel_angle=0.0, brake_torque_front=800.0,
                    brake_torque_rear=500.0, ramp_time=0.15)  # fmt: skip
SPACING = 0.5  # m
PAST_END = 6.0  # m of zero readings past the longest mark
NOISE = 0.05  # multiplicative
FLOOR = 0.01  # additive, fraction of the peak
SEED = 20240611


def _write(obs, name, header):
    """Write ``obs`` to inverse/data/``name`` in the mark-file format, with ``header``
    (comment lines) first; returns the path."""
    out = Path(__file__).resolve().parents[1] / "inverse" / "data" / name
    obs.to_csv(out)
    body = out.read_text()
    out.write_text(header + body)
    return out


def main():
    params = tj.default_params("dry_asphalt")
    traj = tj.simulate(params, TRUTH, dt=1e-3)
    longest = float(np.max(np.asarray(traj.path_length)[-1]))
    s = np.arange(0.0, longest + PAST_END, SPACING)
    key_mult, key_add = jax.random.split(jax.random.PRNGKey(SEED))
    clean = inverse.synthesize(params, TRUTH, s, dt=1e-3)
    noisy = inverse.synthesize(params, TRUTH, s, dt=1e-3, noise=NOISE, key=key_mult)
    add = np.asarray(jax.random.normal(key_add, (clean.n,))) * FLOOR * float(np.max(clean.deposit))
    dep = np.maximum(noisy.deposit + add, 0.0)
    obs = inverse.MarkObservation(clean.wheel, clean.s, dep, None, "example")
    out = _write(obs, "example_marks.csv", (
        "# twqd-jax example mark file (synthetic, scripts/make_example_marks.py)\n"
        f"# truth: v0 = {float(TRUTH.v0)} m/s, steering 0 rad, brake torque "
        f"{float(TRUTH.brake_torque_front):.0f}/{float(TRUTH.brake_torque_rear):.0f} N m per "
        "front/rear wheel, dry asphalt\n"
        f"# readings every {SPACING} m, {NOISE:.0%} multiplicative + {FLOOR:.0%}-of-peak additive "
        "noise; deposit in kg/m\n"
    ))  # fmt: skip
    print(f"wrote {out}: {obs.n} readings, marks {obs.mark_lengths()}")
    impact_case(params)


IMPACT_TRUTH = tj.Maneuver(v0=22.0, steering_wheel_angle=0.0, brake_torque_front=1100.0,
                           brake_torque_rear=700.0, ramp_time=0.25)  # fmt: skip
IMPACT_SPEED = 10.0  # m/s at the impact
IMPACT_SEED = 20261216


def impact_case(params):
    traj = tj.simulate(params, IMPACT_TRUTH, dt=5e-4)
    speed = np.hypot(np.asarray(traj.u), np.asarray(traj.v))
    path = np.asarray(traj.path_length).max(axis=1)
    k = int(np.argmax(speed <= IMPACT_SPEED))
    impact_at = float(path[k])
    s = np.arange(0.0, impact_at, SPACING)
    obs = inverse.synthesize(params, IMPACT_TRUTH, s, dt=5e-4, noise=NOISE, correlation=0.9,
                             key=jax.random.PRNGKey(IMPACT_SEED))  # fmt: skip
    out = _write(obs, "example_impact_marks.csv", (
        "# twqd-jax example mark file ending at an impact (synthetic, "
        "scripts/make_example_marks.py)\n"
        f"# truth: v0 = {float(IMPACT_TRUTH.v0)} m/s, brake torque "
        f"{float(IMPACT_TRUTH.brake_torque_front):.0f}/{float(IMPACT_TRUTH.brake_torque_rear):.0f}"
        f" N m, ramp {float(IMPACT_TRUTH.ramp_time)} s, dry asphalt; impact at "
        f"{impact_at:.2f} m at {speed[k]:.2f} m/s\n"
        f"# readings every {SPACING} m up to the impact, {NOISE:.0%} multiplicative noise, "
        "AR(1) correlation 0.9; deposit in kg/m\n"
    ))  # fmt: skip
    print(f"wrote {out}: {obs.n} readings, impact at {impact_at:.2f} m, {speed[k]:.2f} m/s")


if __name__ == "__main__":
    main()
