"""Marks the fitted model did not make: the validation cases of the reconstruction.

A reconstruction that is tested on marks synthesised with the very model, parameters and
step it fits proves only that the optimiser converges. :func:`validation_case` makes the
truth differ the way real cases do (docs/model.md §8.15):

* the marks are integrated at dt = 0.5 ms (the fit uses 5 ms);
* the true mass, friction scale and wear-law coefficients are drawn from the default
  priors (:data:`inverse.DEFAULT_PRIORS`), and the CG position and the tire stiffnesses,
  which have no prior, are off by up to ±10%;
* the readings carry 5% multiplicative noise correlated along each mark (AR(1), 0.9
  between readings 0.5 m apart);
* optionally the marks end at an impact with the vehicle still at 6–15 m/s (the file
  stops there).

Used by the tests (coverage of the 95% interval, median error), the notebook and
``python -m benchmarks.forensic``.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

import twqd_jax as tj

from ._observations import MarkObservation, synthesize
from ._priors import DEFAULT_PRIORS, P_REF

TRUTH_DT = 5e-4  # s: the step the validation marks are integrated with
SPACING = 0.5  # m between readings
NOISE = 0.05  # relative noise of a reading
CORRELATION = 0.9  # between neighbouring readings (0.5 m apart)
OFF = 0.10  # CG position and tire stiffnesses off by up to this fraction


@dataclasses.dataclass(frozen=True)
class ValidationCase:
    """One set of marks from a world that differs from the model.

    Attributes:
        obs: the readings (:class:`~inverse.MarkObservation`).
        maneuver: the true :class:`twqd_jax.Maneuver`.  params: the true parameters.
        drawn: dict of the drawn parameter values (SI) and the CG/stiffness factors.
        impact_at: distance of the impact along the path [m] (None at rest).
        impact_speed: speed at the impact [m/s] (None at rest).
    """

    obs: MarkObservation
    maneuver: tj.Maneuver
    params: object
    drawn: dict
    impact_at: float | None = None
    impact_speed: float | None = None


def perturbed_params(params, rng, *, off=OFF):
    """``params`` with mass, friction scale and wear law drawn from the default priors,
    the CG shifted by up to ±``off`` of its distance to the front axle (wheelbase kept)
    and the slip and cornering stiffnesses scaled by factors in [1 − off, 1 + off].

    Returns:
        (params, drawn): the perturbed :class:`twqd_jax.Params` (float64) and a dict of
        what was drawn.
    """
    veh, tire, rub = params.vehicle, params.tire, params.rubber
    draw = {}
    for name, rule in DEFAULT_PRIORS.items():
        if name not in ("mu_scale", "m", "wear_a", "wear_b"):
            continue
        mean = {"mu_scale": float(params.road.mu_scale), "m": float(veh.m),
                "wear_a": float(rub.wear_a), "wear_b": float(rub.wear_b)}[name]  # fmt: skip
        if rule.kind == "lognormal":
            draw[name] = mean * float(np.exp(rule.spread * rng.standard_normal()))
        else:
            draw[name] = mean + rule.spread * float(rng.standard_normal())
    # the exponent turns the law about P_REF, as in the fit (inverse._priors)
    wear_a = draw["wear_a"] * P_REF ** (float(rub.wear_b) - draw["wear_b"])
    wb = float(veh.a) + float(veh.b)
    a = float(veh.a) * (1.0 + off * rng.uniform(-1, 1))
    k = {n: 1.0 + off * rng.uniform(-1, 1) for n in ("cx_coef", "cy_coef_front", "cy_coef_rear")}
    drawn = dict(draw, a=a, **{f"{n}_factor": v for n, v in k.items()})
    p = params.replace(
        vehicle=veh.replace(m=draw["m"], m_s=float(veh.m_s) * draw["m"] / float(veh.m), a=a,
                            b=wb - a),
        tire=tire.replace(**{n: float(getattr(tire, n)) * v for n, v in k.items()}),
        road=params.road.replace(mu_scale=draw["mu_scale"]),
        rubber=rub.replace(wear_a=wear_a, wear_b=draw["wear_b"]),
    )  # fmt: skip
    return jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), p), drawn


def validation_case(seed: int, params=None, *, impact: bool = False) -> ValidationCase:
    """Marks of one random case the fitted model did not make (module docstring).

    The manoeuvre: v0 uniform in 15–30 m/s, straight, a total brake torque that
    decelerates at 4–9 m/s² (partial braking to lock) with a rear/front balance of
    0.45–0.8, a pedal ramp of 0.1–0.4 s. At an impact the speed there is uniform in
    6–15 m/s (at most 70% of v0).

    Args:
        seed: seed of the draw (the noise too).  params: the nominal parameters (default
            :func:`twqd_jax.default_params`, dry asphalt).  impact: cut the marks at an
            impact.

    Returns:
        :class:`ValidationCase`.
    """
    import jax.numpy as jnp

    rng = np.random.default_rng(seed)
    params = tj.default_params() if params is None else params
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), params)
    true, drawn = perturbed_params(params, rng)
    v0 = rng.uniform(15.0, 30.0)
    decel = rng.uniform(4.0, 9.0)
    beta = rng.uniform(0.45, 0.8)
    total = float(tj.brake_torque_for(true.vehicle, decel))
    man = tj.Maneuver(v0, 0.0, total / (1 + beta), total * beta / (1 + beta), rng.uniform(0.1, 0.4))
    traj = tj.simulate(true, man, dt=TRUTH_DT, duration=tj.default_duration(true, man))
    path = np.asarray(traj.path_length).max(axis=1)
    speed = np.hypot(np.asarray(traj.u), np.asarray(traj.v))
    end = float(path[-1])
    impact_at = impact_speed = None
    if impact:
        v_i = rng.uniform(6.0, min(15.0, 0.7 * v0))
        k = int(np.argmax(speed <= v_i))
        impact_at, impact_speed = float(path[k]), float(speed[k])
        end = impact_at
    s = np.arange(0.25, end + 3.0, SPACING)
    if impact:
        s = s[s <= impact_at]
    obs = synthesize(true, man, s, noise=NOISE, correlation=CORRELATION, dt=TRUTH_DT,
                     key=jax.random.PRNGKey(seed))  # fmt: skip
    obs = dataclasses.replace(obs, source=f"validation case {seed}" + (" (impact)" if impact else ""))
    return ValidationCase(obs, man, true, drawn, impact_at, impact_speed)


IMPACT_PRIOR_SD = 2.0  # m/s: the impact-speed prior of the validation (its mean drawn about the truth)


def check_case(seed: int, params=None, *, impact: bool = False, fit_rest: bool = False,
               **fit) -> dict:
    """Reconstruct one validation case and score v0 against its truth.

    At an impact the fit is told ``end="impact"`` at the true impact point, with an
    impact-speed prior of sd :data:`IMPACT_PRIOR_SD` whose mean is drawn about the truth
    (seed ``1000 + seed``), as a momentum analysis might give it; ``fit_rest`` fits the
    impact marks as a stop instead (the misfit warning's check).

    Args:
        seed, params, impact: as :func:`validation_case`.  fit_rest: see above.
        **fit: further :func:`inverse.reconstruct` arguments (defaults: a 9 s horizon
            and 704 padded rows, so every case shares one compiled solver).

    Returns:
        dict: ``seed``, ``impact``, ``v0`` (truth) [m/s], ``est``, ``std``, ``ci95``
        [m/s], ``err`` (relative error), ``covered`` (the 95% interval holds the truth),
        ``explained`` (the misfit verdict), ``warnings``.
    """
    from ._reconstruct import reconstruct

    params = tj.default_params() if params is None else params
    c = validation_case(seed, params, impact=impact)
    kw = dict(duration=9.0, pad_to=704)
    kw.update(fit)
    if impact and not fit_rest:
        rng = np.random.default_rng(1000 + seed)
        mean = max(c.impact_speed + IMPACT_PRIOR_SD * rng.standard_normal(), 0.5)
        kw.update(end="impact", impact_at=c.impact_at, impact_speed=(mean, IMPACT_PRIOR_SD))
    rec = reconstruct(c.obs, params, **kw)
    j = rec.unknowns.index("v0")
    v0 = float(c.maneuver.v0)
    lo, hi = (float(x) for x in rec.ci95[j])
    return dict(seed=seed, impact=impact, v0=v0, est=rec.values["v0"], std=float(rec.std[j]),
                ci95=(lo, hi), err=rec.values["v0"] / v0 - 1.0, covered=bool(lo <= v0 <= hi),
                explained=rec.explained, warnings=rec.warnings)  # fmt: skip


__all__ = ["IMPACT_PRIOR_SD", "ValidationCase", "check_case", "perturbed_params",
           "validation_case"]
